//! The station scenario (thesis chapter 5): the array lies still on a platform between two
//! tracks, perpendicular to them, X along the track. The traction current (16.7 Hz and its
//! harmonics, in catenaries and rails) dominates Y and Z; now and then a neighbouring train
//! passes at low speed on either side, some stopping in front of the array.

use std::collections::BTreeMap;

use rand::RngExt as _;
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

use crate::array::SimArray;
use crate::capture::ElementReading;
use crate::consist::{random_wheelsets, Consist, Onboard, Placement};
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
    /// RMS per axis of the environment's time-varying interference, µT (periods 0.3-20 s,
    /// mostly common to the array; see [`crate::world::Interference`]): a station's stray
    /// currents, signalling and distant traffic. 0.09 by default, fitted so that the filtered
    /// PNI floor is the thesis's 0.05 µT (§5.2); the KMX floor, its own noise's, stays near
    /// 0.11 µT where the thesis found 0.2. 0 is the quiet platform.
    pub interference_ut: f64,
}

impl Default for StationOptions {
    /// The thesis's Weßling recording: 25 minutes, four transits.
    fn default() -> Self {
        StationOptions {
            duration_s: 25 * 60,
            trains: 4,
            interference_ut: 0.09,
        }
    }
}

/// Distance of each track centre from the array centre, m (thesis §5.1).
pub const TRACK_OFFSET_M: f64 = 3.5;
/// Rail level below the platform, m.
const RAIL_LEVEL_M: f64 = -0.76;
/// Catenary height above the rail, m.
const CATENARY_HEIGHT_M: f64 = 5.5;
/// Along-track distance from the array within which a transit counts as under way, m.
const TRANSIT_REACH_M: f64 = 10.0;
/// Where a train's front is when it starts, before the array, m.
const APPROACH_M: f64 = 80.0;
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
    consist: Consist,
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
        self.direction * (self.travelled_m(t) - APPROACH_M)
    }

    /// Distance travelled since `start_s`, m.
    fn travelled_m(&self, t: f64) -> f64 {
        let dt = t - self.start_s;
        match self.stop {
            None => self.speed_mps * dt.max(0.0),
            Some((stop_at, stop_s)) => {
                // Constant speed to the stop point, stand, then go on.
                let d_stop = stop_at + APPROACH_M;
                let t_stop = d_stop / self.speed_mps;
                if dt < t_stop {
                    self.speed_mps * dt.max(0.0)
                } else if dt < t_stop + stop_s {
                    d_stop
                } else {
                    d_stop + self.speed_mps * (dt - t_stop - stop_s)
                }
            }
        }
    }

    fn placement(&self, t: f64) -> Placement {
        Placement {
            front_m: self.front_m(t),
            direction: self.direction,
            track_y_m: self.side * TRACK_OFFSET_M,
            rail_z_m: RAIL_LEVEL_M,
            travelled_m: self.travelled_m(t),
        }
    }

    fn field_ut(&self, t: f64, point: Vec3) -> Vec3 {
        self.consist.field_ut(self.placement(t), point)
    }

    /// Time span during which some wheelset is within reach of the array.
    fn window_s(&self, duration: f64) -> (f64, f64) {
        let mut start = f64::NAN;
        let mut end = f64::NAN;
        let step = 0.05;
        let mut t = self.start_s;
        while t < duration {
            let near = self
                .consist
                .wheelset_x_m(self.placement(t))
                .any(|x| x.abs() <= TRANSIT_REACH_M);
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
    interference: crate::world::Interference,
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
                let wheelsets = random_wheelsets(rng);
                Train {
                    side,
                    start_s: start,
                    speed_mps: rng.random_range(3.0..7.0),
                    stop: stops.then(|| (rng.random_range(5.0..20.0), rng.random_range(5.0..15.0))),
                    direction: if rng.random_bool(0.5) { 1.0 } else { -1.0 },
                    consist: {
                        let onboard = Onboard::random(rng);
                        Consist::new(wheelsets, onboard, rng)
                    },
                }
            })
            .collect();
        let yaw_rad = array
            .elements
            .iter()
            .map(|_| rng.random_range(-2.0f64..2.0).to_radians())
            .collect();
        // Drawn last, and only when asked for, so that a quiet platform's draws stay the same.
        let interference = crate::world::Interference::new(options.interference_ut, rng);
        Station {
            interference,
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
        b = add(b, self.interference.field_ut(t, point[1]));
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

    /// The noise floor an analysis through the thesis's chain should find outside transits,
    /// per family: the filtered background (currents' residual, noise-free) and the sensor's
    /// white noise and quantisation through the same filters, for the median element.
    fn noise_floors(&self) -> std::io::Result<BTreeMap<String, f64>> {
        let unfit = |e: String| {
            std::io::Error::new(
                std::io::ErrorKind::InvalidInput,
                format!(
                    "the thesis's neighbouring-train filters do not fit a {} Hz array with {} Hz \
                     traction: {e}",
                    self.sync_hz, self.traction_hz
                ),
            )
        };
        let chain = msas_dsp::neighbor_train_chain(self.sync_hz, self.traction_hz)
            .map_err(|e| unfit(e.to_string()))?;
        // White noise through the zero-phase chain: the energy of its impulse response.
        let n = (40.0 * self.sync_hz) as usize;
        let mut impulse = vec![0.0; n];
        impulse[n / 2] = 1.0;
        let gain = msas_dsp::sosfiltfilt(&chain, &impulse)
            .map(|y| y.iter().map(|v| v * v).sum::<f64>().sqrt())
            .map_err(|e| unfit(e.to_string()))?;
        // The background over a stretch without trains: the first minute, or up to the first.
        let quiet_end = self
            .trains
            .iter()
            .map(|t| t.start_s)
            .fold(60.0f64, f64::min)
            .max(20.0);
        let m = (quiet_end * self.sync_hz) as usize;
        // What each sensor reads of the background on its X axis (its cross-axis distortion
        // mixes in the large Y and Z currents), filtered; the median element per family.
        let families = [crate::sensors::Family::Pni, crate::sensors::Family::Kmx];
        families
            .into_iter()
            .map(|family| {
                let mut floors: Vec<f64> = self
                    .array
                    .elements
                    .iter()
                    .zip(&self.yaw_rad)
                    .map(|(e, &yaw)| {
                        let sensor = match family {
                            crate::sensors::Family::Pni => &e.pni,
                            crate::sensors::Family::Kmx => &e.kmx,
                        };
                        let p = Self::element_point(e.lateral_m);
                        let x: Vec<f64> = (0..m)
                            .map(|k| {
                                let b = self.background_ut(k as f64 / self.sync_hz, p);
                                let (s, c) = yaw.sin_cos();
                                let body = [c * b[0] + s * b[1], -s * b[0] + c * b[1], -b[2]];
                                sensor.distorted_ut(body)[0]
                            })
                            .collect();
                        let bg = msas_dsp::sosfiltfilt(&chain, &x)
                            .map(|y| {
                                let core = &y[y.len() / 4..3 * y.len() / 4];
                                (core.iter().map(|v| v * v).sum::<f64>() / core.len() as f64).sqrt()
                            })
                            .map_err(|e| unfit(e.to_string()))?;
                        let q = sensor.ut_per_count;
                        let sigma = (family.noise_ut().powi(2) + q * q / 12.0).sqrt();
                        Ok((bg * bg + (sigma * gain).powi(2)).sqrt())
                    })
                    .collect::<std::io::Result<_>>()?;
                floors.sort_by(f64::total_cmp);
                let name = match family {
                    crate::sensors::Family::Pni => "pni",
                    crate::sensors::Family::Kmx => "kmx",
                };
                Ok((
                    name.to_owned(),
                    floors.get(floors.len() / 2).copied().unwrap_or(0.0),
                ))
            })
            .collect()
    }

    /// The truth of the stay; an array whose rates the thesis's filters do not fit is an
    /// error (the truth's noise floors come through them).
    pub fn truth(&self) -> std::io::Result<StationTruth> {
        let duration = self.samples as f64 / self.sync_hz;
        let start = self.start_utc_s as f64;
        let noise_floor_ut = self.noise_floors()?;
        // A stretch stands out where its RMS is twice the floor's: an amplitude of 2√2 times
        // the floor's RMS.
        let visible_ut =
            2.0 * std::f64::consts::SQRT_2 * noise_floor_ut.get("pni").copied().unwrap_or(0.0);
        let transits = self
            .trains
            .iter()
            .map(|train| {
                let (w0, w1) = train.window_s(duration);
                let points: Vec<Vec3> = self
                    .array
                    .elements
                    .iter()
                    .map(|e| Self::element_point(e.lateral_m))
                    .collect();
                let nearest_index = if train.side > 0.0 {
                    points.len() - 1
                } else {
                    0
                };
                let mut peak = vec![0.0f64; points.len()];
                // The noise-free field of the train through the thesis's filter chain, as an
                // ideal array would see it after the analysis's filters.
                let from = (w0 - 30.0).max(0.0);
                let to = (w1 + 30.0).min(duration);
                let n = ((to - from) * self.sync_hz) as usize;
                let chain = msas_dsp::neighbor_train_chain(self.sync_hz, self.traction_hz)
                    .unwrap_or_default();
                let mut band_peak = vec![0.0f64; points.len()];
                let mut nearest_band = Vec::new();
                for (i, p) in points.iter().enumerate() {
                    let x: Vec<f64> = (0..n)
                        .map(|k| train.field_ut(from + k as f64 / self.sync_hz, *p)[0])
                        .collect();
                    peak[i] = x.iter().fold(0.0f64, |m, v| m.max(v.abs()));
                    if let Ok(y) = msas_dsp::sosfiltfilt(&chain, &x) {
                        band_peak[i] = y.iter().fold(0.0f64, |m, v| m.max(v.abs()));
                        if i == nearest_index {
                            nearest_band = y;
                        }
                    }
                }
                // The transit is where that filtered disturbance at the nearest element is
                // above 5 % of its largest value, or where that is higher, above what stands
                // out of the PNI noise floor (the detector's rule: RMS twice the floor's).
                let threshold = (0.05 * band_peak[nearest_index]).max(visible_ut);
                let above: Vec<usize> = (0..nearest_band.len())
                    .filter(|&k| nearest_band[k].abs() >= threshold)
                    .collect();
                let (t0, t1) = match (above.first(), above.last()) {
                    (Some(&a), Some(&b)) => (
                        from + a as f64 / self.sync_hz,
                        from + b as f64 / self.sync_hz,
                    ),
                    _ => (w0, w1),
                };
                let reference = peak[nearest_index].max(1e-12);
                let band_reference = band_peak[nearest_index].max(1e-12);
                TransitTruth {
                    start_unix_s: start + t0,
                    end_unix_s: start + t1,
                    side: if train.side > 0.0 { "right" } else { "left" }.to_owned(),
                    nearest_element: self.array.elements[nearest_index].element,
                    stopped: train.stop.is_some(),
                    speed_mps: train.speed_mps,
                    normalized: peak.iter().map(|p| p / reference).collect(),
                    peak_ut: peak,
                    band_normalized: band_peak.iter().map(|p| p / band_reference).collect(),
                    band_peak_ut: band_peak,
                }
            })
            .collect();
        Ok(StationTruth {
            traction_hz: self.traction_hz,
            harmonics: HARMONICS.to_vec(),
            track_offset_m: TRACK_OFFSET_M,
            noise_floor_ut,
            transits,
            noise_ut: [
                ("pni".to_owned(), crate::sensors::Family::Pni.noise_ut()),
                ("kmx".to_owned(), crate::sensors::Family::Kmx.noise_ut()),
            ]
            .into_iter()
            .collect(),
        })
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
