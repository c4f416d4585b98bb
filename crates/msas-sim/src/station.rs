//! The station scenario (thesis chapter 5): the array lies still on a platform between two
//! tracks, perpendicular to them, X along the track. The traction current (16.7 Hz and its
//! harmonics, in catenaries and rails) dominates Y and Z; now and then a neighbouring train
//! passes at low speed on either side, some stopping in front of the array.

use rand::RngExt as _;
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

use crate::array::SimArray;
use crate::capture::ElementReading;
use crate::drive::{EARTH_FIELD_UT, ORIGIN, STANDARD_GRAVITY_MPS2};
use crate::field::{dipoles_field_ut, earth_field_ut, line_current_field_ut_per_a, Dipole};
use crate::geometry::{add, Vec3};
use crate::gnss::GnssFix;
use crate::truth::{StationTruth, TransitTruth};
use crate::Model;

/// Parameters of a station stay.
#[derive(Debug, Clone, PartialEq)]
pub struct StationOptions {
    /// Length of the recording, s.
    pub duration_s: u64,
    /// Neighbouring trains passing.
    pub trains: usize,
}

impl Default for StationOptions {
    /// The thesis's Weßling recording: 25 minutes, four transits.
    fn default() -> Self {
        StationOptions {
            duration_s: 25 * 60,
            trains: 4,
        }
    }
}

/// Distance of each track centre from the array centre, m (thesis §5.1).
pub const TRACK_OFFSET_M: f64 = 3.5;
/// Rail level below the platform, m.
const RAIL_LEVEL_M: f64 = -0.76;
/// Catenary height above the rail, m.
const CATENARY_HEIGHT_M: f64 = 5.5;
/// Height of the wheelsets' magnetisation above the rail, m.
const WHEELSET_HEIGHT_M: f64 = 0.45;
/// Along-track distance from the array within which a transit counts as under way, m.
const TRANSIT_REACH_M: f64 = 10.0;
/// Harmonics of the traction current present in the field.
const HARMONICS: [u32; 4] = [1, 2, 3, 4];

/// One current-carrying conductor along the track.
#[derive(Debug, Clone)]
struct Conductor {
    y_m: f64,
    z_m: f64,
    /// Amplitude per harmonic, A.
    amplitude_a: [f64; 4],
    phase: [f64; 4],
    /// Slow load changes: sum of sinusoids (period s, relative depth, phase).
    modulation: Vec<(f64, f64, f64)>,
    /// Slowly varying direct part, A.
    dc_a: f64,
}

impl Conductor {
    fn current_a(&self, t: f64, traction_hz: f64) -> f64 {
        let tau = std::f64::consts::TAU;
        let load: f64 = 1.0
            + self
                .modulation
                .iter()
                .map(|&(period, depth, phase)| depth * (tau * t / period + phase).sin())
                .sum::<f64>();
        let ac: f64 = HARMONICS
            .iter()
            .enumerate()
            .map(|(i, &h)| {
                self.amplitude_a[i] * (tau * f64::from(h) * traction_hz * t + self.phase[i]).sin()
            })
            .sum();
        load * (ac + self.dc_a)
    }
}

/// A neighbouring train.
#[derive(Debug, Clone)]
struct Train {
    /// Track side: −1 left (element 1), +1 right (element 11).
    side: f64,
    /// Wheelset offsets behind the front, m, with their dipole moments.
    wheelsets: Vec<(f64, Vec3)>,
    /// Time the front passes x = −`approach`, s, and the motion after it.
    start_s: f64,
    speed_mps: f64,
    /// Where it stops (front position) and for how long, if it stops.
    stop: Option<(f64, f64)>,
    direction: f64,
}

impl Train {
    /// Front position along the track at time t (the array is at 0).
    fn front_m(&self, t: f64) -> f64 {
        let approach = 80.0;
        let dt = t - self.start_s;
        let travelled = match self.stop {
            None => self.speed_mps * dt.max(0.0),
            Some((stop_at, stop_s)) => {
                // Constant speed to the stop point, stand, then go on.
                let d_stop = stop_at + approach;
                let t_stop = d_stop / self.speed_mps;
                if dt < t_stop {
                    self.speed_mps * dt.max(0.0)
                } else if dt < t_stop + stop_s {
                    d_stop
                } else {
                    d_stop + self.speed_mps * (dt - t_stop - stop_s)
                }
            }
        };
        self.direction * (travelled - approach)
    }

    fn field_ut(&self, t: f64, point: Vec3) -> Vec3 {
        let front = self.front_m(t);
        let y = self.side * TRACK_OFFSET_M;
        let dipoles: Vec<Dipole> = self
            .wheelsets
            .iter()
            .filter_map(|&(offset, moment)| {
                let x = front - self.direction * offset;
                (x.abs() < 40.0).then_some(Dipole {
                    position_m: [x, y, RAIL_LEVEL_M + WHEELSET_HEIGHT_M],
                    moment_am2: moment,
                })
            })
            .collect();
        dipoles_field_ut(&dipoles, point)
    }

    /// Time span during which some wheelset is within reach of the array.
    fn window_s(&self, duration: f64) -> (f64, f64) {
        let mut start = f64::NAN;
        let mut end = f64::NAN;
        let step = 0.05;
        let mut t = self.start_s;
        while t < duration {
            let front = self.front_m(t);
            let near = self
                .wheelsets
                .iter()
                .any(|&(offset, _)| (front - self.direction * offset).abs() <= TRANSIT_REACH_M);
            if near {
                if start.is_nan() {
                    start = t;
                }
                end = t;
            }
            t += step;
        }
        (start, end)
    }
}

/// The station's model.
#[derive(Debug)]
pub struct Station {
    array: SimArray,
    earth_ut: Vec3,
    static_dipoles: Vec<Dipole>,
    conductors: Vec<Conductor>,
    trains: Vec<Train>,
    traction_hz: f64,
    sync_hz: f64,
    samples: u64,
    start_utc_s: i64,
    /// Small yaw misalignment of each element on the platform, radians.
    yaw_rad: Vec<f64>,
}

fn normal(rng: &mut ChaCha8Rng) -> f64 {
    rng.sample(StandardNormal)
}

impl Station {
    /// Builds the platform, the currents, the trains and the array.
    pub fn new(
        options: &StationOptions,
        array: SimArray,
        traction_hz: f64,
        sync_hz: u32,
        start_utc_s: i64,
        rng: &mut ChaCha8Rng,
    ) -> Self {
        let earth = earth_field_ut(EARTH_FIELD_UT, 64.0, 3.0);
        // Rails and platform structures: a static distortion.
        let static_dipoles = (0..6)
            .map(|_| Dipole {
                position_m: [
                    rng.random_range(-5.0..5.0),
                    rng.random_range(-4.5..4.5),
                    rng.random_range(-1.5..-0.6),
                ],
                moment_am2: [normal(rng) * 5.0, normal(rng) * 5.0, normal(rng) * 5.0],
            })
            .collect();
        let mut conductors = Vec::new();
        for side in [-1.0, 1.0] {
            let y = side * TRACK_OFFSET_M;
            // Catenary feeding the trains; the return current in the two rails.
            let feed = rng.random_range(500.0..900.0);
            for (dy, z, share) in [
                (0.0, RAIL_LEVEL_M + CATENARY_HEIGHT_M, 1.0),
                (-0.72, RAIL_LEVEL_M, -0.35),
                (0.72, RAIL_LEVEL_M, -0.35),
            ] {
                let amplitude = [1.0, 0.3, 0.18, 0.08].map(|r| r * feed * share);
                conductors.push(Conductor {
                    y_m: y + dy,
                    z_m: z,
                    amplitude_a: amplitude,
                    phase: [0.0; 4].map(|_| rng.random_range(0.0..std::f64::consts::TAU)),
                    modulation: (0..4)
                        .map(|_| {
                            (
                                rng.random_range(0.7..30.0),
                                rng.random_range(0.05..0.25),
                                rng.random_range(0.0..std::f64::consts::TAU),
                            )
                        })
                        .collect(),
                    dc_a: share * rng.random_range(-40.0..40.0),
                });
            }
        }
        let duration = options.duration_s as f64;
        let trains = (0..options.trains)
            .map(|i| {
                // Spread over the recording, the thesis's pattern of sides and stops.
                let slot = duration / options.trains as f64;
                let start = slot * i as f64 + rng.random_range(0.1..0.4) * slot;
                let side = if i % 4 == 2 { -1.0 } else { 1.0 };
                let stops = i % 4 >= 2;
                let cars = rng.random_range(2..5);
                let mut wheelsets = Vec::new();
                for car in 0..cars {
                    let car_start = f64::from(car) * 26.0 + 3.0;
                    for bogie in [0.0, 19.0] {
                        for axle in [0.0, 2.5] {
                            let m = rng.random_range(150.0..400.0);
                            wheelsets.push((
                                car_start + bogie + axle,
                                [
                                    m * rng.random_range(0.5..1.0),
                                    m * rng.random_range(-0.3..0.3),
                                    -m * rng.random_range(0.3..0.8),
                                ],
                            ));
                        }
                    }
                }
                Train {
                    side,
                    wheelsets,
                    start_s: start,
                    speed_mps: rng.random_range(3.0..7.0),
                    stop: stops.then(|| (rng.random_range(5.0..20.0), rng.random_range(5.0..15.0))),
                    direction: if rng.random_bool(0.5) { 1.0 } else { -1.0 },
                }
            })
            .collect();
        let yaw_rad = array
            .elements
            .iter()
            .map(|_| rng.random_range(-2.0f64..2.0).to_radians())
            .collect();
        Station {
            array,
            earth_ut: earth,
            static_dipoles,
            conductors,
            trains,
            traction_hz,
            sync_hz: f64::from(sync_hz),
            samples: options.duration_s * u64::from(sync_hz),
            start_utc_s,
            yaw_rad,
        }
    }

    fn element_point(lateral_m: f64) -> Vec3 {
        // Platform frame: X along the track, Y toward element 11, Z up; sensors on the ground.
        [0.0, lateral_m, 0.05]
    }

    /// The platform-frame field at an element, µT, without the trains.
    fn background_ut(&self, t: f64, point: Vec3) -> Vec3 {
        let mut b = add(self.earth_ut, dipoles_field_ut(&self.static_dipoles, point));
        for c in &self.conductors {
            let i = c.current_a(t, self.traction_hz);
            let per_a = line_current_field_ut_per_a(c.y_m, c.z_m, point);
            b = add(b, per_a.map(|v| v * i));
        }
        b
    }

    fn trains_ut(&self, t: f64, point: Vec3) -> Vec3 {
        self.trains
            .iter()
            .fold([0.0; 3], |acc, tr| add(acc, tr.field_ut(t, point)))
    }

    /// The truth of the stay.
    pub fn truth(&self) -> StationTruth {
        let duration = self.samples as f64 / self.sync_hz;
        let start = self.start_utc_s as f64;
        let transits = self
            .trains
            .iter()
            .map(|train| {
                let (t0, t1) = train.window_s(duration);
                let mut peak = vec![0.0f64; self.array.elements.len()];
                let mut t = t0;
                while t <= t1 {
                    for (i, e) in self.array.elements.iter().enumerate() {
                        let b = train.field_ut(t, Self::element_point(e.lateral_m));
                        peak[i] = peak[i].max(b[0].abs());
                    }
                    t += 0.02;
                }
                let nearest_index = if train.side > 0.0 { peak.len() - 1 } else { 0 };
                let reference = peak[nearest_index].max(1e-12);
                TransitTruth {
                    start_unix_s: start + t0,
                    end_unix_s: start + t1,
                    side: if train.side > 0.0 { "right" } else { "left" }.to_owned(),
                    nearest_element: self.array.elements[nearest_index].element,
                    stopped: train.stop.is_some(),
                    speed_mps: train.speed_mps,
                    normalized: peak.iter().map(|p| p / reference).collect(),
                    peak_ut: peak,
                }
            })
            .collect();
        StationTruth {
            traction_hz: self.traction_hz,
            harmonics: HARMONICS.to_vec(),
            track_offset_m: TRACK_OFFSET_M,
            transits,
            noise_ut: [
                ("pni".to_owned(), crate::sensors::Family::Pni.noise_ut()),
                ("kmx".to_owned(), crate::sensors::Family::Kmx.noise_ut()),
            ]
            .into_iter()
            .collect(),
        }
    }
}

impl Model for Station {
    fn samples(&self) -> u64 {
        self.samples
    }

    fn reading(&mut self, index: u64, rng: &mut ChaCha8Rng) -> Vec<ElementReading> {
        let t = index as f64 / self.sync_hz;
        let fields: Vec<Vec3> = self
            .array
            .elements
            .iter()
            .zip(&self.yaw_rad)
            .map(|(e, &yaw)| {
                let p = Self::element_point(e.lateral_m);
                let b = add(self.background_ut(t, p), self.trains_ut(t, p));
                // Platform frame (X track, Y right, Z up) to the element's FRD axes, turned
                // by its small yaw error.
                let (s, c) = yaw.sin_cos();
                [c * b[0] + s * b[1], -s * b[0] + c * b[1], -b[2]]
            })
            .collect();
        let force = [
            0.005 * normal(rng),
            0.005 * normal(rng),
            -STANDARD_GRAVITY_MPS2,
        ];
        self.array.read(&fields, force, rng)
    }

    fn fix(&self, second: u64, rng: &mut ChaCha8Rng) -> Option<GnssFix> {
        // The station: the antenna on the platform, standing still.
        let (lat, lon) =
            ORIGIN.to_geodetic([1200.0 + 0.3 * normal(rng), -800.0 + 0.3 * normal(rng), 0.0]);
        Some(GnssFix {
            utc_s: self.start_utc_s + second as i64,
            latitude_deg: lat,
            longitude_deg: lon,
            altitude_m: ORIGIN.altitude_m + 0.5 * normal(rng),
            speed_mps: (0.02 * normal(rng)).abs(),
            course_deg: None,
        })
    }
}
