//! A train's magnetic signature as another vehicle sees it, from physical sources only: the
//! wheelsets (magnetised steel near the rails), whose remanent magnetisation is not uniform
//! round the wheel and so turns with it, at the wheel's rotation rate v/(πD) (1–2.5 Hz at a
//! platform's 3–7 m/s); and the on-board traction equipment, a dipole whose moment
//! alternates at the traction motors' supply frequency, proportional to the speed (pole pairs ×
//! gear ratio / (πD) per metre: 10–30 Hz at those speeds, above the analysis's 1–5 Hz band
//! once moving). Both follow the distance the train has travelled, so a standing train is
//! still. The pattern in the band is the thesis's (chapter 5): synchronised across the array,
//! fading toward its far end. Shared by the station scenario, where trains pass the
//! platform, and the drive, where a train on the neighbouring track meets the vehicle.

use rand::RngExt as _;
use rand_chacha::ChaCha8Rng;

use crate::field::{dipoles_field_ut, Dipole};
use crate::geometry::{add, Vec3};

/// Height of the wheelsets' magnetisation above the rail, m.
const WHEELSET_HEIGHT_M: f64 = 0.45;
/// Height of the on-board equipment above the rail, m.
const EQUIPMENT_HEIGHT_M: f64 = 1.0;
/// Wheelsets further along the track than this are left out of the field, m.
const WHEELSET_WINDOW_M: f64 = 40.0;
/// Wheel radius, m (a 0.92 m wheel, new).
const WHEEL_RADIUS_M: f64 = 0.46;

/// The on-board source: the traction equipment.
#[derive(Debug, Clone)]
pub(crate) struct Onboard {
    /// Distance behind the front, m.
    pub offset_m: f64,
    moment_am2: Vec3,
    /// Supply cycles of the traction motors per metre travelled: pole pairs × gear ratio /
    /// (π × wheel diameter).
    cycles_per_m: f64,
    /// Share of the moment that alternates (the rest is the equipment's steel, static).
    alternating: f64,
    phase: f64,
}

impl Onboard {
    /// A random source: 150–300 A·m² along the track, two pole pairs and a gear ratio of
    /// 4.5–7 on 0.92 m wheels (3.1–4.8 supply cycles per metre), 30–70 % of it alternating.
    pub fn random(rng: &mut ChaCha8Rng) -> Self {
        let m = rng.random_range(150.0..300.0);
        let gear_ratio = rng.random_range(4.5..7.0);
        Onboard {
            offset_m: rng.random_range(8.0..20.0),
            moment_am2: [
                m,
                m * rng.random_range(-0.3..0.3),
                m * rng.random_range(-0.3..0.3),
            ],
            cycles_per_m: 2.0 * gear_ratio / (std::f64::consts::PI * 2.0 * WHEEL_RADIUS_M),
            alternating: rng.random_range(0.3..0.7),
            phase: rng.random_range(0.0..std::f64::consts::TAU),
        }
    }

    /// The moment's scale after `travelled_m`.
    fn modulation(&self, travelled_m: f64) -> f64 {
        let supply = (std::f64::consts::TAU * self.cycles_per_m * travelled_m + self.phase).sin();
        (1.0 - self.alternating) + self.alternating * supply
    }
}

/// The turning part of a wheelset's magnetisation: its moment, A·m², and angle at rest.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Remanence {
    moment_am2: f64,
    phase: f64,
}

impl Remanence {
    /// 10–40 % of the wheelset's static moment, at a random angle.
    pub fn random(static_am2: Vec3, rng: &mut ChaCha8Rng) -> Self {
        let m = (static_am2[0].powi(2) + static_am2[1].powi(2) + static_am2[2].powi(2)).sqrt();
        Remanence {
            moment_am2: m * rng.random_range(0.1..0.4),
            phase: rng.random_range(0.0..std::f64::consts::TAU),
        }
    }

    /// The moment after `travelled_m` (it turns in the wheel's plane, X and Z), A·m².
    fn moment_am2(self, travelled_m: f64) -> Vec3 {
        let angle = travelled_m / WHEEL_RADIUS_M + self.phase;
        [
            self.moment_am2 * angle.cos(),
            0.0,
            self.moment_am2 * angle.sin(),
        ]
    }
}

/// Wheelsets of 2–4 cars, 26 m long, two bogies of two axles each: (distance behind the front
/// m, moment A·m²).
pub(crate) fn random_wheelsets(rng: &mut ChaCha8Rng) -> Vec<(f64, Vec3)> {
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
    wheelsets
}

/// A train's sources.
#[derive(Debug, Clone)]
pub(crate) struct Consist {
    /// Wheelset offsets behind the front, m, with their dipole moments.
    pub wheelsets: Vec<(f64, Vec3)>,
    /// The turning part of each wheelset's magnetisation, in the same order.
    pub remanence: Vec<Remanence>,
    pub onboard: Onboard,
}

/// Where a train is: in a frame with X along its track, Y across, Z up.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Placement {
    /// Position of the front along the track, m.
    pub front_m: f64,
    /// +1 when moving toward +X, −1 toward −X.
    pub direction: f64,
    /// Lateral position of the track centre, m.
    pub track_y_m: f64,
    /// Height of the rails, m.
    pub rail_z_m: f64,
    /// Distance the train has travelled (its odometer), m.
    pub travelled_m: f64,
}

impl Consist {
    /// A consist of these wheelsets and on-board equipment, each wheelset's turning
    /// remanence drawn.
    pub fn new(wheelsets: Vec<(f64, Vec3)>, onboard: Onboard, rng: &mut ChaCha8Rng) -> Self {
        let remanence = wheelsets
            .iter()
            .map(|&(_, m)| Remanence::random(m, rng))
            .collect();
        Consist {
            wheelsets,
            remanence,
            onboard,
        }
    }

    /// Positions of the wheelsets along the track.
    pub fn wheelset_x_m(&self, at: Placement) -> impl Iterator<Item = f64> + '_ {
        self.wheelsets
            .iter()
            .map(move |&(offset, _)| at.front_m - at.direction * offset)
    }

    /// Length from the front to the last wheelset, m.
    pub fn length_m(&self) -> f64 {
        self.wheelsets
            .iter()
            .map(|w| w.0)
            .fold(self.onboard.offset_m, f64::max)
    }

    /// The on-board source's field at unit modulation (its envelope), µT.
    pub fn onboard_envelope_ut(&self, at: Placement, point: Vec3) -> Vec3 {
        Dipole {
            position_m: [
                at.front_m - at.direction * self.onboard.offset_m,
                at.track_y_m,
                at.rail_z_m + EQUIPMENT_HEIGHT_M,
            ],
            moment_am2: self.onboard.moment_am2,
        }
        .field_ut(point)
    }

    /// The wheelsets' field, µT.
    pub fn wheelsets_ut(&self, at: Placement, point: Vec3) -> Vec3 {
        let dipoles: Vec<Dipole> = self
            .wheelsets
            .iter()
            .zip(&self.remanence)
            .filter_map(|(&(offset, moment), &turning)| {
                let x = at.front_m - at.direction * offset;
                ((x - point[0]).abs() < WHEELSET_WINDOW_M).then(|| Dipole {
                    position_m: [x, at.track_y_m, at.rail_z_m + WHEELSET_HEIGHT_M],
                    moment_am2: add(moment, turning.moment_am2(at.travelled_m)),
                })
            })
            .collect();
        dipoles_field_ut(&dipoles, point)
    }

    /// The whole field, µT.
    pub fn field_ut(&self, at: Placement, point: Vec3) -> Vec3 {
        let m = self.onboard.modulation(at.travelled_m);
        let onboard = self.onboard_envelope_ut(at, point).map(|v| v * m);
        add(self.wheelsets_ut(at, point), onboard)
    }
}
