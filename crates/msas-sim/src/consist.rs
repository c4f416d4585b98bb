//! A train's magnetic signature as another vehicle sees it: the wheelsets (magnetised steel
//! near the rails) and the on-board equipment (traction converters, auxiliaries), a dipole
//! whose moment varies at a few hertz, the pattern the thesis sees synchronised across the
//! array after filtering (chapter 5). Shared by the station scenario, where trains pass the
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

/// The on-board source.
#[derive(Debug, Clone)]
pub(crate) struct Onboard {
    /// Distance behind the front, m.
    pub offset_m: f64,
    moment_am2: Vec3,
    /// (frequency Hz, relative amplitude, phase); amplitudes sum to 1.
    tones: Vec<(f64, f64, f64)>,
}

impl Onboard {
    /// A random source: 150–300 A·m² along the track, three tones between 1.8 and 3.5 Hz.
    pub fn random(rng: &mut ChaCha8Rng) -> Self {
        let amps: Vec<f64> = (0..3).map(|_| rng.random_range(0.3..1.0)).collect();
        let total: f64 = amps.iter().sum();
        let m = rng.random_range(150.0..300.0);
        Onboard {
            offset_m: rng.random_range(8.0..20.0),
            moment_am2: [
                m,
                m * rng.random_range(-0.3..0.3),
                m * rng.random_range(-0.3..0.3),
            ],
            tones: amps
                .iter()
                .map(|a| {
                    (
                        rng.random_range(1.8..3.5),
                        a / total,
                        rng.random_range(0.0..std::f64::consts::TAU),
                    )
                })
                .collect(),
        }
    }

    fn modulation(&self, t: f64) -> f64 {
        self.tones
            .iter()
            .map(|&(f, a, phase)| a * (std::f64::consts::TAU * f * t + phase).sin())
            .sum()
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
}

impl Consist {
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
            .filter_map(|&(offset, moment)| {
                let x = at.front_m - at.direction * offset;
                ((x - point[0]).abs() < WHEELSET_WINDOW_M).then_some(Dipole {
                    position_m: [x, at.track_y_m, at.rail_z_m + WHEELSET_HEIGHT_M],
                    moment_am2: moment,
                })
            })
            .collect();
        dipoles_field_ut(&dipoles, point)
    }

    /// The whole field at time `t` (the modulation's clock), µT.
    pub fn field_ut(&self, at: Placement, t: f64, point: Vec3) -> Vec3 {
        let m = self.onboard.modulation(t);
        let onboard = self.onboard_envelope_ut(at, point).map(|v| v * m);
        add(self.wheelsets_ut(at, point), onboard)
    }
}
