//! The calibration scenario (thesis chapter 3): in an undisturbed field the array is held still
//! in a series of orientations, a few seconds each, with a reference fluxgate fixed on it near
//! its centre; between poses it is turned smoothly to the next one.

use rand::RngExt as _;
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

use crate::array::SimArray;
use crate::capture::ElementReading;
use crate::drive::{EARTH_FIELD_UT, ORIGIN, STANDARD_GRAVITY_MPS2};
use crate::field::earth_field_ut;
use crate::geometry::{add, mat_vec, Mat3, Rotation, Vec3};
use crate::gnss::GnssFix;
use crate::truth::{CalibrationTruth, PoseTruth};
use crate::Model;

/// Parameters of a calibration session.
#[derive(Debug, Clone, PartialEq)]
pub struct CalibrationOptions {
    /// Static poses (the thesis used 42).
    pub poses: usize,
    /// Still time per pose, s.
    pub still_s: f64,
    /// Turning time between poses, s.
    pub turn_s: f64,
    /// What a linear calibration cannot undo ([`SessionWorld::THESIS`] by default).
    pub world: SessionWorld,
}

impl Default for CalibrationOptions {
    fn default() -> Self {
        CalibrationOptions {
            poses: 42,
            still_s: 3.0,
            turn_s: 2.0,
            world: SessionWorld::THESIS,
        }
    }
}

/// What makes a real calibration session worse than the linear model m_real = A·m + b: the
/// reason the thesis's calibrated sensors still miss the reference norm by ±1.8 µT (PNI) and
/// ±2.9 µT (KMX) (chapter 3).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SessionWorld {
    /// The site's field gradient, µT per m (Frobenius norm of a random symmetric, traceless
    /// tensor): the elements sit up to 1 m from the reference fluxgate at the pole's centre
    /// and turn with it, so each sees another field than the reference reads. 1.2 µT/m (a
    /// parking area or building yard; assumed, of the order of the thesis's residuals).
    pub gradient_ut_per_m: f64,
    /// Cubic nonlinearity of each axis at full Earth field (x' = x·(1 + k·(x/48 µT)²)), PNI
    /// and KMX: 0.4 % and 3 % (1.4 µT), times 0.5-1.5 and a random sign per sensor axis
    /// (within the datasheets' 0.5 % (RM3100) and ±1 % of the 1200 µT full scale (KMX62)).
    pub nonlinearity: [f64; 2],
    /// Offset drift during the session (temperature), µT per minute, PNI and KMX, in a random
    /// direction per sensor: 0.05 and 0.6 (assumed).
    pub drift_ut_per_min: [f64; 2],
}

impl SessionWorld {
    /// The thesis's session.
    pub const THESIS: SessionWorld = SessionWorld {
        gradient_ut_per_m: 1.2,
        nonlinearity: [0.004, 0.03],
        drift_ut_per_min: [0.05, 0.6],
    };

    /// The linear world: a uniform field, linear sensors without drift.
    pub const IDEAL: SessionWorld = SessionWorld {
        gradient_ut_per_m: 0.0,
        nonlinearity: [0.0; 2],
        drift_ut_per_min: [0.0; 2],
    };

    fn is_ideal(&self) -> bool {
        *self == SessionWorld::IDEAL
    }
}

/// Per element: what the session world does to its two sensors.
#[derive(Debug, Clone)]
struct ElementErrors {
    /// Position on the pole, body frame, m.
    position_m: Vec3,
    /// Per family (PNI, KMX): the nonlinearity of each axis.
    cubic: [Vec3; 2],
    /// Per family: the offset drift, µT per s.
    drift_ut_per_s: [Vec3; 2],
}

/// Noise of the reference fluxgate (Wuntronic WFG-D-130, thesis Table 2.1), µT.
pub const REFERENCE_NOISE_UT: f64 = 0.003;

/// The session's model.
#[derive(Debug)]
pub struct Calibration {
    array: SimArray,
    earth_ut: Vec3,
    /// Quaternion of each pose.
    poses: Vec<[f64; 4]>,
    still_samples: u64,
    turn_samples: u64,
    sync_hz: f64,
    start_utc_s: i64,
    /// The site's gradient, world frame, µT per m; with the elements' errors, `None` in the
    /// ideal world.
    errors: Option<(Mat3, Vec<ElementErrors>)>,
}

fn normal(rng: &mut ChaCha8Rng) -> f64 {
    rng.sample(StandardNormal)
}

fn sign(rng: &mut ChaCha8Rng) -> f64 {
    if rng.random_range(0.0..1.0) < 0.5 {
        -1.0
    } else {
        1.0
    }
}

fn slerp(a: [f64; 4], b: [f64; 4], t: f64) -> [f64; 4] {
    let mut d: f64 = a.iter().zip(&b).map(|(x, y)| x * y).sum();
    let b = if d < 0.0 {
        d = -d;
        b.map(|v| -v)
    } else {
        b
    };
    if d > 0.9995 {
        return std::array::from_fn(|i| a[i] + t * (b[i] - a[i]));
    }
    let theta = d.acos();
    let (wa, wb) = (((1.0 - t) * theta).sin(), (t * theta).sin());
    std::array::from_fn(|i| (wa * a[i] + wb * b[i]) / theta.sin())
}

impl Calibration {
    /// Random orientations, the first one level and facing north.
    pub fn new(
        options: &CalibrationOptions,
        array: SimArray,
        sync_hz: u32,
        start_utc_s: i64,
        rng: &mut ChaCha8Rng,
    ) -> Self {
        let mut poses = vec![[1.0, 0.0, 0.0, 0.0]];
        while poses.len() < options.poses.max(1) {
            let q = [normal(rng), normal(rng), normal(rng), normal(rng)];
            let n = q.iter().map(|v| v * v).sum::<f64>().sqrt().max(1e-9);
            poses.push(q.map(|v| v / n));
        }
        let hz = f64::from(sync_hz);
        // Drawn after the poses, and only outside the ideal world, so that the ideal
        // session's draws stay the same.
        let world = options.world;
        let errors = (!world.is_ideal()).then(|| {
            // A symmetric tensor from its six upper entries, row by row.
            let upper: [f64; 6] = std::array::from_fn(|_| normal(rng));
            let mut g = [
                [upper[0], upper[1], upper[2]],
                [upper[1], upper[3], upper[4]],
                [upper[2], upper[4], upper[5]],
            ];
            let trace = (g[0][0] + g[1][1] + g[2][2]) / 3.0;
            for (i, row) in g.iter_mut().enumerate() {
                row[i] -= trace;
            }
            let frobenius = g
                .iter()
                .flatten()
                .map(|v| v * v)
                .sum::<f64>()
                .sqrt()
                .max(1e-9);
            let g = g.map(|row| row.map(|v| v * world.gradient_ut_per_m / frobenius));
            let elements = (array.elements.iter())
                .map(|e| ElementErrors {
                    position_m: [0.0, e.lateral_m, 0.0],
                    cubic: world
                        .nonlinearity
                        .map(|k| [(); 3].map(|_| k * rng.random_range(0.5..1.5) * sign(rng))),
                    drift_ut_per_s: world.drift_ut_per_min.map(|d| {
                        let u = [normal(rng), normal(rng), normal(rng)];
                        let n = u.iter().map(|v| v * v).sum::<f64>().sqrt().max(1e-9);
                        u.map(|v| v / n * d * rng.random_range(0.5..1.0) / 60.0)
                    }),
                })
                .collect();
            (g, elements)
        });
        Calibration {
            errors,
            array,
            earth_ut: earth_field_ut(EARTH_FIELD_UT, 64.0, 3.0),
            poses,
            still_samples: (options.still_s * hz) as u64,
            turn_samples: (options.turn_s * hz) as u64,
            sync_hz: hz,
            start_utc_s,
        }
    }

    fn period(&self) -> u64 {
        self.still_samples + self.turn_samples
    }

    fn attitude(&self, index: u64) -> Rotation {
        let pose = (index / self.period()) as usize;
        let within = index % self.period();
        let q = if within < self.still_samples || pose + 1 >= self.poses.len() {
            self.poses[pose.min(self.poses.len() - 1)]
        } else {
            let t = (within - self.still_samples) as f64 / self.turn_samples.max(1) as f64;
            // Smooth start and stop of the turn.
            let t = t * t * (3.0 - 2.0 * t);
            slerp(self.poses[pose], self.poses[pose + 1], t)
        };
        Rotation::from_quaternion(q)
    }

    /// The truth of the session.
    pub fn truth(&self) -> CalibrationTruth {
        let start = self.start_utc_s as f64;
        let poses = (0..self.poses.len())
            .map(|i| {
                let first = i as u64 * self.period();
                PoseTruth {
                    start_unix_s: start + first as f64 / self.sync_hz,
                    end_unix_s: start + (first + self.still_samples - 1) as f64 / self.sync_hz,
                    field_ut: self.attitude(first).to_body(self.earth_ut),
                }
            })
            .collect();
        CalibrationTruth {
            poses,
            reference_noise_ut: REFERENCE_NOISE_UT,
        }
    }

    /// `poses.csv` (CONTRACT §6): one reference reading per pose, taken in the middle of its
    /// still period.
    pub fn poses_csv(&self, rng: &mut ChaCha8Rng) -> String {
        let mut out = String::from("unix_time_s,x_ut,y_ut,z_ut\n");
        for i in 0..self.poses.len() {
            let middle = i as u64 * self.period() + self.still_samples / 2;
            let b = self.attitude(middle).to_body(self.earth_ut);
            let t = self.start_utc_s as f64 + middle as f64 / self.sync_hz;
            let [x, y, z] = b.map(|v| v + REFERENCE_NOISE_UT * normal(rng));
            out += &format!("{t:.3},{x:.4},{y:.4},{z:.4}\n");
        }
        out
    }
}

impl Model for Calibration {
    fn samples(&self) -> u64 {
        let n = self.poses.len() as u64 * self.period();
        n.div_ceil(self.sync_hz as u64) * self.sync_hz as u64
    }

    fn reading(&mut self, index: u64, rng: &mut ChaCha8Rng) -> Vec<ElementReading> {
        let attitude = self.attitude(index.min(self.poses.len() as u64 * self.period() - 1));
        let body = attitude.to_body(self.earth_ut);
        // Specific force: the reaction to gravity, up in the world.
        let force = attitude.to_body([0.0, 0.0, STANDARD_GRAVITY_MPS2]);
        let Some((gradient, elements)) = &self.errors else {
            let fields = vec![body; self.array.elements.len()];
            return self.array.read(&fields, force, rng);
        };
        let t_s = index as f64 / self.sync_hz;
        let mut pni = Vec::with_capacity(elements.len());
        let mut kmx = Vec::with_capacity(elements.len());
        for e in elements {
            // The element turns with the pole about the reference at its centre.
            let at = attitude.to_world(e.position_m);
            let local = add(self.earth_ut, mat_vec(gradient, at));
            let b = attitude.to_body(local);
            let seen = |family: usize| -> Vec3 {
                std::array::from_fn(|i| {
                    let x = b[i];
                    x * (1.0 + e.cubic[family][i] * (x / EARTH_FIELD_UT).powi(2))
                        + e.drift_ut_per_s[family][i] * t_s
                })
            };
            pni.push(seen(0));
            kmx.push(seen(1));
        }
        self.array.read_each(&pni, &kmx, force, rng)
    }

    fn fix(&self, second: u64, rng: &mut ChaCha8Rng) -> Option<GnssFix> {
        let (lat, lon) =
            ORIGIN.to_geodetic([-300.0 + 0.3 * normal(rng), 450.0 + 0.3 * normal(rng), 0.0]);
        Some(GnssFix {
            utc_s: self.start_utc_s + second as i64,
            latitude_deg: lat,
            longitude_deg: lon,
            altitude_m: ORIGIN.altitude_m,
            speed_mps: (0.02 * normal(rng)).abs(),
            course_deg: None,
        })
    }
}
