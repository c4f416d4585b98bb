//! The railway scenario: a small track network (two parallel tracks 4 m apart and a crossover
//! between them), a tunnel without GNSS that holds the crossover's switch, and a train with the
//! array across it driving survey runs (survey-grade GNSS) over every track and test runs
//! (an ordinary receiver) through the tunnel.
//!
//! Every run is a capture of its own, `DIR/survey-NN/` or `DIR/test-NN/` (`capture.txt`,
//! `truth.json` with the train's track and `along_m` every 0.1 s), beside `DIR/tracks.geojson`
//! (the network, CONTRACT §8) and `DIR/network.json` (the scenario: tracks, tunnel, runs). The
//! buried objects, the array's sensors and the train are the same in every run; the interference,
//! the sensors' drift, the speeds and the receiver's errors are each run's own.

use std::io::{self, BufWriter};
use std::path::{Path as FsPath, PathBuf};

use rand::{RngExt as _, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::array::SimArray;
use crate::capture::ElementReading;
use crate::drive::{normal, one_object, OBJECTS, ORIGIN, SENSOR_HEIGHT_M, STANDARD_GRAVITY_MPS2};
use crate::field::{dipoles_field_ut, Dipole};
use crate::geometry::{add, norm, Rotation, Vec3};
use crate::gnss::GnssFix;
use crate::railway::{rolled, Body, Grade, Passing, ReceiverErrors, Vehicle};
use crate::route::{Path, STEP_M};
pub use crate::truth::NetworkTruth;
use crate::truth::Truth;
use crate::world::{Drift, Interference, World};
use crate::{Model, SimOptions};

/// The scenario's knobs.
#[derive(Debug, Clone, PartialEq)]
pub struct NetworkOptions {
    /// Length of the two parallel tracks, m.
    pub length_m: f64,
    /// Distance between the parallel tracks' centre lines, m.
    pub spacing_m: f64,
    /// Where the crossover leaves track A, m along A.
    pub switch_m: f64,
    /// Length of the crossover along the tracks, m (a 1:9 double turnout between tracks 4 m
    /// apart is about 40 m).
    pub crossover_m: f64,
    /// The tunnel: from and to, m along A (the same stretch of B and of the crossover).
    pub tunnel_m: (f64, f64),
    /// A station throat: a second crossover Y from B back to A whose switch on B lies this
    /// far beyond the one where X joins B, m (a throat's switches lie 15-30 m apart); `None`
    /// for the one crossover alone.
    pub throat_m: Option<f64>,
    /// Survey runs per route (A, B, and A–crossover–B).
    pub survey_runs: u32,
    /// Test runs: in turn A–crossover–B, A, A–crossover–B, B.
    pub test_runs: u32,
    /// Range of the cruising speed, m/s.
    pub speed_mps: (f64, f64),
    /// How hard the world is ([`World::TRAIN`] by default).
    pub world: World,
    /// Every test run stops inside the tunnel for a time drawn from this range, s (a
    /// service stop at a signal: 30-120 s); `None` for runs that never stop.
    pub stop_s: Option<(f64, f64)>,
    /// Every second test run (test-02, test-04, …) stops 100 m beyond the tunnel's east
    /// portal, backs this far into the tunnel at half its cruising speed (at most 8 m/s), stops
    /// again and drives on to the end; `None` for runs that never reverse.
    pub reversal_m: Option<f64>,
    /// The trains' AC traction current, A: from what the auxiliaries draw standing to full
    /// load (issue figures for a 15 kV 16.7 Hz or 25 kV 50 Hz train: 200-1 000 A), at the
    /// array configuration's traction frequency; `None` for a world without.
    pub traction_a: Option<(f64, f64)>,
    /// A DC line instead (1.5 or 3 kV: issue figures 1-4 kA from standing to full load):
    /// the trains' current, A, most of it returning in the rails ([`DC_RAIL_SHARE`]); given,
    /// it replaces the AC traction. `None`: an AC line (or none, above).
    pub dc_traction_a: Option<(f64, f64)>,
    /// The test runs' receiver: the σ of its position error per axis, m, drawn per run from
    /// this range, correlated over 30-120 s, up to three times worse 100-300 m before a
    /// portal and silent for 2-8 s after the train leaves the tunnel; `None`: the drive's
    /// receiver (0.25 m, white).
    pub receiver_sigma_m: Option<(f64, f64)>,
    /// The line's steepest gradient, ‰ (stretches of 300-800 m, each drawn within ±this);
    /// `None`: level.
    pub grade_permille: Option<f64>,
    /// The car body's lateral play, m, its amplitude drawn per run from this range, with the
    /// wheelsets' hunting (±5 mm at 8-16 m); `None`: a rigid body on the track's centre.
    pub play_m: Option<(f64, f64)>,
    /// The car body's roll, degrees, its amplitude drawn per run from this range; `None`:
    /// level.
    pub roll_deg: Option<(f64, f64)>,
    /// The survey runs are driven by another vehicle than the test runs (a measuring car:
    /// its own field and wheelset remanence, the array 2-5 cm higher and up to 2 cm to the
    /// side) and the test train's wheels are worn by up to 4 cm; `false`: one vehicle, new
    /// wheels.
    pub other_survey_vehicle: bool,
    /// Trains passing on the other track during each test run.
    pub passing_trains: u32,
    /// `tracks.geojson` gives the rails' heights (a third coordinate, m), as an
    /// infrastructure manager's track data do; `false`: plane coordinates only, as
    /// OpenStreetMap's.
    pub heights: bool,
}

impl Default for NetworkOptions {
    fn default() -> Self {
        NetworkOptions {
            length_m: 2500.0,
            spacing_m: 4.0,
            switch_m: 1200.0,
            crossover_m: 40.0,
            tunnel_m: (600.0, 1900.0),
            throat_m: Some(20.0),
            survey_runs: 2,
            test_runs: 4,
            speed_mps: (12.0, 20.0),
            world: World::TRAIN,
            stop_s: Some((30.0, 120.0)),
            reversal_m: Some(650.0),
            traction_a: Some((200.0, 1000.0)),
            dc_traction_a: None,
            receiver_sigma_m: Some((1.5, 3.0)),
            grade_permille: Some(12.5),
            play_m: Some((0.02, 0.04)),
            roll_deg: Some((1.0, 2.0)),
            other_survey_vehicle: true,
            passing_trains: 2,
            heights: true,
        }
    }
}

impl NetworkOptions {
    /// Checks that the network can be built: an error names the knob.
    pub fn validate(&self) -> Result<(), String> {
        if !(500.0..=20_000.0).contains(&self.length_m) {
            return Err(format!(
                "length must be 500 to 20000 m, not {}",
                self.length_m
            ));
        }
        if !(2.5..=50.0).contains(&self.spacing_m) {
            return Err(format!(
                "spacing must be 2.5 to 50 m, not {}",
                self.spacing_m
            ));
        }
        if !(20.0..=300.0).contains(&self.crossover_m) {
            return Err(format!(
                "crossover must be 20 to 300 m, not {}",
                self.crossover_m
            ));
        }
        if !(self.switch_m >= 200.0 && self.switch_m + self.crossover_m + 200.0 <= self.length_m) {
            return Err(format!(
                "the switch must be at least 200 m from either end of the {} m tracks, not at {} m",
                self.length_m, self.switch_m
            ));
        }
        if let Some(t) = self.throat_m {
            if !(5.0..=500.0).contains(&t)
                || self.switch_m + 2.0 * self.crossover_m + t + 200.0 > self.length_m
            {
                return Err(format!(
                    "the throat's second switch must lie 5 to 500 m beyond the first and the \
                     second crossover 200 m from the tracks' end, not {t} m"
                ));
            }
        }
        let (a, b) = self.tunnel_m;
        if !(0.0 <= a && a < b && b <= self.length_m) {
            return Err(format!(
                "the tunnel {a}-{b} m is not on the {} m tracks",
                self.length_m
            ));
        }
        let (lo, hi) = self.speed_mps;
        if !(1.0 <= lo && lo <= hi && hi <= 60.0) {
            return Err(format!(
                "speeds must be 1 to 60 m/s, low to high, not {lo}-{hi}"
            ));
        }
        if let Some((lo, hi)) = self.stop_s {
            if !(0.0 < lo && lo <= hi && hi <= 3600.0) {
                return Err(format!(
                    "stops must last 0 to 3600 s, short to long, not {lo}-{hi}"
                ));
            }
        }
        if let Some(m) = self.reversal_m {
            if !(10.0..=self.length_m).contains(&m) {
                return Err(format!(
                    "a reversal must back 10 to {} m, not {m}",
                    self.length_m
                ));
            }
        }
        for (lo, hi) in self.traction_a.iter().chain(&self.dc_traction_a) {
            if !(0.0 <= *lo && lo <= hi && *hi <= 5000.0) {
                return Err(format!(
                    "traction currents must be 0 to 5000 A, low to high, not {lo}-{hi}"
                ));
            }
        }
        if let Some((lo, hi)) = self.receiver_sigma_m {
            if !(0.0 < lo && lo <= hi && hi <= 50.0) {
                return Err(format!(
                    "the receiver's σ must be 0 to 50 m, low to high, not {lo}-{hi}"
                ));
            }
        }
        if let Some(g) = self.grade_permille {
            if !(0.0..=40.0).contains(&g) {
                return Err(format!("the grade must be 0 to 40 ‰, not {g}"));
            }
        }
        if let Some((lo, hi)) = self.play_m {
            if !(0.0 <= lo && lo <= hi && hi <= 0.5) {
                return Err(format!(
                    "the body's play must be 0 to 0.5 m, low to high, not {lo}-{hi}"
                ));
            }
        }
        if let Some((lo, hi)) = self.roll_deg {
            if !(0.0 <= lo && lo <= hi && hi <= 10.0) {
                return Err(format!(
                    "the body's roll must be 0 to 10°, low to high, not {lo}-{hi}"
                ));
            }
        }
        if self.passing_trains > 20 {
            return Err(format!(
                "at most 20 passing trains per run, not {}",
                self.passing_trains
            ));
        }
        if self.survey_runs == 0 {
            return Err("a map needs at least one survey run per route".to_owned());
        }
        Ok(())
    }
}

/// The track IDs: the parallel tracks A and B, the crossover X from A to B and the throat's
/// crossover Y from B back to A.
pub const TRACK_IDS: [&str; 4] = ["A", "B", "X", "Y"];

/// A stretch of one track that a run drives.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Leg {
    /// Index into [`TRACK_IDS`].
    pub track: usize,
    /// From, m along the track.
    pub from_m: f64,
    /// To, m along the track (greater than `from_m`).
    pub to_m: f64,
}

/// One run of the scenario, in `network.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunInfo {
    /// `survey-01`, `test-02`, …: the run's folder.
    pub name: String,
    /// `survey` or `test`.
    pub kind: String,
    /// Its tracks in order, joined by `-` (`A-X-B`).
    pub route: String,
    /// The legs.
    pub legs: Vec<Leg>,
    /// UTC of its first sample, s.
    pub start_unix_s: i64,
    /// Cruising speed, m/s.
    pub cruise_mps: f64,
    /// The stop inside the tunnel, s (none on survey runs).
    #[serde(default)]
    pub stop_s: Option<f64>,
    /// How far the run backs from beyond the east portal, m.
    #[serde(default)]
    pub reversal_m: Option<f64>,
}

/// `network.json`: the scenario a folder holds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct NetworkInfo {
    /// The track IDs, as in `tracks.geojson`.
    pub tracks: Vec<String>,
    /// Each track's length, m.
    pub track_length_m: Vec<f64>,
    /// Where the crossover leaves A and joins B: (m along A, m along B).
    pub switch_along_m: (f64, f64),
    /// Where the throat's crossover Y leaves B and joins A: (m along B, m along A).
    #[serde(default)]
    pub throat_along_m: Option<(f64, f64)>,
    /// The tunnel, m along A.
    pub tunnel_m: (f64, f64),
    /// The runs.
    pub runs: Vec<RunInfo>,
}

/// The network: tracks and buried objects.
#[derive(Debug)]
struct Network {
    tracks: Vec<Path>,
    /// Where a track's `along_m` = 0 lies on A's `along_m` (for the tunnel).
    on_a_m: Vec<f64>,
    /// The objects, sorted by east coordinate.
    dipoles: Vec<Dipole>,
    earth_ut: Vec3,
    switch_on_b_m: f64,
    /// Where Y leaves B and joins A, m (with a throat).
    throat_m: Option<(f64, f64)>,
    grade: Grade,
    /// Whether `tracks.geojson` gives the rails' heights.
    heights: bool,
}

/// Dipoles within this east distance of a sensor are summed, m.
const REACH_M: f64 = 30.0;

fn smoothstep(x: f64) -> f64 {
    let x = x.clamp(0.0, 1.0);
    x * x * (3.0 - 2.0 * x)
}

impl Network {
    fn new(options: &NetworkOptions, rng: &mut ChaCha8Rng) -> Self {
        let earth = crate::field::earth_field_ut(crate::drive::EARTH_FIELD_UT, 64.0, 3.0);
        // Gentle curves (radii of a kilometre or more), eastward.
        let mut control = Vec::new();
        let mut east = 0.0;
        let mut k = 0;
        while east < options.length_m + 400.0 {
            let north = [0.0, 15.0, -10.0, 25.0, 5.0, -15.0][k % 6];
            control.push([east, north]);
            east += 400.0;
            k += 1;
        }
        let a = Path::through(&control, options.length_m);
        let b = a.parallel(options.spacing_m);
        let s0 = options.switch_m;
        let steps = (options.crossover_m / STEP_M * 4.0) as usize;
        let dense: Vec<[f64; 2]> = (0..=steps)
            .map(|i| {
                let u = i as f64 * options.crossover_m / steps as f64;
                let p = a.offset_point(
                    s0 + u,
                    options.spacing_m * smoothstep(u / options.crossover_m),
                    0.0,
                );
                [p[0], p[1]]
            })
            .collect();
        let x = Path::resampled(&dense, f64::INFINITY);
        let end = x.pose(x.length_m()).0;
        let switch_on_b_m = nearest_along(&b, end);
        // The throat: Y leaves B `throat_m` beyond X's end and bends over to A, the mirror
        // of X.
        let y = options.throat_m.map(|gap| {
            let from_b = switch_on_b_m + gap;
            let dense: Vec<[f64; 2]> = (0..=steps)
                .map(|i| {
                    let u = i as f64 * options.crossover_m / steps as f64;
                    let p = b.offset_point(
                        from_b + u,
                        -options.spacing_m * smoothstep(u / options.crossover_m),
                        0.0,
                    );
                    [p[0], p[1]]
                })
                .collect();
            let y = Path::resampled(&dense, f64::INFINITY);
            let start_on_a = nearest_along(&a, y.pose(0.0).0);
            let join_on_a = nearest_along(&a, y.pose(y.length_m()).0);
            (y, from_b, start_on_a, join_on_a)
        });
        // Objects over a strip that holds both tracks: the same density per square metre as
        // the drive's road.
        let centre = options.spacing_m / 2.0;
        let mut dipoles = Vec::new();
        for class in &OBJECTS {
            let widen = (class.lateral_max_m + centre) / class.lateral_max_m;
            let class = crate::drive::ObjectClass {
                lateral_max_m: class.lateral_max_m + centre,
                depth_m: class.depth_m,
                median_moment_am2: class.median_moment_am2,
                per_m: class.per_m * widen,
            };
            let count = ((a.length_m() + 40.0) * class.per_m).round() as usize;
            for _ in 0..count {
                dipoles.push(one_object(&a, 0.0, centre, &class, earth, rng));
            }
        }
        dipoles.sort_by(|p, q| p.position_m[0].total_cmp(&q.position_m[0]));
        let grade = match options.grade_permille {
            Some(g) => Grade::new(options.length_m, g, rng),
            None => Grade::level(),
        };
        let mut tracks = vec![a, b, x];
        let mut on_a_m = vec![0.0, 0.0, s0];
        let throat_m = y.map(|(y, from_b, start_on_a, join_on_a)| {
            tracks.push(y);
            on_a_m.push(start_on_a);
            (from_b, join_on_a)
        });
        Network {
            tracks,
            on_a_m,
            dipoles,
            earth_ut: earth,
            switch_on_b_m,
            throat_m,
            grade,
            heights: options.heights,
        }
    }

    /// The objects' field at a world point, µT.
    fn anomaly_ut(&self, point: Vec3) -> Vec3 {
        let lo = self
            .dipoles
            .partition_point(|d| d.position_m[0] < point[0] - REACH_M);
        let hi = self
            .dipoles
            .partition_point(|d| d.position_m[0] <= point[0] + REACH_M);
        dipoles_field_ut(
            self.dipoles[lo..hi]
                .iter()
                .filter(|d| (d.position_m[1] - point[1]).abs() < REACH_M),
            point,
        )
    }

    fn geojson(&self) -> String {
        let lines: Vec<(String, &Path, f64, f64)> = self
            .tracks
            .iter()
            .zip(TRACK_IDS)
            .map(|(path, id)| (id.to_owned(), path, 0.0, 0.0))
            .collect();
        let heights = |track: usize, s: f64| {
            self.heights
                .then(|| self.grade.height_m(self.on_a_m[track] + s))
        };
        crate::drive::geojson_with_heights(&lines, &heights)
    }
}

fn round(x: f64, k: f64) -> f64 {
    (x * k).round() / k
}

/// Arc length of the point of `path` nearest to `p`.
fn nearest_along(path: &Path, p: [f64; 2]) -> f64 {
    let mut best = (0.0, f64::INFINITY);
    for (i, q) in path.points().iter().enumerate() {
        let d = (q[0] - p[0]).powi(2) + (q[1] - p[1]).powi(2);
        if d < best.1 {
            best = (i as f64 * STEP_M, d);
        }
    }
    best.0
}

/// The train at one sample.
#[derive(Debug, Clone, Copy)]
pub(crate) struct State {
    pub(crate) leg: usize,
    pub(crate) along_m: f64,
    pub(crate) speed_mps: f64,
    pub(crate) accel_mps2: f64,
    /// Signed distance driven since the start (backing counts back), m.
    pub(crate) odometer_m: f64,
}

/// Which receiver a run carries.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) enum Receiver {
    /// RTK: 2 cm, 0.02 m/s.
    Survey,
    /// The drive's u-blox: 0.25 m (at most 0.6 m), the world's speed errors.
    Ordinary,
}

/// One run's model.
struct Run<'a> {
    network: &'a Network,
    array: SimArray,
    legs: Vec<Leg>,
    states: Vec<State>,
    hz: f64,
    start_utc_s: i64,
    tunnel_m: (f64, f64),
    receiver: Receiver,
    world: World,
    speed_scale: f64,
    interference: Interference,
    drift: Option<Drift>,
    /// The Xsens's along-track bias this run (a tilt of its mounting), m/s².
    accel_bias_mps2: f64,
    traction: Option<Traction>,
    vibration: Vibration,
    /// The car body's play and roll this run.
    body: Body,
    /// The vehicle that carries the array this run.
    vehicle: Vehicle,
    /// An ordinary receiver's errors (`None`: the drive's receiver, or survey-grade).
    receiver_errors: Option<ReceiverErrors>,
    /// Trains passing on the other track.
    passing: Vec<Passing>,
    /// Distance between the parallel tracks, m.
    spacing_m: f64,
}

/// The car body's vibration as the Xsens feels it: white noise through a 2nd-order
/// Butterworth band-pass of [`VIBRATION_BAND_HZ`] (the car body's modes at 1-2 Hz up to the
/// bogies' at 10-20 Hz), scaled to unit RMS per axis. A band-pass holds no power at 0 Hz, as
/// a vibration has no mean velocity: white noise of 0.2 m/s² RMS at 200 Hz would integrate
/// into a velocity random walk of 0.13 m/s after 80 s, which no car body does.
#[derive(Debug, Clone)]
pub(crate) struct Vibration {
    sos: Vec<msas_dsp::Section>,
    state: [Vec<[f64; 2]>; 3],
    gain: f64,
}

/// The band of [`Vibration`], Hz.
const VIBRATION_BAND_HZ: (f64, f64) = (1.0, 20.0);

impl Vibration {
    pub(crate) fn new(hz: f64) -> io::Result<Self> {
        let band = msas_dsp::Band::BandPass(VIBRATION_BAND_HZ.0, VIBRATION_BAND_HZ.1);
        let sos = msas_dsp::butter(2, band, hz).map_err(io::Error::other)?;
        // The filter's RMS gain on white noise: the root of its impulse response's energy.
        let mut impulse = vec![0.0; (20.0 * hz) as usize];
        impulse[0] = 1.0;
        let mut zi = vec![[0.0; 2]; sos.len()];
        let energy: f64 = msas_dsp::sosfilt(&sos, &impulse, &mut zi)
            .iter()
            .map(|h| h * h)
            .sum();
        Ok(Vibration {
            state: std::array::from_fn(|_| vec![[0.0; 2]; sos.len()]),
            sos,
            gain: energy.sqrt().max(1e-12),
        })
    }

    /// The next sample of each axis, unit RMS.
    pub(crate) fn next(&mut self, rng: &mut ChaCha8Rng) -> [f64; 3] {
        std::array::from_fn(|axis| {
            msas_dsp::sosfilt_sample(&self.sos, &mut self.state[axis], normal(rng) / self.gain)
        })
    }
}

/// A train's traction current and the field it makes at the array.
///
/// The current flows forward in the contact wire, 5.5 m above the rails over the track's
/// centre, and a share of it back in the two rails (1.5 m gauge): [`RAIL_SHARE`] of an AC
/// current, whose return the earth and the return conductors take by induction, and
/// [`DC_RAIL_SHARE`] of a DC one, which leaks from the rails into the earth only through
/// their insulation; the rest returns too far and too spread out to matter. Each conductor is a straight line
/// along the track, so its field at a sensor is 0.2 µT·m/A · I / r, round the conductor; in the
/// body frame (x forward) it has no x part. The current follows the load: the auxiliaries'
/// share standing, full at the highest acceleration or at the top speed.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Traction {
    /// The supply frequency, Hz; 0 for a DC line.
    pub(crate) hz: f64,
    pub(crate) current_a: (f64, f64),
    pub(crate) phase: f64,
}

/// The contact wire's height above the rails, m (EN 50119: 5.0-5.75 m).
const CONTACT_WIRE_M: f64 = 5.5;

/// Half the track gauge, m (1 435 mm between the rail heads' inner edges, 1.5 m between
/// their centres).
const HALF_GAUGE_M: f64 = 0.75;

/// The share of the return current in the rails near the train (the rest goes through the
/// earth and the return conductors).
const RAIL_SHARE: f64 = 0.2;

/// The share of a DC line's return current in the rails near the train: the rest leaks
/// into the earth as stray current, which EN 50122-2 keeps small by insulating the rails;
/// 0.8 near the train, where the leakage has had no length of track to add up (assumed).
const DC_RAIL_SHARE: f64 = 0.8;

/// µT per A at 1 m from a line current: μ₀ / 2π.
const LINE_UT_M_PER_A: f64 = 0.2;

impl Traction {
    /// The current at one instant of a train at `speed_mps` accelerating at `accel_mps2`, A.
    pub(crate) fn current_a(&self, t_s: f64, speed_mps: f64, accel_mps2: f64) -> f64 {
        let (lo, hi) = self.current_a;
        let moving = (speed_mps.abs() / 0.5).min(1.0);
        let load = (0.5 * (accel_mps2.max(0.0) / 0.6) + 0.5 * (speed_mps.abs() / 40.0).powi(2))
            .clamp(0.0, 1.0)
            * moving;
        let current = lo + (hi - lo) * load;
        if self.hz == 0.0 {
            current
        } else {
            current * (std::f64::consts::TAU * self.hz * t_s + self.phase).sin()
        }
    }

    /// The share of the current that returns in the rails.
    pub(crate) fn rail_share(&self) -> f64 {
        if self.hz == 0.0 {
            DC_RAIL_SHARE
        } else {
            RAIL_SHARE
        }
    }

    /// The field of current `i_a` at a sensor `lateral_m` right of the track's centre,
    /// [`SENSOR_HEIGHT_M`] above the rails, body axes (FRD), µT.
    pub(crate) fn field_ut(i_a: f64, lateral_m: f64, rail_share: f64) -> Vec3 {
        // A conductor along x at (y, z) carrying `i` forward: B = k·i·(0, −Δz, Δy)/r².
        let line = |y: f64, z: f64, i: f64| -> Vec3 {
            let (dy, dz) = (lateral_m - y, -SENSOR_HEIGHT_M - z);
            let r2 = (dy * dy + dz * dz).max(0.01);
            [
                0.0,
                -LINE_UT_M_PER_A * i * dz / r2,
                LINE_UT_M_PER_A * i * dy / r2,
            ]
        };
        // z is down from the rail head: the wire above (negative), the rails at 0, the
        // sensors SENSOR_HEIGHT_M above the rails.
        let wire = line(0.0, -CONTACT_WIRE_M, i_a);
        let rail = |side: f64| line(side * HALF_GAUGE_M, 0.0, -0.5 * rail_share * i_a);
        add(add(wire, rail(1.0)), rail(-1.0))
    }
}

impl Run<'_> {
    fn track_of(&self, st: &State) -> usize {
        self.legs[st.leg].track
    }

    fn on_a_m(&self, st: &State) -> f64 {
        self.network.on_a_m[self.track_of(st)] + st.along_m
    }

    fn in_tunnel(&self, st: &State) -> bool {
        (self.tunnel_m.0..=self.tunnel_m.1).contains(&self.on_a_m(st))
    }

    /// The passing trains' field at the element `lateral_m` right of the track's centre at
    /// sample `index`, body axes, µT: only on A or B, on the track the train met it.
    fn passing_ut(&self, index: usize, st: &State, lateral_m: f64) -> Vec3 {
        let track = self.track_of(st);
        let other_m = match track {
            0 => self.spacing_m,
            1 => -self.spacing_m,
            _ => return [0.0; 3],
        };
        self.passing.iter().fold([0.0; 3], |acc, p| {
            let met = &self.states[p.meet_index];
            if self.track_of(met) != track {
                return acc;
            }
            let dt_s = (index as f64 - p.meet_index as f64) / self.hz;
            add(
                acc,
                p.field_ut(dt_s, st.along_m - met.along_m, other_m, lateral_m),
            )
        })
    }

    fn pose(&self, st: &State, lateral_m: f64) -> (Vec3, f64) {
        let path = &self.network.tracks[self.track_of(st)];
        let p = path.offset_point(st.along_m, lateral_m, SENSOR_HEIGHT_M);
        (p, path.pose(st.along_m).1)
    }

    fn truth(&self, kind: &str) -> NetworkTruth {
        let step = (self.hz / 10.0).round().max(1.0) as usize;
        let mut out = NetworkTruth {
            route: route_name(&self.legs),
            kind: kind.to_owned(),
            ..NetworkTruth::default()
        };
        // The first switch a run passes: X's on A, X's on B, or on a crossover.
        let switch = |st: &State| match self.track_of(st) {
            0 => st.along_m >= self.network.on_a_m[2],
            1 => st.along_m >= self.network.switch_on_b_m,
            _ => true,
        };
        for (i, st) in self.states.iter().enumerate() {
            if out.switch_unix_s.is_none() && switch(st) {
                out.switch_unix_s = Some(self.start_utc_s as f64 + i as f64 / self.hz);
            }
            if i % step != 0 {
                continue;
            }
            out.unix_time_s
                .push(round(self.start_utc_s as f64 + i as f64 / self.hz, 1e3));
            out.track_id.push(TRACK_IDS[self.track_of(st)].to_owned());
            out.along_m.push(round(st.along_m, 1e3));
            out.speed_mps.push(round(st.speed_mps, 1e3));
            out.in_tunnel.push(self.in_tunnel(st));
        }
        out
    }
}

fn route_name(legs: &[Leg]) -> String {
    legs.iter()
        .map(|l| TRACK_IDS[l.track])
        .collect::<Vec<_>>()
        .join("-")
}

/// A stretch a run drives: from where it stands to `to_u` (m along its route, ahead or
/// behind), cruising at `cruise_mps`, then standing `dwell_s`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Move {
    pub(crate) to_u: f64,
    pub(crate) cruise_mps: f64,
    pub(crate) dwell_s: f64,
}

/// The moves of a run of length `total`: a survey run drives through, a test run stops
/// inside the tunnel (`stop_s`) and, if `reversal_m` is given, stops beyond the east portal,
/// backs that far and drives on.
fn moves(
    total: f64,
    cruise: f64,
    tunnel_m: (f64, f64),
    stop_s: Option<f64>,
    reversal_m: Option<f64>,
) -> Vec<Move> {
    let drive = |to_u, dwell_s| Move {
        to_u,
        cruise_mps: cruise,
        dwell_s,
    };
    let mut out = Vec::new();
    if let Some(s) = stop_s {
        out.push(drive(tunnel_m.0 + 0.3 * (tunnel_m.1 - tunnel_m.0), s));
    }
    if let Some(back) = reversal_m {
        let turn = (tunnel_m.1 + 100.0).min(total - 50.0);
        let back = back.min(turn - 50.0);
        if back > 10.0 && out.last().is_none_or(|m| m.to_u < turn) {
            out.push(drive(turn, 10.0));
            out.push(Move {
                to_u: turn - back,
                cruise_mps: (cruise / 2.0).min(8.0),
                dwell_s: 10.0,
            });
        }
    }
    out.push(drive(total, 0.0));
    out
}

/// The states of a run over `legs` making `moves`: 3 s still, then each move (accelerate at
/// 0.6 m/s², cruise with a slow ±10 % variation, brake to a stop, stand), 3 s still; whole
/// seconds. Speed is signed: negative while the train backs.
fn timeline(legs: &[Leg], moves: &[Move], hz: f64, rng: &mut ChaCha8Rng) -> Vec<State> {
    let place = |u: f64| {
        let mut rest = u;
        for (i, l) in legs.iter().enumerate() {
            let len = l.to_m - l.from_m;
            if rest <= len || i + 1 == legs.len() {
                return (i, l.from_m + rest.clamp(0.0, len));
            }
            rest -= len;
        }
        (0, 0.0)
    };
    timeline_over(&place, moves, hz, rng)
}

/// [`timeline`] over any route: `place(u)` is the leg and the place on its track `u` metres
/// along the route.
pub(crate) fn timeline_over(
    place: &dyn Fn(f64) -> (usize, f64),
    moves: &[Move],
    hz: f64,
    rng: &mut ChaCha8Rng,
) -> Vec<State> {
    let accel = 0.6;
    let wave = (rng.random_range(300.0..700.0), rng.random_range(0.0..6.3));
    let still = |u: f64| {
        let (leg, along_m) = place(u);
        State {
            leg,
            along_m,
            speed_mps: 0.0,
            accel_mps2: 0.0,
            odometer_m: 0.0,
        }
    };
    let mut states = Vec::new();
    for _ in 0..(3.0 * hz) as usize {
        states.push(still(0.0));
    }
    let mut at = 0.0;
    let mut v_prev: f64 = 0.0;
    for m in moves {
        let sign = if m.to_u >= at { 1.0 } else { -1.0 };
        let length = (m.to_u - at).abs();
        let speed_at = |d: f64| {
            let v0 = 0.3;
            let up = (v0 * v0 + 2.0 * accel * d.max(0.0)).sqrt();
            let down = (v0 * v0 + 2.0 * accel * (length - d).max(0.0)).sqrt();
            let u = at + sign * d;
            let cruise =
                m.cruise_mps * (1.0 + 0.1 * (std::f64::consts::TAU * u / wave.0 + wave.1).sin());
            up.min(down).min(cruise)
        };
        let mut d = 0.0;
        loop {
            // Past `length` the profile is at `v0`: the last decimetre of braking down to
            // standstill, so that the IMU feels every bit of the speed it loses (a stop that
            // dropped the last 0.3 m/s in one sample left the IMU's integral 0.3 m/s above
            // the truth for the whole dwell).
            let v = if d < length {
                sign * speed_at(d)
            } else if v_prev.abs() > 0.0 {
                sign * (v_prev.abs() - accel / hz).max(0.0)
            } else {
                break;
            };
            let (leg, along_m) = place(at + sign * d);
            states.push(State {
                leg,
                along_m,
                speed_mps: v,
                accel_mps2: (v - v_prev) * hz,
                odometer_m: 0.0,
            });
            v_prev = v;
            d += v.abs() / hz;
        }
        at += sign * d;
        v_prev = 0.0;
        for _ in 0..(m.dwell_s * hz).round() as usize {
            states.push(still(at));
        }
    }
    let whole = (states.len() as f64 / hz + 3.0).ceil() * hz;
    while (states.len() as f64) < whole {
        states.push(still(at));
    }
    let mut odometer_m = 0.0;
    for st in &mut states {
        st.odometer_m = odometer_m;
        odometer_m += st.speed_mps / hz;
    }
    states
}

impl Model for Run<'_> {
    fn samples(&self) -> u64 {
        self.states.len() as u64
    }

    fn reading(&mut self, index: u64, rng: &mut ChaCha8Rng) -> Vec<ElementReading> {
        let st = self.states[index as usize];
        let path = &self.network.tracks[self.track_of(&st)];
        let heading = path.pose(st.along_m).1;
        let body = Rotation::from_heading(heading);
        let t_s = index as f64 / self.hz;
        let (common, gradient) = self.interference.at(t_s);
        let shift_m = self.vehicle.lateral_m + self.body.lateral_m(st.odometer_m);
        let roll_rad = self.body.roll_rad(st.odometer_m);
        let fields: Vec<Vec3> = self
            .array
            .elements
            .iter()
            .map(|e| {
                // Rolled right side down, an element right of the centre sinks.
                let lateral_m = e.lateral_m + shift_m;
                let height_m = SENSOR_HEIGHT_M + self.vehicle.height_m - lateral_m * roll_rad.sin();
                let p = path.offset_point(st.along_m, lateral_m, height_m);
                let world = add(self.network.earth_ut, self.network.anomaly_ut(p));
                let b = add(
                    rolled(body.to_body(world), roll_rad),
                    self.vehicle.own_field_ut(e.lateral_m, st.odometer_m),
                );
                let traction = self.traction.map_or([0.0; 3], |tr| {
                    let i_a = tr.current_a(t_s, st.speed_mps, st.accel_mps2);
                    Traction::field_ut(i_a, lateral_m, tr.rail_share())
                });
                let passing = self.passing_ut(index as usize, &st, lateral_m);
                std::array::from_fn(|i| {
                    b[i] + common[i] + e.lateral_m * gradient[i] + traction[i] + passing[i]
                })
            })
            .collect();
        let (_, h0) = path.pose(st.along_m - 0.5);
        let (_, h1) = path.pose(st.along_m + 0.5);
        let dh = (h1 - h0 + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU)
            - std::f64::consts::PI;
        // Car-body vibration: a standing train's auxiliaries (0.015 m/s² RMS) and, moving,
        // 0.1-0.3 m/s² RMS growing with speed (issue 22's range for a service train), in the
        // car body's and bogies' band.
        let moving = (st.speed_mps.abs() / 0.5).min(1.0);
        let vibration = 0.015 + moving * (0.1 + 0.2 * (st.speed_mps.abs() / 40.0).min(1.0));
        let shake = self.vibration.next(rng);
        // Climbing a gradient, the accelerometer feels g·sin θ backwards on top of the
        // acceleration (the specific force is a − g).
        let grade = self.network.grade.at(self.on_a_m(&st));
        let force = rolled(
            [
                st.accel_mps2
                    + self.accel_bias_mps2
                    + STANDARD_GRAVITY_MPS2 * grade
                    + vibration * shake[0],
                st.speed_mps * st.speed_mps * dh + vibration * shake[1],
                -STANDARD_GRAVITY_MPS2 + vibration * shake[2],
            ],
            roll_rad,
        );
        Drift::read(self.drift.as_mut(), &self.array, &fields, force, rng)
    }

    fn fix(&self, second: u64, rng: &mut ChaCha8Rng) -> Option<GnssFix> {
        let index = (second as f64 * self.hz) as usize;
        let st = self.states.get(index)?;
        if self.in_tunnel(st) {
            return None;
        }
        if let Some(errors) = &self.receiver_errors {
            // Leaving the tunnel, the receiver needs a few seconds to find the satellites.
            let back = errors.reacquire_s.ceil() as usize;
            let hz = self.hz as usize;
            if (1..=back).any(|k| {
                index
                    .checked_sub(k * hz)
                    .and_then(|i| self.states.get(i))
                    .is_some_and(|s| self.in_tunnel(s))
            }) {
                return None;
            }
        }
        let (p, heading) = self.pose(st, 0.0);
        let (sigma, max, speed_noise, lag_s, scale) = match self.receiver {
            Receiver::Survey => (0.02, 0.05, 0.02, 0.0, 1.0),
            Receiver::Ordinary => (
                0.25,
                0.6,
                self.world.speed_noise_mps,
                self.world.speed_latency_s,
                self.speed_scale,
            ),
        };
        let (east, north) = match (&self.receiver_errors, self.receiver) {
            (Some(errors), Receiver::Ordinary) => {
                let on_a = self.on_a_m(st);
                let portal_m = (on_a - self.tunnel_m.0)
                    .abs()
                    .min((on_a - self.tunnel_m.1).abs());
                let e = errors.error_m(second as usize, portal_m, rng);
                (p[0] + e[0], p[1] + e[1])
            }
            _ => {
                let mut error = || (sigma * normal(rng)).clamp(-max, max);
                (p[0] + error(), p[1] + error())
            }
        };
        let (lat, lon) = ORIGIN.to_geodetic([east, north, 0.0]);
        let then = &self.states[index.saturating_sub((lag_s * self.hz).round() as usize)];
        let speed = (then.speed_mps.abs() * scale + speed_noise * normal(rng)).max(0.0);
        // Backing, the train moves against its heading.
        let course = if st.speed_mps < 0.0 {
            heading + std::f64::consts::PI
        } else {
            heading
        };
        Some(GnssFix {
            utc_s: self.start_utc_s + second as i64,
            latitude_deg: lat,
            longitude_deg: lon,
            altitude_m: ORIGIN.altitude_m + 0.5 * normal(rng),
            speed_mps: speed,
            course_deg: (st.speed_mps.abs() > 0.5)
                .then(|| (course.to_degrees() + 0.3 * normal(rng)).rem_euclid(360.0)),
        })
    }
}

/// What [`simulate_network`] wrote.
#[derive(Debug, Clone, PartialEq)]
pub struct NetworkWritten {
    /// `DIR/tracks.geojson`.
    pub tracks: PathBuf,
    /// `DIR/network.json`.
    pub info: NetworkInfo,
    /// Each run's folder, in the order of `info.runs`.
    pub runs: Vec<PathBuf>,
    /// Samples over all runs.
    pub samples: u64,
}

/// Simulates the scenario into `dir`; `progress(run, runs)` before each run.
pub fn simulate_network(
    options: &NetworkOptions,
    sim: &SimOptions,
    dir: &FsPath,
    progress: &mut dyn FnMut(usize, usize),
) -> io::Result<NetworkWritten> {
    options.validate().map_err(io::Error::other)?;
    std::fs::create_dir_all(dir)?;
    let mut rng = ChaCha8Rng::seed_from_u64(sim.seed);
    let array = SimArray::new(&sim.array, &mut rng);
    let network = Network::new(options, &mut rng);
    let test_train = Vehicle::test_train(0.0, &mut rng);
    let survey_vehicle = if options.other_survey_vehicle {
        Vehicle::other(&mut rng)
    } else {
        test_train.clone()
    };
    let tracks_path = dir.join("tracks.geojson");
    std::fs::write(&tracks_path, network.geojson() + "\n")?;
    let (la, lb, lx) = (
        network.tracks[0].length_m(),
        network.tracks[1].length_m(),
        network.tracks[2].length_m(),
    );
    let mut routes = vec![
        vec![Leg {
            track: 0,
            from_m: 0.0,
            to_m: la,
        }],
        vec![Leg {
            track: 1,
            from_m: 0.0,
            to_m: lb,
        }],
        vec![
            Leg {
                track: 0,
                from_m: 0.0,
                to_m: options.switch_m,
            },
            Leg {
                track: 2,
                from_m: 0.0,
                to_m: lx,
            },
            Leg {
                track: 1,
                from_m: network.switch_on_b_m,
                to_m: lb,
            },
        ],
    ];
    // Through the throat: B to Y's switch, Y, A from where Y joins it.
    if let Some((from_b, join_on_a)) = network.throat_m {
        routes.push(vec![
            Leg {
                track: 1,
                from_m: 0.0,
                to_m: from_b,
            },
            Leg {
                track: 3,
                from_m: 0.0,
                to_m: network.tracks[3].length_m(),
            },
            Leg {
                track: 0,
                from_m: join_on_a,
                to_m: la,
            },
        ]);
    }
    let mut plan: Vec<(String, &'static str, Vec<Leg>)> = Vec::new();
    for _ in 0..options.survey_runs {
        for route in &routes {
            let n = plan.len() + 1;
            plan.push((format!("survey-{n:02}"), "survey", route.clone()));
        }
    }
    // The third test run takes the throat's crossover where there is one.
    let third = routes.get(3).unwrap_or(&routes[2]);
    for k in 0..options.test_runs as usize {
        let route = [&routes[2], &routes[0], third, &routes[1]][k % 4];
        plan.push((format!("test-{:02}", k + 1), "test", route.clone()));
    }
    let hz = f64::from(sim.array.sync_hz);
    let mut info = NetworkInfo {
        tracks: TRACK_IDS[..network.tracks.len()]
            .iter()
            .map(|s| (*s).to_owned())
            .collect(),
        track_length_m: network.tracks.iter().map(Path::length_m).collect(),
        switch_along_m: (options.switch_m, network.switch_on_b_m),
        throat_along_m: network.throat_m,
        tunnel_m: options.tunnel_m,
        runs: Vec::new(),
    };
    let mut folders = Vec::new();
    let mut samples = 0;
    let mut start_utc_s = sim.start_utc_s;
    for (i, (name, kind, legs)) in plan.iter().enumerate() {
        progress(i, plan.len());
        let mut run_rng = ChaCha8Rng::seed_from_u64(rng.random());
        let cruise = run_rng.random_range(options.speed_mps.0..=options.speed_mps.1);
        let total: f64 = legs.iter().map(|l| l.to_m - l.from_m).sum();
        let test_index = (*kind == "test")
            .then(|| name.trim_start_matches("test-").parse::<usize>().ok())
            .flatten();
        let stop_s = options
            .stop_s
            .filter(|_| test_index.is_some())
            .map(|(lo, hi)| run_rng.random_range(lo..=hi));
        let reversal_m = options
            .reversal_m
            .filter(|_| test_index.is_some_and(|k| k % 2 == 0));
        let moves = moves(total, cruise, options.tunnel_m, stop_s, reversal_m);
        let states = timeline(legs, &moves, hz, &mut run_rng);
        let world = options.world;
        let speed_scale = 1.0 + world.speed_scale_sigma * normal(&mut run_rng);
        let interference = Interference::new(world.interference_ut, &mut run_rng);
        let drift = Drift::new(&world, array.elements.len(), hz, &mut run_rng);
        let accel_bias_mps2 = 0.02 * normal(&mut run_rng);
        // A DC line's current replaces the AC one (a line is electrified one way).
        let traction = match (options.dc_traction_a, options.traction_a) {
            (Some(current_a), _) => Some((0.0, current_a)),
            (None, Some(current_a)) => Some((sim.array.traction_hz, current_a)),
            (None, None) => None,
        }
        .map(|(hz, current_a)| Traction {
            hz,
            current_a,
            phase: run_rng.random_range(0.0..std::f64::consts::TAU),
        });
        let body = match (options.play_m, options.roll_deg) {
            (None, None) => Body::rigid(),
            (play, roll) => Body::new(
                play.map_or(0.0, |(lo, hi)| run_rng.random_range(lo..=hi)),
                roll.map_or(0.0, |(lo, hi)| run_rng.random_range(lo..=hi).to_radians()),
                &mut run_rng,
            ),
        };
        let vehicle = if test_index.is_some() {
            let mut train = test_train.on_another_run(&mut run_rng);
            if options.other_survey_vehicle {
                train.height_m = -run_rng.random_range(0.0..0.04);
            }
            train
        } else {
            survey_vehicle.on_another_run(&mut run_rng)
        };
        let seconds = (states.len() as f64 / hz).ceil() as usize + 1;
        let receiver_errors = options
            .receiver_sigma_m
            .filter(|_| test_index.is_some())
            .map(|sigma| ReceiverErrors::new(seconds, sigma, &mut run_rng));
        let mut passing = Vec::new();
        if test_index.is_some() {
            for _ in 0..options.passing_trains {
                // Met somewhere on A or B (not on a crossover), moving or standing.
                let meet = (0..100)
                    .map(|_| run_rng.random_range(0..states.len()))
                    .find(|&i| legs[states[i].leg].track < 2);
                if let Some(meet) = meet {
                    passing.push(Passing::random(meet, &mut run_rng));
                }
            }
        }
        let mut run = Run {
            network: &network,
            array: array.clone(),
            legs: legs.clone(),
            states,
            hz,
            start_utc_s,
            tunnel_m: options.tunnel_m,
            receiver: if *kind == "survey" {
                Receiver::Survey
            } else {
                Receiver::Ordinary
            },
            world,
            speed_scale,
            interference,
            drift,
            accel_bias_mps2,
            traction,
            vibration: Vibration::new(hz)?,
            body,
            vehicle,
            receiver_errors,
            passing,
            spacing_m: options.spacing_m,
        };
        let folder = dir.join(name);
        std::fs::create_dir_all(&folder)?;
        let file =
            BufWriter::with_capacity(1 << 20, std::fs::File::create(folder.join("capture.txt"))?);
        let run_sim = SimOptions {
            start_utc_s,
            ..sim.clone()
        };
        let faults = crate::write_capture(&mut run, &run_sim, file, &mut run_rng, &mut |_, _| {})?;
        let truth = Truth {
            scenario: "network".to_owned(),
            seed: sim.seed,
            generator: format!("msas-sim {}", env!("CARGO_PKG_VERSION")),
            start_unix_ns: (start_utc_s.max(0) as u64) * 1_000_000_000,
            sample_period_ns: sim.array.sample_period_ns(),
            samples: run.samples(),
            sensors: array.truth(),
            earth_field_ut: crate::drive::EARTH_FIELD_UT,
            faults,
            drive: None,
            station: None,
            calibration: None,
            network: Some(run.truth(kind)),
        };
        let json = serde_json::to_string(&truth).map_err(io::Error::other)?;
        std::fs::write(folder.join("truth.json"), json + "\n")?;
        samples += run.samples();
        info.runs.push(RunInfo {
            name: name.clone(),
            kind: (*kind).to_owned(),
            route: route_name(legs),
            legs: legs.clone(),
            start_unix_s: start_utc_s,
            cruise_mps: round(cruise, 1e3),
            stop_s: stop_s.map(|s| round(s, 1e3)),
            reversal_m,
        });
        // The next run ten minutes after this one ends: recordings of one day.
        start_utc_s += (run.samples() as f64 / hz).ceil() as i64 + 600;
        folders.push(folder);
    }
    progress(plan.len(), plan.len());
    let json = serde_json::to_string_pretty(&info).map_err(io::Error::other)?;
    std::fs::write(dir.join("network.json"), json + "\n")?;
    Ok(NetworkWritten {
        tracks: tracks_path,
        info,
        runs: folders,
        samples,
    })
}

/// The noise-free field norm that element `lateral_m` sees along `track`, every `step_m`
/// (Earth, objects; no train, no interference): the true signature, for tests.
pub fn true_signature(
    options: &NetworkOptions,
    seed: u64,
    array: &msas_wire::ArrayConfig,
    track: usize,
    lateral_m: f64,
    step_m: f64,
) -> Vec<f64> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let _ = SimArray::new(array, &mut rng);
    let network = Network::new(options, &mut rng);
    let path = &network.tracks[track];
    let n = (path.length_m() / step_m) as usize;
    (0..n)
        .map(|i| {
            let p = path.offset_point(i as f64 * step_m, lateral_m, SENSOR_HEIGHT_M);
            norm(add(network.earth_ut, network.anomaly_ut(p)))
        })
        .collect()
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn a_station_throat_puts_two_switches_on_b_twenty_metres_apart() {
        let options = NetworkOptions::default();
        let network = Network::new(&options, &mut ChaCha8Rng::seed_from_u64(1));
        assert_eq!(network.tracks.len(), 4);
        let (a, b, x, y) = (
            &network.tracks[0],
            &network.tracks[1],
            &network.tracks[2],
            &network.tracks[3],
        );
        let dist =
            |p: [f64; 2], q: [f64; 2]| ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2)).sqrt();
        // X ends on B where its switch is; Y starts on B 20 m further and ends on A (within the
        // 0.25 m steps the switches are found at).
        let (from_b, join_on_a) = network.throat_m.unwrap();
        assert!((from_b - network.switch_on_b_m - 20.0).abs() < 1e-9);
        assert!(dist(x.pose(x.length_m()).0, b.pose(network.switch_on_b_m).0) < 0.2);
        assert!(dist(y.pose(0.0).0, b.pose(from_b).0) < 0.2);
        assert!(dist(y.pose(y.length_m()).0, a.pose(join_on_a).0) < 0.2);
        // Y bends over as X does, the other way: its middle lies between the tracks.
        let mid = y.pose(y.length_m() / 2.0).0;
        let (to_a, to_b) = (
            dist(mid, a.pose(nearest_along(a, mid)).0),
            dist(mid, b.pose(nearest_along(b, mid)).0),
        );
        assert!(
            (to_a - 2.0).abs() < 0.3 && (to_b - 2.0).abs() < 0.3,
            "{to_a} {to_b}"
        );
        // Without a throat the network is A, B and X.
        let plain = NetworkOptions {
            throat_m: None,
            ..NetworkOptions::default()
        };
        let network = Network::new(&plain, &mut ChaCha8Rng::seed_from_u64(1));
        assert_eq!(network.tracks.len(), 3);
    }

    #[test]
    fn the_traction_field_is_tens_of_micro_tesla_round_the_track_and_follows_the_load() {
        let magnitude = |b: Vec3| norm(b);
        // At 1000 A: the centre element 59 µT (the wire 39, the rails 24 each side), the one
        // above a rail 98 µT; both scale with the current; nothing along the track.
        let centre = Traction::field_ut(1000.0, 0.0, RAIL_SHARE);
        let above_rail = Traction::field_ut(1000.0, 0.8, RAIL_SHARE);
        assert_eq!(centre[0], 0.0);
        assert!((magnitude(centre) - 59.3).abs() < 0.5, "{centre:?}");
        assert!((magnitude(above_rail) - 97.8).abs() < 0.5, "{above_rail:?}");
        let low = Traction::field_ut(200.0, 0.8, RAIL_SHARE);
        assert!((magnitude(low) * 5.0 - magnitude(above_rail)).abs() < 1e-9);
        let traction = Traction {
            hz: 16.7,
            current_a: (200.0, 1000.0),
            phase: 0.0,
        };
        // The amplitude over a cycle: the auxiliaries standing, full load accelerating hard at
        // top speed, in between cruising.
        let amplitude = |v: f64, a: f64| {
            (0..60)
                .map(|k| traction.current_a(k as f64 / 1000.0, v, a).abs())
                .fold(0.0, f64::max)
        };
        assert!((amplitude(0.0, 0.0) - 200.0).abs() < 2.0);
        assert!((amplitude(40.0, 0.6) - 1000.0).abs() < 2.0);
        let cruising = amplitude(20.0, 0.0);
        assert!(cruising > 250.0 && cruising < 400.0, "{cruising}");
    }

    #[test]
    fn a_dc_line_s_field_is_steady_hundreds_of_micro_tesla_and_follows_the_load() {
        // 4 kA at full load, 80 % of it back in the rails: at the centre element the wire's
        // 0.2·4000/(5.5 − h) and the rails' pull the same way across the track (y), the
        // rails' vertical parts cancel; above a rail the rail's own field dominates.
        let dc = Traction {
            hz: 0.0,
            current_a: (1000.0, 4000.0),
            phase: 1.0,
        };
        let h = SENSOR_HEIGHT_M;
        let r2 = HALF_GAUGE_M * HALF_GAUGE_M + h * h;
        let wire = 0.2 * 4000.0 / (CONTACT_WIRE_M - h);
        let rails = 2.0 * 0.2 * 0.4 * 4000.0 * h / r2;
        let centre = Traction::field_ut(4000.0, 0.0, dc.rail_share());
        assert!(
            (centre[1].abs() - (wire + rails)).abs() < 1e-6,
            "{centre:?}"
        );
        assert!(centre[2].abs() < 1e-9 && centre[0] == 0.0, "{centre:?}");
        let above_rail = norm(Traction::field_ut(4000.0, 0.75, dc.rail_share()));
        assert!(
            above_rail > 2.0 * norm(centre),
            "{above_rail} vs {centre:?}"
        );
        // Steady: the same at any instant; the load sets it.
        assert_eq!(dc.current_a(0.0, 0.0, 0.0), 1000.0);
        assert_eq!(dc.current_a(0.013, 0.0, 0.0), 1000.0);
        assert!((dc.current_a(0.5, 40.0, 0.6) - 4000.0).abs() < 1e-9);
    }

    #[test]
    fn the_vibration_has_its_rms_and_no_mean_velocity() {
        let hz = 200.0;
        let mut vibration = Vibration::new(hz).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let (mut sq, mut velocity, mut worst) = (0.0, 0.0f64, 0.0f64);
        let n = (120.0 * hz) as usize;
        for _ in 0..n {
            let x = vibration.next(&mut rng);
            sq += x[0] * x[0];
            // 0.2 m/s² RMS integrated over two minutes.
            velocity += 0.2 * x[0] / hz;
            worst = worst.max(velocity.abs());
        }
        let rms = (sq / n as f64).sqrt();
        assert!((rms - 1.0).abs() < 0.05, "RMS {rms}");
        // The 1 Hz modes swing the velocity by a few cm/s and it stays there; white noise of
        // the same RMS drifts about 0.15 m/s in two minutes.
        assert!(worst < 0.05, "the vibration's velocity reached {worst} m/s");
    }

    #[test]
    fn a_test_run_stops_in_the_tunnel_backs_the_reversal_and_ends_at_the_end() {
        let legs = vec![Leg {
            track: 0,
            from_m: 0.0,
            to_m: 2500.0,
        }];
        let moves = moves(2500.0, 15.0, (600.0, 1900.0), Some(45.0), Some(650.0));
        let hz = 200.0;
        let states = timeline(&legs, &moves, hz, &mut ChaCha8Rng::seed_from_u64(1));
        // Standing inside the tunnel: the 45 s stop and the 10 s after backing to 1350 m.
        let standing_s = states
            .iter()
            .filter(|s| s.speed_mps == 0.0 && (600.0..=1900.0).contains(&s.along_m))
            .count() as f64
            / hz;
        assert!((standing_s - 55.0).abs() < 0.1, "{standing_s} s standing");
        let backed_m: f64 = states
            .windows(2)
            .filter(|w| w[1].speed_mps < 0.0)
            .map(|w| w[0].along_m - w[1].along_m)
            .sum();
        assert!((backed_m - 650.0).abs() < 1.0, "backed {backed_m} m");
        // Backing at half the cruise (7.5 m/s), never faster than the ±10 % wave allows.
        let slowest = states.iter().map(|s| s.speed_mps).fold(0.0, f64::min);
        assert!((-8.3..-6.0).contains(&slowest), "{slowest}");
        // The signed speed integrates to the positions.
        for w in states.windows(2) {
            let moved = w[1].along_m - w[0].along_m;
            assert!((moved - w[0].speed_mps / hz).abs() < 0.01, "{w:?}");
        }
        assert!((states.last().unwrap().along_m - 2500.0).abs() < 1e-9);
        // And the accelerations, which the IMU feels, to the speeds: every stop brakes to 0
        // (the IMU of a stop from 0.3 m/s in one sample kept 0.3 m/s).
        let mut v = 0.0;
        for st in &states {
            v += st.accel_mps2 / hz;
            assert!((v - st.speed_mps).abs() < 1e-9, "{v} against {st:?}");
        }
    }
}
