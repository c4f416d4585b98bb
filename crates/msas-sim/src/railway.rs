//! What a service train meets on the network besides the buried objects' field: the line's
//! grade, the car body's lateral play and roll and the wheelsets' hunting, the vehicle that
//! carries the array (its own field, its wheelsets' turning remanence, where the array is
//! mounted, its wheels' wear), an ordinary receiver's correlated errors and its trouble near
//! the portals, and trains passing on the other track. Each is one of the network scenario's
//! options; docs/simulator.md gives each value's source.

use rand::RngExt as _;
use rand_chacha::ChaCha8Rng;

use crate::consist::{random_wheelsets, Consist, Onboard, Placement};
use crate::drive::{normal, SENSOR_HEIGHT_M};
use crate::field::Dipole;
use crate::geometry::{add, Vec3};

/// The line's gradient along track A (the parallel track and the crossover share it):
/// constant stretches of 750-2 500 m joined by vertical curves of [`VERTICAL_RADIUS_M`], each
/// stretch's gradient drawn within ±`max_permille`; and the rails' height, its integral.
#[derive(Debug, Clone)]
pub(crate) struct Grade {
    /// (m along A, rise per metre) at the control points.
    points: Vec<(f64, f64)>,
    /// The rails' height every metre from [`Grade::FROM_M`], m.
    heights_m: Vec<f64>,
}

/// Radius of a vertical curve, m: EN 13803's recommended 0.35 V² (V in km/h) for 170 km/h.
const VERTICAL_RADIUS_M: f64 = 10_000.0;

/// The shortest and longest stretch of one gradient, m: at least a 740 m freight train (TSI
/// OPE's longest), so that a train spans no more than two gradients.
const GRADE_STRETCH_M: (f64, f64) = (750.0, 2500.0);

/// Height of the rails at A's start, m.
const BASE_HEIGHT_M: f64 = 520.0;

impl Grade {
    /// Where the heights start, m along A.
    const FROM_M: f64 = -3000.0;

    pub fn new(length_m: f64, max_permille: f64, rng: &mut ChaCha8Rng) -> Self {
        let mut points = Vec::new();
        let mut at = Self::FROM_M;
        let max = max_permille / 1000.0;
        let draw = |rng: &mut ChaCha8Rng| {
            if max > 0.0 {
                rng.random_range(-max..=max)
            } else {
                0.0
            }
        };
        let mut grade = draw(rng);
        while at < length_m + 3000.0 {
            let len = rng.random_range(GRADE_STRETCH_M.0..GRADE_STRETCH_M.1);
            let next = draw(rng);
            points.push((at, grade));
            points.push((at + len - VERTICAL_RADIUS_M * (next - grade).abs(), grade));
            at += len;
            grade = next;
        }
        let mut out = Grade {
            points,
            heights_m: Vec::new(),
        };
        let n = (length_m + 3000.0 - Self::FROM_M) as usize + 1;
        let mut h = 0.0;
        let mut heights_m = Vec::with_capacity(n);
        for k in 0..n {
            heights_m.push(h);
            h += out.at(Self::FROM_M + k as f64 + 0.5);
        }
        let zero = out.height_at(&heights_m, 0.0);
        out.heights_m = heights_m
            .into_iter()
            .map(|x| x - zero + BASE_HEIGHT_M)
            .collect();
        out
    }

    fn height_at(&self, heights_m: &[f64], on_a_m: f64) -> f64 {
        let x = (on_a_m - Self::FROM_M).max(0.0);
        let k = (x.floor() as usize).min(heights_m.len().saturating_sub(2));
        match (heights_m.get(k), heights_m.get(k + 1)) {
            (Some(a), Some(b)) => a + (b - a) * (x - k as f64).min(1.0),
            _ => BASE_HEIGHT_M,
        }
    }

    /// The rails' height at `on_a_m`, m.
    pub fn height_m(&self, on_a_m: f64) -> f64 {
        if self.heights_m.is_empty() {
            return BASE_HEIGHT_M;
        }
        self.height_at(&self.heights_m, on_a_m)
    }

    /// A level line.
    pub fn level() -> Self {
        Grade {
            points: Vec::new(),
            heights_m: Vec::new(),
        }
    }

    /// The gradient at `on_a_m`, rise per metre in the direction of increasing `along_m`.
    pub fn at(&self, on_a_m: f64) -> f64 {
        let i = self.points.partition_point(|p| p.0 <= on_a_m);
        match (i.checked_sub(1).map(|k| self.points[k]), self.points.get(i)) {
            (Some(a), Some(b)) if b.0 > a.0 => a.1 + (b.1 - a.1) * (on_a_m - a.0) / (b.0 - a.0),
            (Some(a), _) => a.1,
            (None, Some(b)) => b.1,
            (None, None) => 0.0,
        }
    }
}

/// One sinusoid of a motion in distance: amplitude, wavelength in m, phase.
#[derive(Debug, Clone, Copy)]
struct Wave {
    amplitude: f64,
    wavelength_m: f64,
    phase: f64,
}

impl Wave {
    fn random(amplitude: f64, wavelength_m: (f64, f64), rng: &mut ChaCha8Rng) -> Self {
        Wave {
            amplitude,
            wavelength_m: rng.random_range(wavelength_m.0..wavelength_m.1),
            phase: rng.random_range(0.0..std::f64::consts::TAU),
        }
    }

    fn at(self, distance_m: f64) -> f64 {
        self.amplitude * (std::f64::consts::TAU * distance_m / self.wavelength_m + self.phase).sin()
    }
}

/// Amplitude of the wheelsets' hunting, m (issue figures for a worn profile: ±5 mm).
pub(crate) const HUNTING_M: f64 = 0.005;

/// Wavelength range of the wheelsets' hunting, m (Klingel's kinematic wavelength
/// 2π√(r₀·s/(2λ)) for 0.46 m wheels, 0.75 m half gauge and conicities 0.05-0.2: 12-23 m;
/// the 8-16 m for worn, steeper profiles).
const HUNTING_WAVELENGTH_M: (f64, f64) = (8.0, 16.0);

/// A run's car body on its track: lateral play (two slow waves over 60-300 m whose sum
/// reaches the run's amplitude), the wheelsets' hunting, and roll (two waves over 100-400 m).
/// All follow the distance the train has driven, so a standing train is still.
#[derive(Debug, Clone)]
pub(crate) struct Body {
    play: [Wave; 2],
    hunting: Wave,
    roll: [Wave; 2],
}

impl Body {
    /// `play_m`: the run's lateral play amplitude, m; `roll_rad`: its roll amplitude.
    pub fn new(play_m: f64, roll_rad: f64, rng: &mut ChaCha8Rng) -> Self {
        Body {
            play: [
                Wave::random(0.6 * play_m, (60.0, 150.0), rng),
                Wave::random(0.4 * play_m, (150.0, 300.0), rng),
            ],
            hunting: Wave::random(
                if play_m > 0.0 { HUNTING_M } else { 0.0 },
                HUNTING_WAVELENGTH_M,
                rng,
            ),
            roll: [
                Wave::random(0.6 * roll_rad, (100.0, 250.0), rng),
                Wave::random(0.4 * roll_rad, (250.0, 400.0), rng),
            ],
        }
    }

    /// A body without play or roll.
    pub fn rigid() -> Self {
        let still = Wave {
            amplitude: 0.0,
            wavelength_m: 1.0,
            phase: 0.0,
        };
        Body {
            play: [still; 2],
            hunting: still,
            roll: [still; 2],
        }
    }

    /// The array's lateral offset from the track's centre after `odometer_m`, m (right).
    pub fn lateral_m(&self, odometer_m: f64) -> f64 {
        self.play[0].at(odometer_m) + self.play[1].at(odometer_m) + self.hunting.at(odometer_m)
    }

    /// The body's roll after `odometer_m`, rad (right side down).
    pub fn roll_rad(&self, odometer_m: f64) -> f64 {
        self.roll[0].at(odometer_m) + self.roll[1].at(odometer_m)
    }
}

/// `v` (body axes, FRD) as the body sees it rolled by `roll_rad` (right side down).
pub(crate) fn rolled(v: Vec3, roll_rad: f64) -> Vec3 {
    let (s, c) = roll_rad.sin_cos();
    [v[0], c * v[1] + s * v[2], -s * v[1] + c * v[2]]
}

/// The vehicle that carries the array.
#[derive(Debug, Clone)]
pub(crate) struct Vehicle {
    /// The array's height above the standard mounting, m (worn wheels lower it).
    pub height_m: f64,
    /// The array's lateral offset from the vehicle's centre line, m (right).
    pub lateral_m: f64,
    /// The vehicle's steel and equipment (body axes, FRD).
    own: Dipole,
    /// The nearest wheelset's turning remanence: moment A·m², angle at rest.
    remanence: (f64, f64),
}

/// The train's own steel and equipment ahead of the array (body axes, FRD).
const TRAIN_DIPOLE: Dipole = Dipole {
    position_m: [2.5, 0.0, -0.6],
    moment_am2: [150.0, 0.0, 100.0],
};

/// The nearest wheelset, 2.0 m ahead of the array, its magnetisation 0.45 m above the rail
/// (body axes, FRD, from the array at its standard height).
const WHEELSET_FROM_ARRAY_M: Vec3 = [2.0, 0.0, SENSOR_HEIGHT_M - 0.45];

/// Wheel radius, m (a 0.92 m wheel, new).
const WHEEL_RADIUS_M: f64 = 0.46;

impl Vehicle {
    /// The test runs' train: the array at its standard mounting, lowered by its wheels'
    /// wear; its wheelset's turning moment 10-30 A·m².
    pub fn test_train(wheel_wear_m: f64, rng: &mut ChaCha8Rng) -> Self {
        Vehicle {
            height_m: -wheel_wear_m,
            lateral_m: 0.0,
            own: TRAIN_DIPOLE,
            remanence: (
                rng.random_range(10.0..30.0),
                rng.random_range(0.0..std::f64::consts::TAU),
            ),
        }
    }

    /// Another vehicle (a measuring car): the array 2-5 cm higher and up to 2 cm to the
    /// side, its own steel (100-250 A·m², 2-3.5 m ahead or behind), its own wheelset
    /// remanence.
    pub fn other(rng: &mut ChaCha8Rng) -> Self {
        let m = rng.random_range(100.0..250.0);
        Vehicle {
            height_m: rng.random_range(0.02..0.05),
            lateral_m: rng.random_range(-0.02..0.02),
            own: Dipole {
                // Its bogie and equipment 2-3.5 m ahead of or behind the array, as the
                // test train's are 2.5 m ahead: 1-3 µT at the array.
                position_m: [
                    rng.random_range(2.0..3.5) * if rng.random_bool(0.5) { 1.0 } else { -1.0 },
                    rng.random_range(-0.5..0.5),
                    rng.random_range(-1.0..-0.4),
                ],
                moment_am2: [
                    m * rng.random_range(-1.0..1.0),
                    m * rng.random_range(-0.3..0.3),
                    m * rng.random_range(0.3..1.0),
                ],
            },
            remanence: (
                rng.random_range(10.0..30.0),
                rng.random_range(0.0..std::f64::consts::TAU),
            ),
        }
    }

    /// The same vehicle on another run: its wheels stand at another angle at the start (a
    /// wheelset's angle at a place is the run's own, as wheels slip and runs start
    /// anywhere).
    pub fn on_another_run(&self, rng: &mut ChaCha8Rng) -> Self {
        let mut out = self.clone();
        out.remanence.1 = rng.random_range(0.0..std::f64::consts::TAU);
        out
    }

    /// The vehicle's own field at the element `lateral_m` from the array's centre after
    /// `odometer_m` (signed: backing turns the wheels back), body axes, µT.
    pub fn own_field_ut(&self, lateral_m: f64, odometer_m: f64) -> Vec3 {
        let at = [0.0, lateral_m + self.lateral_m, -self.height_m];
        let angle = odometer_m / WHEEL_RADIUS_M + self.remanence.1;
        let turning = Dipole {
            position_m: WHEELSET_FROM_ARRAY_M,
            moment_am2: [
                self.remanence.0 * angle.cos(),
                0.0,
                self.remanence.0 * angle.sin(),
            ],
        };
        add(self.own.field_ut(at), turning.field_ut(at))
    }
}

/// An ordinary receiver's position errors over a run: a first-order Gauss-Markov process
/// per axis (σ drawn per run, correlation time 30-120 s), worse near the portals, and no fix
/// for a few seconds after the train leaves the tunnel.
#[derive(Debug, Clone)]
pub(crate) struct ReceiverErrors {
    /// East and north error at each second, m.
    per_second: Vec<[f64; 2]>,
    pub sigma_m: f64,
    /// The stretch before a portal where multipath and the cutting's walls degrade fixes, m.
    pub degraded_m: f64,
    /// Seconds after leaving the tunnel before the first fix.
    pub reacquire_s: f64,
}

impl ReceiverErrors {
    pub fn new(seconds: usize, sigma_m: (f64, f64), rng: &mut ChaCha8Rng) -> Self {
        let sigma: f64 = rng.random_range(sigma_m.0..=sigma_m.1);
        let tau_s: f64 = rng.random_range(30.0..120.0);
        let a: f64 = (-1.0 / tau_s).exp();
        let b = (1.0 - a * a).sqrt() * sigma;
        let mut e = [sigma * normal(rng), sigma * normal(rng)];
        let per_second = (0..seconds)
            .map(|_| {
                e = [a * e[0] + b * normal(rng), a * e[1] + b * normal(rng)];
                e
            })
            .collect();
        ReceiverErrors {
            per_second,
            sigma_m: sigma,
            degraded_m: rng.random_range(100.0..300.0),
            reacquire_s: rng.random_range(2.0..8.0),
        }
    }

    /// The error of the fix at `second`, `portal_m` from the nearest portal outside the
    /// tunnel: the correlated error, plus near a portal white noise of up to twice σ.
    pub fn error_m(&self, second: usize, portal_m: f64, rng: &mut ChaCha8Rng) -> [f64; 2] {
        let e = self.per_second.get(second).copied().unwrap_or([0.0; 2]);
        let near = (1.0 - portal_m / self.degraded_m).clamp(0.0, 1.0);
        let extra = 2.0 * self.sigma_m * near;
        [e[0] + extra * normal(rng), e[1] + extra * normal(rng)]
    }
}

/// A train on the other track passing the array.
#[derive(Debug, Clone)]
pub(crate) struct Passing {
    pub consist: Consist,
    /// When its front passes the array, sample index.
    pub meet_index: usize,
    /// Its speed, m/s.
    pub speed_mps: f64,
    /// +1 along increasing `along_m`, −1 against.
    pub direction: f64,
}

/// The passing trains' field is computed within this distance of the array, m.
const PASSING_WINDOW_M: f64 = 150.0;

impl Passing {
    /// A train of 2-4 cars at 20-40 m/s meeting the array at `meet_index`, in either
    /// direction (oncoming two times in three).
    pub fn random(meet_index: usize, rng: &mut ChaCha8Rng) -> Self {
        Passing {
            consist: Consist::new(random_wheelsets(rng), Onboard::random(rng), rng),
            meet_index,
            speed_mps: rng.random_range(20.0..40.0),
            direction: if rng.random_range(0.0..1.0) < 2.0 / 3.0 {
                -1.0
            } else {
                1.0
            },
        }
    }

    /// Its field at the element `lateral_m` (right of the own track's centre), body axes
    /// (FRD), µT: `dt_s` after the meeting, with the array `ahead_m` further along the track
    /// than at the meeting, the other track `other_m` to the right (negative: left).
    pub fn field_ut(&self, dt_s: f64, ahead_m: f64, other_m: f64, lateral_m: f64) -> Vec3 {
        let front_m = self.direction * self.speed_mps * dt_s - ahead_m;
        let tail_m = front_m - self.direction * self.consist.length_m();
        if front_m.min(tail_m) > PASSING_WINDOW_M || front_m.max(tail_m) < -PASSING_WINDOW_M {
            return [0.0; 3];
        }
        let at = Placement {
            front_m,
            direction: self.direction,
            track_y_m: other_m,
            rail_z_m: -SENSOR_HEIGHT_M,
            travelled_m: 1000.0 + self.speed_mps * dt_s,
        };
        // The track frame has Z up; the body's Z points down.
        let b = self.consist.field_ut(at, [0.0, lateral_m, 0.0]);
        [b[0], b[1], -b[2]]
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use rand::SeedableRng as _;

    use super::*;
    use crate::geometry::norm;

    #[test]
    fn the_grade_stays_within_its_bound_and_changes_through_vertical_curves() {
        let grade = Grade::new(5000.0, 12.5, &mut ChaCha8Rng::seed_from_u64(4));
        let g: Vec<f64> = (0..5000).map(|m| grade.at(f64::from(m))).collect();
        assert!(g.iter().all(|x| x.abs() <= 0.0125 + 1e-12));
        // Not level: the line climbs and falls by metres.
        assert!(g.iter().map(|x| x.abs()).fold(0.0, f64::max) > 0.005);
        // Within a vertical curve the gradient changes by 1/R per metre.
        for w in g.windows(2) {
            assert!((w[1] - w[0]).abs() <= 1.0 / VERTICAL_RADIUS_M + 1e-12);
        }
        // The heights are the gradient's integral.
        for m in [100.0, 1700.0, 4200.0] {
            let slope = grade.height_m(m + 0.5) - grade.height_m(m - 0.5);
            assert!(
                (slope - grade.at(m)).abs() < 1e-4,
                "{slope} {}",
                grade.at(m)
            );
        }
        assert!((grade.height_m(0.0) - BASE_HEIGHT_M).abs() < 1e-9);
        let level = Grade::new(5000.0, 0.0, &mut ChaCha8Rng::seed_from_u64(4));
        assert_eq!(level.at(1234.0), 0.0);
        assert!((level.height_m(2000.0) - BASE_HEIGHT_M).abs() < 1e-9);
    }

    #[test]
    fn the_body_sways_within_its_play_and_hunts_at_its_wavelength() {
        let body = Body::new(0.03, 2f64.to_radians(), &mut ChaCha8Rng::seed_from_u64(2));
        let lateral: Vec<f64> = (0..20_000)
            .map(|k| body.lateral_m(f64::from(k) * 0.1))
            .collect();
        let max = lateral.iter().map(|x| x.abs()).fold(0.0, f64::max);
        assert!(max <= 0.03 + HUNTING_M + 1e-12 && max > 0.02, "{max}");
        let roll = (0..20_000)
            .map(|k| body.roll_rad(f64::from(k) * 0.1).abs())
            .fold(0.0, f64::max);
        assert!(
            roll <= 2f64.to_radians() + 1e-12 && roll > 1f64.to_radians(),
            "{roll}"
        );
        let wavelength = body.hunting.wavelength_m;
        assert!((8.0..16.0).contains(&wavelength));
        assert!(Body::rigid().lateral_m(123.0) == 0.0 && Body::rigid().roll_rad(9.0) == 0.0);
    }

    #[test]
    fn rolling_turns_the_lateral_axis_toward_the_vertical_and_keeps_the_length() {
        let g = [0.0, 0.0, -9.8];
        let r = rolled(g, 1f64.to_radians());
        assert!((norm(r) - 9.8).abs() < 1e-12);
        assert!((r[1] + 9.8 * 1f64.to_radians().sin()).abs() < 1e-12);
    }

    #[test]
    fn the_receiver_errors_have_their_sigma_and_are_correlated_over_tens_of_seconds() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let errors = ReceiverErrors::new(200_000, (2.0, 2.0), &mut rng);
        let e: Vec<f64> = errors.per_second.iter().map(|e| e[0]).collect();
        let var = e.iter().map(|x| x * x).sum::<f64>() / e.len() as f64;
        assert!((var.sqrt() - 2.0).abs() < 0.15, "σ {}", var.sqrt());
        // One second apart they are nearly the same; errors of independent fixes would not be.
        let lag1 = e.windows(2).map(|w| w[0] * w[1]).sum::<f64>() / (e.len() - 1) as f64;
        assert!(lag1 / var > 0.96, "{}", lag1 / var);
        // At the portal the fixes scatter three times as far; beyond the stretch not at all
        // more.
        let spread = |portal_m: f64, rng: &mut ChaCha8Rng| {
            let n = 4000;
            let s: f64 = (0..n)
                .map(|k| {
                    let x = errors.error_m(k, portal_m, rng)[0] - errors.per_second[k][0];
                    x * x
                })
                .sum();
            (s / n as f64).sqrt()
        };
        assert!((spread(0.0, &mut rng) - 4.0).abs() < 0.3);
        assert_eq!(spread(errors.degraded_m, &mut rng), 0.0);
    }

    #[test]
    fn a_passing_train_is_felt_while_it_passes_and_not_before() {
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let passing = Passing::random(0, &mut rng);
        let near = norm(passing.field_ut(0.3, 0.0, 4.0, 0.0));
        let far = norm(passing.field_ut(-30.0, 0.0, 4.0, 0.0));
        assert!(near > 0.05 && near < 20.0, "{near} µT beside it");
        assert_eq!(far, 0.0);
    }

    #[test]
    fn the_own_vehicle_field_turns_with_the_wheel_and_another_vehicle_differs() {
        let mut rng = ChaCha8Rng::seed_from_u64(9);
        let train = Vehicle::test_train(0.0, &mut rng);
        let period_m = std::f64::consts::TAU * WHEEL_RADIUS_M;
        let a = train.own_field_ut(0.2, 10.0);
        let b = train.own_field_ut(0.2, 10.0 + period_m);
        let c = train.own_field_ut(0.2, 10.0 + period_m / 2.0);
        assert!(norm(std::array::from_fn(|i| a[i] - b[i])) < 1e-9);
        let turning = norm(std::array::from_fn(|i| a[i] - c[i]));
        assert!(turning > 0.02 && turning < 2.0, "{turning} µT");
        let other = Vehicle::other(&mut rng);
        assert!((0.02..0.05).contains(&other.height_m));
        let d = other.own_field_ut(0.2, 10.0);
        let differs = norm(std::array::from_fn(|i| a[i] - d[i]));
        assert!(differs > 0.3 && differs < 8.0, "{differs} µT");
        // Either vehicle's own field at the array is of the order of a µT or a few.
        for v in [&train, &other] {
            for lateral in [-1.0, 0.0, 1.0] {
                let b = norm(v.own_field_ut(lateral, 0.0));
                assert!(b > 0.2 && b < 6.0, "{b} µT at {lateral} m");
            }
        }
    }
}
