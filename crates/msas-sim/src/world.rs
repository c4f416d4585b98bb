//! How hard the world of a drive is: what differs from run to run and what the road adds
//! that the route's own signature does not hold. The defaults put the localization benchmark
//! in the regime the thesis measured (chapter 4); [`World::ideal`] is the kind world of a
//! test that needs the signature alone.
//!
//! Every knob says where its default comes from.

use rand::RngExt as _;
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

use crate::field::Dipole;
use crate::geometry::Vec3;

/// The knobs of a drive's world.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct World {
    /// Standard deviation of a run's lateral offset in its lane, m. A car: 0.18 m, within the
    /// standard deviation of lateral position that lane-keeping studies measure for drivers
    /// on a straight road (0.15-0.35 m); thesis §4.2.1 names "slight position changes in the
    /// cross-velocity direction" as one cause of run-to-run differences. A train: 0.01 m
    /// (bound to its track; the wheelsets' play in the gauge).
    pub lateral_spread_m: f64,
    /// Largest lateral offset of a run, m (0.8: the lane leaves about that on either side).
    pub lateral_max_m: f64,
    /// Amplitude of the slow weave within a run (period about 37 m), m.
    pub weave_m: f64,
    /// Standard deviation of a run's GNSS speed scale error (a fraction): 0.0015, a bias of
    /// 0.015 m/s at the route's 10 m/s, within the u-blox M8's 0.05 m/s velocity accuracy
    /// (datasheet); 0.004 already spoils the fused estimates far beyond thesis Figure 4.4.
    pub speed_scale_sigma: f64,
    /// Delay of the GNSS speed behind the true speed, s: 0.2 s, the navigation filter's lag
    /// and the fix-to-output time of a u-blox M8 at 1 Hz (assumed, of the order the receiver
    /// description gives).
    pub speed_latency_s: f64,
    /// White noise on the GNSS speed, m/s (1 σ): 0.05, the u-blox M8's velocity accuracy
    /// (datasheet).
    pub speed_noise_mps: f64,
    /// RMS of the environment's magnetic interference per axis, µT: distant traffic, power
    /// lines and the city's stray currents, a field that changes in time (periods of 0.3 to
    /// 20 s) and not with the place; mostly common to the array, 30 % of it a gradient
    /// across it. 0.08 µT (urban magnetic noise of a few tens of nT to 0.1 µT; assumed).
    pub interference_ut: f64,
    /// Vehicles passing in the other lane, per km driven: 8 (a quiet campus road; thesis
    /// §4.2.1 names "other vehicles passing by" as the other cause).
    pub vehicles_per_km: f64,
    /// RMS per axis of what each PNI RM3100 sees of its own and no other sensor does, slowly
    /// varying (time constant [`World::drift_time_constant_s`]): the pole's vibration, the
    /// car's currents near it, flicker noise and temperature, µT. 0.2 (fitted: what the
    /// thesis's single-sensor accuracy of about 80 % at 25 m beside a fused 96 % asks of
    /// errors that differ from sensor to sensor; the model has no other source of them).
    pub pni_drift_ut: f64,
    /// The same for each Kionix KMX62, µT: 0.35 (fitted the same way, with the KMX below the
    /// PNI as in thesis §4.3; it has 25× the PNI's white noise, thesis Table 2.1).
    pub kmx_drift_ut: f64,
    /// Time constant of the sensors' drift, s: 0.5 (assumed).
    pub drift_time_constant_s: f64,
}

impl World {
    /// The thesis's road for a car (the default).
    pub const CAR: World = World {
        lateral_spread_m: 0.18,
        lateral_max_m: 0.8,
        weave_m: 0.10,
        speed_scale_sigma: 0.0015,
        speed_latency_s: 0.2,
        speed_noise_mps: 0.05,
        interference_ut: 0.08,
        vehicles_per_km: 8.0,
        pni_drift_ut: 0.2,
        kmx_drift_ut: 0.35,
        drift_time_constant_s: 0.5,
    };

    /// A train on its track: the same receiver and environment, no lane to wander in, no
    /// cars passing (neighbouring trains are `--passing-trains`).
    pub const TRAIN: World = World {
        lateral_spread_m: 0.01,
        lateral_max_m: 0.03,
        weave_m: 0.0,
        vehicles_per_km: 0.0,
        ..World::CAR
    };

    /// A person walking the route with the sensors on a trolley or a pole (short routes at
    /// 0.5-0.9 m/s): the same receiver and environment as the car, a narrower path than a
    /// lane (0.1 m, at most 0.3 m: walking a marked line), no traffic (a footpath). At
    /// walking pace the interference's 0.3-20 s periods fall at 0.2-18 m, inside the
    /// signature's band, and the receiver's 0.05 m/s speed noise is 7 % of the speed.
    pub const WALK: World = World {
        lateral_spread_m: 0.1,
        lateral_max_m: 0.3,
        weave_m: 0.05,
        vehicles_per_km: 0.0,
        ..World::CAR
    };

    /// The kind world: runs in the same place to within 0.15 m, GNSS speed exact but for
    /// 0.03 m/s of noise, no interference, no traffic.
    pub fn ideal(train: bool) -> World {
        World {
            lateral_spread_m: if train { 0.0 } else { 0.15 },
            lateral_max_m: if train { 0.0 } else { 0.4 },
            weave_m: if train { 0.0 } else { 0.05 },
            speed_scale_sigma: 0.0,
            speed_latency_s: 0.0,
            speed_noise_mps: 0.03,
            interference_ut: 0.0,
            vehicles_per_km: 0.0,
            pni_drift_ut: 0.0,
            kmx_drift_ut: 0.0,
            drift_time_constant_s: 0.5,
        }
    }

    /// The default world of a vehicle.
    pub fn default_for(train: bool) -> World {
        if train {
            World::TRAIN
        } else {
            World::CAR
        }
    }
}

fn normal(rng: &mut ChaCha8Rng) -> f64 {
    rng.sample(StandardNormal)
}

/// The environment's interference: a sum of sinusoids with random periods between 0.3 and
/// 20 s, per axis, scaled to the RMS asked for; a common part and a gradient across the
/// array.
#[derive(Debug, Clone)]
pub struct Interference {
    /// Per axis: (angular frequency rad/s, phase, amplitude µT) of the common part.
    common: [Vec<(f64, f64, f64)>; 3],
    /// The same for the gradient, µT per m of lateral position.
    gradient: [Vec<(f64, f64, f64)>; 3],
}

/// Components of each part and axis.
const TONES: usize = 24;

impl Interference {
    /// Interference of `rms_ut` per axis (none when 0).
    pub fn new(rms_ut: f64, rng: &mut ChaCha8Rng) -> Self {
        let mut part = |rms: f64| {
            std::array::from_fn(|_| {
                if rms <= 0.0 {
                    return Vec::new();
                }
                // Periods spread evenly in log between 0.3 and 20 s; equal amplitudes give
                // each tone rms / sqrt(TONES / 2).
                let a = rms * (2.0 / TONES as f64).sqrt();
                (0..TONES)
                    .map(|_| {
                        let period_s = (rng.random_range(0.3f64.ln()..20.0f64.ln())).exp();
                        let w = std::f64::consts::TAU / period_s;
                        (w, rng.random_range(0.0..std::f64::consts::TAU), a)
                    })
                    .collect()
            })
        };
        let common = part(rms_ut * 0.95);
        // The gradient is 30 % of the common RMS across the array's 2 m.
        let gradient = part(rms_ut * 0.3 / 2.0);
        Interference { common, gradient }
    }

    /// The common part (µT) and the gradient (µT/m) at time `t_s`, body axes: the field at
    /// lateral position y is `common + y · gradient`.
    pub fn at(&self, t_s: f64) -> (Vec3, Vec3) {
        let sum = |tones: &[(f64, f64, f64)]| {
            tones
                .iter()
                .map(|(w, phase, a)| a * (w * t_s + phase).sin())
                .sum::<f64>()
        };
        (
            std::array::from_fn(|axis| sum(&self.common[axis])),
            std::array::from_fn(|axis| sum(&self.gradient[axis])),
        )
    }

    /// The interference at time `t_s` at lateral position `lateral_m`, body axes, µT.
    pub fn field_ut(&self, t_s: f64, lateral_m: f64) -> Vec3 {
        let (common, gradient) = self.at(t_s);
        std::array::from_fn(|axis| common[axis] + lateral_m * gradient[axis])
    }
}

/// Every sensor's own slow drift: a first-order (AR(1)) process per axis, independent from
/// sensor to sensor, with its own random stream (so that a world without drift draws the
/// same numbers as before).
#[derive(Debug, Clone)]
pub struct Drift {
    /// Per element: PNI and KMX drift, µT.
    state: Vec<[Vec3; 2]>,
    rms_ut: [f64; 2],
    a: f64,
    rng: ChaCha8Rng,
}

impl Drift {
    /// The array's readings of the element fields `fields` with each sensor's own drift
    /// added (the array's plain reading without drift).
    pub fn read(
        drift: Option<&mut Drift>,
        array: &crate::array::SimArray,
        fields: &[Vec3],
        force: Vec3,
        rng: &mut ChaCha8Rng,
    ) -> Vec<crate::capture::ElementReading> {
        match drift {
            None => array.read(fields, force, rng),
            Some(drift) => {
                let own = drift.step();
                let with = |k: usize| -> Vec<Vec3> {
                    fields
                        .iter()
                        .zip(own)
                        .map(|(b, d)| std::array::from_fn(|i| b[i] + d[k][i]))
                        .collect()
                };
                let (pni, kmx) = (with(0), with(1));
                array.read_each(&pni, &kmx, force, rng)
            }
        }
    }

    /// Drift of `elements` sensors pairs at `fs_hz`; `None` when both RMS are zero.
    pub fn new(world: &World, elements: usize, fs_hz: f64, rng: &mut ChaCha8Rng) -> Option<Self> {
        if world.pni_drift_ut <= 0.0 && world.kmx_drift_ut <= 0.0 {
            return None;
        }
        let mut own = <ChaCha8Rng as rand::SeedableRng>::seed_from_u64(rng.random());
        let rms_ut = [world.pni_drift_ut, world.kmx_drift_ut];
        let state = (0..elements)
            .map(|_| rms_ut.map(|r| [(); 3].map(|_| r * normal(&mut own))))
            .collect();
        Some(Drift {
            state,
            rms_ut,
            a: (-1.0 / (fs_hz * world.drift_time_constant_s.max(1e-3))).exp(),
            rng: own,
        })
    }

    /// Advances one sample; the drift of element `i`'s PNI (0) and KMX (1), µT.
    pub fn step(&mut self) -> &[[Vec3; 2]] {
        let b = (1.0 - self.a * self.a).sqrt();
        for sensors in &mut self.state {
            for (family, v) in sensors.iter_mut().enumerate() {
                for x in v.iter_mut() {
                    *x = self.a * *x + b * self.rms_ut[family] * normal(&mut self.rng);
                }
            }
        }
        &self.state
    }
}

/// A vehicle in the other lane, met head-on.
#[derive(Debug, Clone, Copy)]
pub struct Oncoming {
    /// Time its centre is level with the array, s from the start of the drive.
    pub meet_s: f64,
    /// Closing speed, m/s.
    pub closing_mps: f64,
    /// Its lateral position, body frame (right positive), m.
    pub lateral_m: f64,
    /// Its magnetic moment in the body frame, A·m².
    pub moment_am2: Vec3,
}

/// Along-track reach beyond which an oncoming vehicle's field is left out, m.
pub const ONCOMING_REACH_M: f64 = 40.0;

impl Oncoming {
    /// A car: a moment of 50-250 A·m² (a car body's induced and remanent magnetisation,
    /// a few µT at 2 m), mostly along and below.
    pub fn random(meet_s: f64, own_speed_mps: f64, lane_m: f64, rng: &mut ChaCha8Rng) -> Self {
        let m = 50.0 * (5.0f64).powf(rng.random_range(0.0..1.0));
        Oncoming {
            meet_s,
            closing_mps: own_speed_mps + rng.random_range(8.0..14.0),
            lateral_m: lane_m + 0.3 * normal(rng),
            moment_am2: [
                m * rng.random_range(0.4..1.0),
                m * rng.random_range(-0.3..0.3),
                m * rng.random_range(0.2..0.8),
            ],
        }
    }

    /// Its field at lateral position `lateral_m` of the array at time `t_s`, body axes, µT;
    /// zero when it is beyond [`ONCOMING_REACH_M`].
    pub fn field_ut(&self, t_s: f64, lateral_m: f64) -> Vec3 {
        let x = -(t_s - self.meet_s) * self.closing_mps;
        if x.abs() > ONCOMING_REACH_M {
            return [0.0; 3];
        }
        Dipole {
            position_m: [x, self.lateral_m, -0.2],
            moment_am2: self.moment_am2,
        }
        .field_ut([0.0, lateral_m, 0.0])
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn interference_has_the_rms_asked_for_and_none_when_zero() {
        // 0.1 µT asked: 95 % of it common to the array, a gradient of 30 % across its 2 m.
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let i = Interference::new(0.1, &mut rng);
        // An hour at 50 Hz: every tone (0.3-20 s) many times over.
        let times: Vec<f64> = (0..180_000).map(|k| k as f64 * 0.02).collect();
        let rms = |f: &dyn Fn(f64) -> f64| {
            (times.iter().map(|&t| f(t).powi(2)).sum::<f64>() / times.len() as f64).sqrt()
        };
        for axis in 0..3 {
            let common = rms(&|t| i.field_ut(t, 0.0)[axis]);
            assert!(
                (common / 0.095 - 1.0).abs() < 0.05,
                "axis {axis}: {common} µT"
            );
            let across = rms(&|t| i.field_ut(t, 1.0)[axis] - i.field_ut(t, 0.0)[axis]);
            assert!(
                (across / 0.015 - 1.0).abs() < 0.1,
                "axis {axis}: {across} µT/m"
            );
        }
        let none = Interference::new(0.0, &mut rng);
        assert_eq!(none.field_ut(12.0, 1.0), [0.0; 3]);
    }

    #[test]
    fn an_oncoming_car_is_felt_most_on_its_side_and_only_while_near() {
        let mut rng = ChaCha8Rng::seed_from_u64(4);
        let car = Oncoming::random(10.0, 9.0, -3.5, &mut rng);
        let size = |v: Vec3| (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
        let near = size(car.field_ut(10.0, -1.0));
        let far = size(car.field_ut(10.0, 1.0));
        assert!(near > 2.0 * far && near > 0.05, "{near} {far}");
        assert_eq!(car.field_ut(20.0, -1.0), [0.0; 3]);
    }
}
