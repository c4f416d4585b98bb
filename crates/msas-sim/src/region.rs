//! A railway region at a real network's size: a double-track main line with two double-track
//! branches (flat junctions: the branch's far track crosses the main line's near one without
//! a switch), single-track branches, stations every few kilometres (a throat of two
//! crossovers at each end, their switches 20 m apart, and a passing loop), tunnels between
//! stations; survey runs that cover every track and test runs over routes through the
//! switches with stops.
//!
//! The geometry is only that of `tracks.geojson`: where a line's end lies within 1 m of
//! another line is a switch (CONTRACT §8), found here on the geometry alone
//! ([`Topology`]), so the same driver runs over a network made elsewhere
//! (`msas-analyze network --osm`; [`RegionOptions::tracks`]). The field, the array, the
//! vehicles, the traction current, the receiver and the sensors are those of the network
//! scenario ([`crate::network`]); the line is level (no heights, as OpenStreetMap's data) and
//! no train passes on the other track.
//!
//! Every run is written as in the network scenario (`DIR/survey-NN/`, `DIR/test-NN/` with
//! `capture.txt` and `truth.json`), beside `DIR/tracks.geojson` and `DIR/region.json`.

use std::collections::HashMap;
use std::io::{self, BufWriter};
use std::path::{Path as FsPath, PathBuf};

use rand::{RngExt as _, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::array::SimArray;
use crate::capture::ElementReading;
use crate::drive::{normal, one_object, OBJECTS, ORIGIN, SENSOR_HEIGHT_M, STANDARD_GRAVITY_MPS2};
use crate::field::{dipoles_field_ut, Dipole};
use crate::geometry::{add, Rotation, Vec3};
use crate::gnss::GnssFix;
use crate::network::{timeline_over, Move, Receiver, State, Traction, Vibration};
use crate::railway::{rolled, Body, ReceiverErrors, Vehicle};
use crate::route::{Path, STEP_M};
use crate::truth::{NetworkTruth, Truth};
use crate::world::{Drift, Interference, World};
use crate::{Model, SimOptions};

/// A line's end within this distance of another line is a switch, m (CONTRACT §8).
pub const JOIN_M: f64 = 1.0;

/// Distance between the two tracks of a double-track line, m.
const SPACING_M: f64 = 4.0;
/// Length of a crossover along the tracks (a 1:9 turnout pair 4 m apart), m.
const CROSSOVER_M: f64 = 40.0;
/// A station throat: the second crossover's switch this far beyond the first's far end, m
/// (a throat's switches lie 15-30 m apart).
const THROAT_GAP_M: f64 = 20.0;
/// A station's passing loop, m.
const LOOP_M: f64 = 400.0;
/// Radius of a branch's turnout curve, m (a 1:12 turnout and the curve after it).
const TURNOUT_RADIUS_M: f64 = 800.0;
/// Dipoles within this distance (east and north) of a sensor are summed, m.
const REACH_M: f64 = 30.0;

/// The region's knobs.
#[derive(Debug, Clone, PartialEq)]
pub struct RegionOptions {
    /// Total length of track to generate, km (20-2000).
    pub km: f64,
    /// Drive over this network instead (`tracks.geojson`, CONTRACT §8) of a generated one.
    pub tracks: Option<PathBuf>,
    /// Passes of survey runs over every track.
    pub survey_runs: u32,
    /// Test runs over random routes.
    pub test_runs: u32,
    /// Length of each test run's route, km, drawn from this range.
    pub test_km: (f64, f64),
    /// Cruising speed of the test runs, m/s.
    pub speed_mps: (f64, f64),
    /// Cruising speed of the survey runs, m/s.
    pub survey_speed_mps: (f64, f64),
    /// Each test run stops twice, for a time drawn from this range, s; `None`: no stops.
    pub stop_s: Option<(f64, f64)>,
    /// How hard the world is.
    pub world: World,
    /// AC traction current, A (as in the network scenario); `None`: none.
    pub traction_a: Option<(f64, f64)>,
    /// The test runs' receiver σ, m (as in the network scenario); `None`: the drive's.
    pub receiver_sigma_m: Option<(f64, f64)>,
    /// The car body's lateral play, m.
    pub play_m: Option<(f64, f64)>,
    /// The car body's roll, degrees.
    pub roll_deg: Option<(f64, f64)>,
    /// The survey runs are driven by another vehicle than the test runs.
    pub other_survey_vehicle: bool,
}

impl Default for RegionOptions {
    fn default() -> Self {
        RegionOptions {
            km: 300.0,
            tracks: None,
            survey_runs: 1,
            test_runs: 20,
            test_km: (3.0, 6.0),
            speed_mps: (10.0, 35.0),
            survey_speed_mps: (25.0, 35.0),
            stop_s: Some((30.0, 90.0)),
            world: World::TRAIN,
            traction_a: Some((200.0, 1000.0)),
            receiver_sigma_m: Some((1.5, 3.0)),
            play_m: Some((0.02, 0.04)),
            roll_deg: Some((1.0, 2.0)),
            other_survey_vehicle: true,
        }
    }
}

impl RegionOptions {
    /// Checks the knobs: an error names the one that is wrong.
    pub fn validate(&self) -> Result<(), String> {
        if self.tracks.is_none() && !(20.0..=2000.0).contains(&self.km) {
            return Err(format!("a region must be 20 to 2000 km, not {}", self.km));
        }
        if self.survey_runs == 0 {
            return Err("a map needs at least one survey pass".to_owned());
        }
        let (lo, hi) = self.test_km;
        if !(0.5 <= lo && lo <= hi && hi <= 200.0) {
            return Err(format!(
                "test routes must be 0.5 to 200 km, short to long, not {lo}-{hi}"
            ));
        }
        for (what, (lo, hi)) in [
            ("speeds", self.speed_mps),
            ("survey speeds", self.survey_speed_mps),
        ] {
            if !(1.0 <= lo && lo <= hi && hi <= 60.0) {
                return Err(format!(
                    "{what} must be 1 to 60 m/s, low to high, not {lo}-{hi}"
                ));
            }
        }
        if let Some((lo, hi)) = self.stop_s {
            if !(0.0 < lo && lo <= hi && hi <= 3600.0) {
                return Err(format!(
                    "stops must last 0 to 3600 s, short to long, not {lo}-{hi}"
                ));
            }
        }
        Ok(())
    }
}

/// A track of the region.
#[derive(Debug, Clone)]
struct Track {
    id: String,
    path: Path,
    /// Stretches inside a tunnel, m along the track.
    tunnels: Vec<(f64, f64)>,
}

impl Track {
    fn in_tunnel(&self, along_m: f64) -> bool {
        self.tunnels
            .iter()
            .any(|&(a, b)| (a..=b).contains(&along_m))
    }

    /// Distance along the track to the nearest portal, m (infinite without a tunnel).
    fn portal_m(&self, along_m: f64) -> f64 {
        self.tunnels
            .iter()
            .flat_map(|&(a, b)| [a, b])
            .map(|p| (p - along_m).abs())
            .fold(f64::INFINITY, f64::min)
    }
}

/// A switch as the geometry gives it: the end `end_m` (0 or the length) of track `track`
/// lies on track `other` at `other_m`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Switch {
    /// The track whose end it is.
    pub track: usize,
    /// That end, m along it (0 or its length).
    pub end_m: f64,
    /// The track it lies on.
    pub other: usize,
    /// Where, m along that track.
    pub other_m: f64,
}

/// A grid of the tracks' points, for the nearest track to a point.
#[derive(Debug, Default)]
struct PointGrid {
    cell_m: f64,
    cells: HashMap<(i64, i64), Vec<(u32, u32)>>,
}

impl PointGrid {
    fn new(tracks: &[Track], cell_m: f64) -> Self {
        let mut cells: HashMap<(i64, i64), Vec<(u32, u32)>> = HashMap::new();
        for (t, track) in tracks.iter().enumerate() {
            for (i, p) in track.path.points().iter().enumerate() {
                let key = (
                    (p[0] / cell_m).floor() as i64,
                    (p[1] / cell_m).floor() as i64,
                );
                cells.entry(key).or_default().push((t as u32, i as u32));
            }
        }
        PointGrid { cell_m, cells }
    }

    /// Every track point within `radius_m` (at most the cell) of `p`: (track, point index,
    /// distance).
    fn near(
        &self,
        tracks: &[Track],
        p: [f64; 2],
        radius_m: f64,
    ) -> impl Iterator<Item = (usize, usize, f64)> + '_ {
        let (cx, cy) = (
            (p[0] / self.cell_m).floor() as i64,
            (p[1] / self.cell_m).floor() as i64,
        );
        let points: Vec<(usize, usize, f64)> = (-1..=1)
            .flat_map(|dx| (-1..=1).map(move |dy| (cx + dx, cy + dy)))
            .filter_map(|key| self.cells.get(&key))
            .flatten()
            .filter_map(|&(t, i)| {
                let q = tracks[t as usize].path.points()[i as usize];
                let d = ((q[0] - p[0]).powi(2) + (q[1] - p[1]).powi(2)).sqrt();
                (d <= radius_m).then_some((t as usize, i as usize, d))
            })
            .collect();
        points.into_iter()
    }
}

/// The switches of a set of tracks, found on their geometry alone.
#[derive(Debug, Clone, Default)]
pub struct Topology {
    /// Every switch.
    pub switches: Vec<Switch>,
}

impl Topology {
    fn new(tracks: &[Track], grid: &PointGrid) -> Self {
        let mut switches = Vec::new();
        for (t, track) in tracks.iter().enumerate() {
            for end_m in [0.0, track.path.length_m()] {
                let p = track.path.pose(end_m).0;
                // Per other track, its nearest point to this end.
                let mut best: HashMap<usize, (usize, f64)> = HashMap::new();
                for (u, i, d) in grid.near(tracks, p, JOIN_M + STEP_M) {
                    if u != t && best.get(&u).is_none_or(|b| d < b.1) {
                        best.insert(u, (i, d));
                    }
                }
                let mut found: Vec<(usize, (usize, f64))> = best.into_iter().collect();
                found.sort_by_key(|f| f.0);
                for (u, (i, d)) in found {
                    if d <= JOIN_M {
                        switches.push(Switch {
                            track: t,
                            end_m,
                            other: u,
                            other_m: i as f64 * STEP_M,
                        });
                    }
                }
            }
        }
        Topology { switches }
    }

    /// Switches as places: the number of distinct points where lines meet.
    pub fn count(&self) -> usize {
        let mut places: Vec<(usize, i64)> = Vec::new();
        for s in &self.switches {
            // An end meeting an end is one switch, seen from both.
            let a = (s.track, (s.end_m * 4.0).round() as i64);
            let b = (s.other, (s.other_m * 4.0).round() as i64);
            if !places.contains(&b) && !places.contains(&a) {
                places.push(a);
            }
        }
        places.len()
    }
}

/// A stretch of one track a run drives, in either direction (`to_m` below `from_m`: against
/// the track's direction; the train then faces that way).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RegionLeg {
    /// The track ID.
    #[serde(skip)]
    pub track: usize,
    /// From, m along the track.
    pub from_m: f64,
    /// To, m along the track.
    pub to_m: f64,
}

impl RegionLeg {
    fn dir(&self) -> f64 {
        if self.to_m >= self.from_m {
            1.0
        } else {
            -1.0
        }
    }

    fn length_m(&self) -> f64 {
        (self.to_m - self.from_m).abs()
    }
}

/// One run in `region.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RegionRun {
    /// The run's folder.
    pub name: String,
    /// `survey` or `test`.
    pub kind: String,
    /// Its tracks in order, joined by ` `.
    pub route: Vec<String>,
    /// The legs, by track in `route`'s order.
    pub legs: Vec<RegionLeg>,
    /// Length of the route, m.
    pub length_m: f64,
    /// UTC of its first sample, s.
    pub start_unix_s: i64,
    /// Cruising speed, m/s.
    pub cruise_mps: f64,
    /// Its stops: where (m along the route) and how long (s).
    pub stops: Vec<(f64, f64)>,
}

/// `region.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RegionInfo {
    /// The track IDs.
    pub tracks: Vec<String>,
    /// Each track's length, m.
    pub track_length_m: Vec<f64>,
    /// Total length of track, m.
    pub total_m: f64,
    /// Switches (places where lines meet).
    pub switch_count: usize,
    /// The least distance between two switches on one track, m.
    pub closest_switches_m: f64,
    /// Every switch.
    pub switches: Vec<Switch>,
    /// Per track, its stretches in a tunnel, m.
    pub tunnels: Vec<Vec<(f64, f64)>>,
    /// The runs.
    pub runs: Vec<RegionRun>,
}

/// A smooth wandering line from `start` heading `heading` (radians clockwise from north):
/// control points every 500 m, the heading turning by up to 6° at each (radii of 4 km and
/// more).
fn wandering(
    start: [f64; 2],
    heading: f64,
    length_m: f64,
    rng: &mut ChaCha8Rng,
    lead: &[[f64; 2]],
) -> Path {
    let mut control: Vec<[f64; 2]> = lead.to_vec();
    if control.is_empty() {
        control.push(start);
    }
    let mut p = start;
    let mut h = heading;
    let mut s = 0.0;
    // Catmull-Rom through the lead's points: the first control step leaves along the
    // lead's heading.
    while s < length_m + 600.0 {
        p = [p[0] + 500.0 * h.sin(), p[1] + 500.0 * h.cos()];
        control.push(p);
        h += rng.random_range(-0.1..0.1);
        s += 500.0;
    }
    let lead_m: f64 = lead
        .windows(2)
        .map(|w| ((w[1][0] - w[0][0]).powi(2) + (w[1][1] - w[0][1]).powi(2)).sqrt())
        .sum();
    if lead.len() > 1 {
        // The lead is dense: join it to the curve through the rest.
        let tail = Path::through(&control[lead.len() - 1..], f64::INFINITY);
        let mut dense = lead.to_vec();
        dense.extend_from_slice(&tail.points()[1..]);
        Path::resampled(&dense, lead_m + length_m)
    } else {
        Path::through(&control, length_m)
    }
}

/// A line leaving `parent` at `at_m` on its `side` (−1 left, +1 right): the turnout curve
/// (radius [`TURNOUT_RADIUS_M`]) over its first 250 m, then a wandering line.
fn branch_off(parent: &Path, at_m: f64, side: f64, length_m: f64, rng: &mut ChaCha8Rng) -> Path {
    let lead: Vec<[f64; 2]> = (0..=2500)
        .map(|k| {
            let u = k as f64 * 0.1;
            let p = parent.offset_point(at_m + u, side * u * u / (2.0 * TURNOUT_RADIUS_M), 0.0);
            [p[0], p[1]]
        })
        .collect();
    let n = lead.len();
    let (a, b) = (lead[n - 11], lead[n - 1]);
    let heading = (b[0] - a[0]).atan2(b[1] - a[1]);
    wandering(b, heading, length_m - 250.0, rng, &lead)
}

/// A short track beside `on` from `at_m`: its lateral offset `offset(u)` over `length_m`.
fn beside(on: &Path, at_m: f64, length_m: f64, offset: &dyn Fn(f64) -> f64) -> Path {
    let steps = (length_m / STEP_M * 4.0) as usize;
    let dense: Vec<[f64; 2]> = (0..=steps)
        .map(|i| {
            let u = i as f64 * length_m / steps as f64;
            let p = on.offset_point(at_m + u, offset(u), 0.0);
            [p[0], p[1]]
        })
        .collect();
    Path::resampled(&dense, f64::INFINITY)
}

fn smoothstep(x: f64) -> f64 {
    let x = x.clamp(0.0, 1.0);
    x * x * (3.0 - 2.0 * x)
}

/// The generated region's tracks and, per line, the tunnels along its first track (m).
fn generate(km: f64, rng: &mut ChaCha8Rng) -> (Vec<Track>, Vec<(usize, f64, f64)>) {
    let total_m = km * 1000.0;
    // Track shares: the main line's two tracks half, two double branches 40 %, three single
    // branches 10 % (the crossovers and loops add about 2 %).
    let main_m = 0.25 * total_m;
    let double_m = 0.10 * total_m;
    let single_m = total_m / 30.0;
    let mut tracks: Vec<Track> = Vec::new();
    let push = |tracks: &mut Vec<Track>, id: String, path: Path| {
        tracks.push(Track {
            id,
            path,
            tunnels: Vec::new(),
        });
        tracks.len() - 1
    };
    let main_a = wandering([0.0, 0.0], std::f64::consts::FRAC_PI_2, main_m, rng, &[]);
    let main_b = main_a.parallel(SPACING_M);
    // Lines: (name, first track, second track if double).
    let mut lines: Vec<(String, Path, Option<Path>, Vec<f64>)> = Vec::new();
    let j1 = 0.3 * main_a.length_m();
    let j2 = 0.62 * main_a.length_m();
    let js = 0.46 * main_a.length_m();
    // Two double-track branches to the left: the far track crosses the main line's near one.
    let b1a = branch_off(&main_a, j1, -1.0, double_m, rng);
    let b1b = b1a.parallel(SPACING_M);
    let b2a = branch_off(&main_a, j2, -1.0, double_m, rng);
    let b2b = b2a.parallel(SPACING_M);
    let s1 = branch_off(&main_b, js, 1.0, single_m, rng);
    let (jb1, jb2) = (0.5 * b1b.length_m(), 0.5 * b2b.length_m());
    let s2 = branch_off(&b1b, jb1, 1.0, single_m, rng);
    let s3 = branch_off(&b2b, jb2, 1.0, single_m, rng);
    lines.push(("M".into(), main_a, Some(main_b), vec![j1, j2, js]));
    lines.push(("N".into(), b1a, Some(b1b), vec![0.0, jb1]));
    lines.push(("P".into(), b2a, Some(b2b), vec![0.0, jb2]));
    for (name, s) in [("Q", s1), ("R", s2), ("S", s3)] {
        lines.push((name.into(), s, None, vec![0.0]));
    }
    let mut tunnels = Vec::new();
    for (name, a, b, junctions) in lines {
        let length = a.length_m();
        // Stations every 4.5-6 km, kept 1.5 km from a junction and 1 km from the ends.
        let mut stations = Vec::new();
        let mut s = rng.random_range(1500.0..3000.0);
        while s + 1000.0 + 2.0 * LOOP_M < length {
            if junctions.iter().all(|j| (s - j).abs() > 1500.0) {
                stations.push(s);
            }
            s += rng.random_range(4500.0..6000.0);
        }
        let ia = push(&mut tracks, format!("{name}1"), a.clone());
        let ib = b.clone().map(|b| push(&mut tracks, format!("{name}2"), b));
        for (k, &s) in stations.iter().enumerate() {
            let id = |what: &str| format!("{name}-{:02}{what}", k + 1);
            match &b {
                Some(b) => {
                    // Throats at both ends (A→B, then 20 m on B→A), a loop beside B.
                    for (end, at) in [("w", s), ("e", s + 2.0 * CROSSOVER_M + LOOP_M + 200.0)] {
                        let x = beside(&a, at, CROSSOVER_M, &|u| {
                            SPACING_M * smoothstep(u / CROSSOVER_M)
                        });
                        let on_b = x.pose(x.length_m()).0;
                        let from_b = nearest_along(b, on_b) + THROAT_GAP_M;
                        let y = beside(b, from_b, CROSSOVER_M, &|u| {
                            -SPACING_M * smoothstep(u / CROSSOVER_M)
                        });
                        push(&mut tracks, id(&format!("{end}x")), x);
                        push(&mut tracks, id(&format!("{end}y")), y);
                    }
                    let loop_from = nearest_along(b, a.pose(s + 2.0 * CROSSOVER_M + 100.0).0);
                    let side = beside(b, loop_from, LOOP_M, &|u| {
                        SPACING_M
                            * smoothstep(u / CROSSOVER_M)
                            * smoothstep((LOOP_M - u) / CROSSOVER_M)
                    });
                    push(&mut tracks, id("l"), side);
                }
                None => {
                    // A single line's station: a loop to the right.
                    let side = beside(&a, s, LOOP_M, &|u| {
                        SPACING_M
                            * smoothstep(u / CROSSOVER_M)
                            * smoothstep((LOOP_M - u) / CROSSOVER_M)
                    });
                    push(&mut tracks, id("l"), side);
                }
            }
        }
        // A tunnel in every second of the gaps between stations (and the line's ends) that
        // leave 1.5 km and more 700 m from each and are clear of the junctions.
        let mut gaps = Vec::new();
        let mut from = 0.0;
        for &s in &stations {
            gaps.push((from, s));
            from = s + 2.0 * CROSSOVER_M + LOOP_M + 300.0;
        }
        gaps.push((from, length));
        let mut room = 0;
        for &(a0, b0) in &gaps {
            let (lo, hi) = (a0 + 700.0, b0 - 700.0);
            let clear = junctions.iter().all(|j| *j < lo - 300.0 || *j > hi + 300.0);
            if !(hi - lo > 1500.0 && clear) {
                continue;
            }
            room += 1;
            if room % 2 == 1 {
                let len = (hi - lo).min(rng.random_range(1000.0..2500.0));
                let from = lo + 0.5 * (hi - lo - len);
                tunnels.push((ia, from, from + len));
            }
        }
        let _ = ib;
    }
    (tracks, tunnels)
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

/// Marks on every track the stretches within 15 m of a tunnel's stretch of its line.
fn mark_tunnels(tracks: &mut [Track], grid: &PointGrid, tunnels: &[(usize, f64, f64)]) {
    for t in 0..tracks.len() {
        let n = tracks[t].path.points().len();
        let mut inside = Vec::with_capacity(n / 8 + 1);
        for i in (0..n).step_by(8) {
            let p = tracks[t].path.points()[i];
            let hit = grid.near(tracks, p, 15.0).any(|(u, j, _)| {
                let s = j as f64 * STEP_M;
                tunnels
                    .iter()
                    .any(|&(line, a, b)| line == u && (a..=b).contains(&s))
            });
            inside.push((i as f64 * STEP_M, hit));
        }
        let mut stretches = Vec::new();
        let mut from: Option<f64> = None;
        for (s, hit) in &inside {
            match (hit, from) {
                (true, None) => from = Some(*s),
                (false, Some(f)) => {
                    stretches.push((f, *s));
                    from = None;
                }
                _ => {}
            }
        }
        if let Some(f) = from {
            stretches.push((f, tracks[t].path.length_m()));
        }
        tracks[t].tunnels = stretches;
    }
}

/// Reads a `tracks.geojson` (CONTRACT §8: LineStrings with `properties.id`, WGS84) into the
/// simulator's plane.
fn read_tracks(path: &FsPath) -> io::Result<Vec<Track>> {
    let text = std::fs::read_to_string(path)?;
    let bad = |what: String| io::Error::other(format!("{}: {what}", path.display()));
    let json: serde_json::Value =
        serde_json::from_str(&text).map_err(|e| bad(format!("not GeoJSON: {e}")))?;
    let features = json
        .get("features")
        .and_then(|f| f.as_array())
        .ok_or_else(|| bad("no features".to_owned()))?;
    let plane = msas_geo::LocalPlane::new(ORIGIN.latitude_deg, ORIGIN.longitude_deg);
    let mut tracks = Vec::new();
    for (k, f) in features.iter().enumerate() {
        let id = f
            .pointer("/properties/id")
            .and_then(|v| v.as_str())
            .ok_or_else(|| bad(format!("feature {k} has no properties.id")))?;
        let coords = f
            .pointer("/geometry/coordinates")
            .and_then(|v| v.as_array())
            .ok_or_else(|| bad(format!("track {id} is not a LineString")))?;
        let points: Vec<[f64; 2]> = coords
            .iter()
            .filter_map(|c| {
                let c = c.as_array()?;
                let (lon, lat) = (c.first()?.as_f64()?, c.get(1)?.as_f64()?);
                Some(plane.to_plane(lat, lon))
            })
            .collect();
        if points.len() < 2 {
            return Err(bad(format!("track {id} has fewer than two points")));
        }
        tracks.push(Track {
            id: id.to_owned(),
            path: Path::resampled(&points, f64::INFINITY),
            tunnels: Vec::new(),
        });
    }
    if tracks.is_empty() {
        return Err(bad("no tracks".to_owned()));
    }
    Ok(tracks)
}

/// The region: tracks, switches and buried objects.
struct Region {
    tracks: Vec<Track>,
    topology: Topology,
    /// The objects by 30 m cell.
    dipoles: HashMap<(i64, i64), Vec<Dipole>>,
    earth_ut: Vec3,
}

impl Region {
    fn new(tracks: Vec<Track>, tunnels: &[(usize, f64, f64)], rng: &mut ChaCha8Rng) -> Self {
        let earth = crate::field::earth_field_ut(crate::drive::EARTH_FIELD_UT, 64.0, 3.0);
        let mut tracks = tracks;
        let grid = PointGrid::new(&tracks, 10.0);
        mark_tunnels(&mut tracks, &grid, tunnels);
        let topology = Topology::new(&tracks, &grid);
        // Objects over the strip of every track at the drive's density, where two strips
        // overlap only once (an object is kept on the first track whose strip holds it).
        let mut dipoles: HashMap<(i64, i64), Vec<Dipole>> = HashMap::new();
        for (t, track) in tracks.iter().enumerate() {
            for class in &OBJECTS {
                let count = ((track.path.length_m() + 40.0) * class.per_m).round() as usize;
                for _ in 0..count {
                    let d = one_object(&track.path, 0.0, 0.0, class, earth, rng);
                    let p = [d.position_m[0], d.position_m[1]];
                    let earlier = grid
                        .near(&tracks, p, class.lateral_max_m)
                        .any(|(u, _, _)| u < t);
                    if !earlier {
                        let key = (
                            (p[0] / REACH_M).floor() as i64,
                            (p[1] / REACH_M).floor() as i64,
                        );
                        dipoles.entry(key).or_default().push(d);
                    }
                }
            }
        }
        Region {
            tracks,
            topology,
            dipoles,
            earth_ut: earth,
        }
    }

    fn anomaly_ut(&self, point: Vec3) -> Vec3 {
        let (cx, cy) = (
            (point[0] / REACH_M).floor() as i64,
            (point[1] / REACH_M).floor() as i64,
        );
        let near = (-1..=1)
            .flat_map(|dx| (-1..=1).map(move |dy| (cx + dx, cy + dy)))
            .filter_map(|key| self.dipoles.get(&key))
            .flatten()
            .filter(|d| {
                (d.position_m[0] - point[0]).abs() < REACH_M
                    && (d.position_m[1] - point[1]).abs() < REACH_M
            });
        dipoles_field_ut(near, point)
    }

    fn tangent(&self, track: usize, along_m: f64) -> [f64; 2] {
        let h = self.tracks[track].path.pose(along_m).1;
        [h.sin(), h.cos()]
    }

    /// Where a train on `track` at `along_m` moving `dir` may turn off ahead, nearest first:
    /// (distance ahead, the place on this track, the track it turns onto, its direction).
    fn facing_ahead(&self, track: usize, along_m: f64, dir: f64) -> Vec<(f64, f64, usize, f64)> {
        let mut out = Vec::new();
        for s in &self.topology.switches {
            if s.other != track || (s.other_m - along_m) * dir <= 0.5 {
                continue;
            }
            let inward = if s.end_m == 0.0 { 1.0 } else { -1.0 };
            let heading = self.tangent(track, s.other_m).map(|c| c * dir);
            let leaves = self.tangent(s.track, s.end_m).map(|c| c * inward);
            if heading[0] * leaves[0] + heading[1] * leaves[1] > 0.866 {
                out.push(((s.other_m - along_m).abs(), s.other_m, s.track, inward));
            }
        }
        out.sort_by(|a, b| a.0.total_cmp(&b.0));
        out
    }

    /// Where a train reaching the end of `track` moving `dir` goes on: (track, along, dir).
    fn onward(&self, track: usize, dir: f64) -> Vec<(usize, f64, f64)> {
        let end_m = if dir > 0.0 {
            self.tracks[track].path.length_m()
        } else {
            0.0
        };
        let heading = self.tangent(track, end_m).map(|c| c * dir);
        let mut out = Vec::new();
        for s in &self.topology.switches {
            if s.track != track || (s.end_m - end_m).abs() > 0.5 {
                continue;
            }
            let t = self.tangent(s.other, s.other_m);
            let cos = t[0] * heading[0] + t[1] * heading[1];
            let d = if cos >= 0.0 { 1.0 } else { -1.0 };
            let room = if d > 0.0 {
                s.other_m < self.tracks[s.other].path.length_m() - 1.0
            } else {
                s.other_m > 1.0
            };
            if cos.abs() > 0.866 && room {
                out.push((s.other, s.other_m, d));
            }
        }
        out
    }

    /// A route from `start` (track, along, dir) of about `length_m`: at each facing switch
    /// `turn(track it leads to)` says whether to take it; it ends before a buffer stop.
    fn route(
        &self,
        start: (usize, f64, f64),
        length_m: f64,
        turn: &mut dyn FnMut(usize) -> bool,
    ) -> Vec<RegionLeg> {
        let (mut track, mut at, mut dir) = start;
        let mut legs = Vec::new();
        let mut total = 0.0;
        while total < length_m && legs.len() < 10_000 {
            let end_m = if dir > 0.0 {
                self.tracks[track].path.length_m()
            } else {
                0.0
            };
            let left = length_m - total;
            let mut next = None;
            for (ahead, here, onto, onto_dir) in self.facing_ahead(track, at, dir) {
                if ahead > left {
                    break;
                }
                if turn(onto) {
                    next = Some((here, onto, onto_dir));
                    break;
                }
            }
            match next {
                Some((here, onto, onto_dir)) => {
                    legs.push(RegionLeg {
                        track,
                        from_m: at,
                        to_m: here,
                    });
                    total += (here - at).abs();
                    let start_m = if onto_dir > 0.0 {
                        0.0
                    } else {
                        self.tracks[onto].path.length_m()
                    };
                    (track, at, dir) = (onto, start_m, onto_dir);
                }
                None if (end_m - at).abs() > left => {
                    legs.push(RegionLeg {
                        track,
                        from_m: at,
                        to_m: at + dir * left,
                    });
                    total = length_m;
                }
                None => match self.onward(track, dir).first() {
                    Some(&(onto, onto_m, onto_dir)) => {
                        legs.push(RegionLeg {
                            track,
                            from_m: at,
                            to_m: end_m,
                        });
                        total += (end_m - at).abs();
                        (track, at, dir) = (onto, onto_m, onto_dir);
                    }
                    None => {
                        // A buffer stop: the route ends 20 m before it.
                        let to = end_m - dir * 20.0;
                        if (to - at) * dir > 0.0 {
                            legs.push(RegionLeg {
                                track,
                                from_m: at,
                                to_m: to,
                            });
                        }
                        break;
                    }
                },
            }
        }
        legs.retain(|l| l.length_m() > 1e-6);
        legs
    }

    fn geojson(&self) -> String {
        let lines: Vec<(String, &Path, f64, f64)> = self
            .tracks
            .iter()
            .map(|t| (t.id.clone(), &t.path, 0.0, 0.0))
            .collect();
        crate::drive::geojson_with_heights(&lines, &|_, _| None)
    }
}

/// The survey routes: every track long enough for a run on its own end to end, then routes
/// through the short ones (crossovers, loops) that take every facing switch onto one not yet
/// driven, from 300 m before it to 300 m after the last.
fn survey_routes(region: &Region) -> Vec<Vec<RegionLeg>> {
    let n = region.tracks.len();
    let mut covered = vec![false; n];
    let mut routes = Vec::new();
    for (t, track) in region.tracks.iter().enumerate() {
        if track.path.length_m() > 2000.0 {
            routes.push(vec![RegionLeg {
                track: t,
                from_m: 0.0,
                to_m: track.path.length_m(),
            }]);
            covered[t] = true;
        }
    }
    for t in 0..n {
        if covered[t] {
            continue;
        }
        // Where its start lies on a track that leads into it.
        let Some(s) = region
            .topology
            .switches
            .iter()
            .find(|s| s.track == t && s.end_m == 0.0)
        else {
            // Nothing leads into it: on its own.
            routes.push(vec![RegionLeg {
                track: t,
                from_m: 0.0,
                to_m: region.tracks[t].path.length_m(),
            }]);
            covered[t] = true;
            continue;
        };
        let leaves = region.tangent(t, 0.0);
        let along = region.tangent(s.other, s.other_m);
        let dir = if along[0] * leaves[0] + along[1] * leaves[1] >= 0.0 {
            1.0
        } else {
            -1.0
        };
        let feeder_len = region.tracks[s.other].path.length_m();
        let from = (s.other_m - dir * 300.0).clamp(0.0, feeder_len);
        let mut last_new_m = 0.0;
        let mut travelled_to_switch = Vec::new();
        let mut pending = covered.clone();
        let mut taken = |onto: usize| {
            if !pending[onto] {
                pending[onto] = true;
                travelled_to_switch.push(onto);
                true
            } else {
                false
            }
        };
        let legs = region.route((s.other, from, dir), 20_000.0, &mut taken);
        // Cut the route 300 m after the last new track.
        let mut cut = Vec::new();
        let mut total = 0.0;
        for leg in &legs {
            cut.push(*leg);
            total += leg.length_m();
            if !covered[leg.track] && region.tracks[leg.track].path.length_m() <= 2000.0 {
                last_new_m = total;
            }
        }
        let keep_m = last_new_m + 300.0;
        let mut out = Vec::new();
        let mut total = 0.0;
        for leg in cut {
            if total >= keep_m {
                break;
            }
            let take = leg.length_m().min(keep_m - total);
            out.push(RegionLeg {
                track: leg.track,
                from_m: leg.from_m,
                to_m: leg.from_m + leg.dir() * take,
            });
            total += take;
        }
        for leg in &out {
            covered[leg.track] = true;
        }
        if !covered[t] {
            // Its switch was not reached: on its own.
            out = vec![RegionLeg {
                track: t,
                from_m: 0.0,
                to_m: region.tracks[t].path.length_m(),
            }];
            covered[t] = true;
        }
        routes.push(out);
    }
    routes
}

/// One run's model.
struct Run<'a> {
    region: &'a Region,
    array: SimArray,
    legs: Vec<RegionLeg>,
    states: Vec<State>,
    hz: f64,
    start_utc_s: i64,
    receiver: Receiver,
    world: World,
    speed_scale: f64,
    interference: Interference,
    drift: Option<Drift>,
    accel_bias_mps2: f64,
    traction: Option<Traction>,
    vibration: Vibration,
    body: Body,
    vehicle: Vehicle,
    receiver_errors: Option<ReceiverErrors>,
}

impl Run<'_> {
    fn track(&self, st: &State) -> &Track {
        &self.region.tracks[self.legs[st.leg].track]
    }

    /// The body's heading (the way the train faces: along its leg) at a state.
    fn heading(&self, st: &State, along_m: f64) -> f64 {
        let flip = if self.legs[st.leg].dir() < 0.0 {
            std::f64::consts::PI
        } else {
            0.0
        };
        self.track(st).path.pose(along_m).1 + flip
    }

    fn truth(&self, kind: &str) -> NetworkTruth {
        let step = (self.hz / 10.0).round().max(1.0) as usize;
        let mut out = NetworkTruth {
            route: self
                .legs
                .iter()
                .map(|l| self.region.tracks[l.track].id.as_str())
                .collect::<Vec<_>>()
                .join("-"),
            kind: kind.to_owned(),
            ..NetworkTruth::default()
        };
        let first_leg = self.states.first().map_or(0, |s| s.leg);
        for (i, st) in self.states.iter().enumerate() {
            if out.switch_unix_s.is_none() && st.leg != first_leg {
                out.switch_unix_s = Some(self.start_utc_s as f64 + i as f64 / self.hz);
            }
            if i % step != 0 {
                continue;
            }
            out.unix_time_s
                .push(round(self.start_utc_s as f64 + i as f64 / self.hz, 1e3));
            out.track_id.push(self.track(st).id.clone());
            out.along_m.push(round(st.along_m, 1e3));
            out.speed_mps.push(round(st.speed_mps, 1e3));
            out.in_tunnel.push(self.track(st).in_tunnel(st.along_m));
        }
        out
    }
}

fn round(x: f64, k: f64) -> f64 {
    (x * k).round() / k
}

impl Model for Run<'_> {
    fn samples(&self) -> u64 {
        self.states.len() as u64
    }

    fn reading(&mut self, index: u64, rng: &mut ChaCha8Rng) -> Vec<ElementReading> {
        let st = self.states[index as usize];
        let orient = self.legs[st.leg].dir();
        let path = &self.track(&st).path;
        let heading = self.heading(&st, st.along_m);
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
                let lateral_m = e.lateral_m + shift_m;
                let height_m = SENSOR_HEIGHT_M + self.vehicle.height_m - lateral_m * roll_rad.sin();
                // Right of the train is right of the track when it faces along it.
                let p = path.offset_point(st.along_m, orient * lateral_m, height_m);
                let world = add(self.region.earth_ut, self.region.anomaly_ut(p));
                let b = add(
                    rolled(body.to_body(world), roll_rad),
                    self.vehicle.own_field_ut(e.lateral_m, st.odometer_m),
                );
                let traction = self.traction.map_or([0.0; 3], |tr| {
                    let i_a = tr.current_a(t_s, st.speed_mps, st.accel_mps2);
                    Traction::field_ut(i_a, lateral_m, tr.rail_share())
                });
                std::array::from_fn(|i| b[i] + common[i] + e.lateral_m * gradient[i] + traction[i])
            })
            .collect();
        let h0 = self.heading(&st, st.along_m - 0.5 * orient);
        let h1 = self.heading(&st, st.along_m + 0.5 * orient);
        let dh = (h1 - h0 + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU)
            - std::f64::consts::PI;
        let moving = (st.speed_mps.abs() / 0.5).min(1.0);
        let vibration = 0.015 + moving * (0.1 + 0.2 * (st.speed_mps.abs() / 40.0).min(1.0));
        let shake = self.vibration.next(rng);
        let force = rolled(
            [
                st.accel_mps2 + self.accel_bias_mps2 + vibration * shake[0],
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
        if self.track(st).in_tunnel(st.along_m) {
            return None;
        }
        if let Some(errors) = &self.receiver_errors {
            let back = errors.reacquire_s.ceil() as usize;
            let hz = self.hz as usize;
            if (1..=back).any(|k| {
                index
                    .checked_sub(k * hz)
                    .and_then(|i| self.states.get(i))
                    .is_some_and(|s| self.track(s).in_tunnel(s.along_m))
            }) {
                return None;
            }
        }
        let p = self.track(st).path.pose(st.along_m).0;
        let heading = self.heading(st, st.along_m);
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
                let portal_m = self.track(st).portal_m(st.along_m);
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
        Some(GnssFix {
            utc_s: self.start_utc_s + second as i64,
            latitude_deg: lat,
            longitude_deg: lon,
            altitude_m: ORIGIN.altitude_m + 0.5 * normal(rng),
            speed_mps: speed,
            course_deg: (st.speed_mps.abs() > 0.5)
                .then(|| (heading.to_degrees() + 0.3 * normal(rng)).rem_euclid(360.0)),
        })
    }
}

/// The least distance between two switches on one track, m: the places on each track where
/// another's end lies or its own end meets another.
fn closest_switches_m(region: &Region) -> f64 {
    let mut closest = f64::INFINITY;
    for t in 0..region.tracks.len() {
        let mut on: Vec<f64> = (region.topology.switches.iter())
            .filter_map(|s| {
                if s.other == t {
                    Some(s.other_m)
                } else if s.track == t {
                    Some(s.end_m)
                } else {
                    None
                }
            })
            .collect();
        on.sort_by(f64::total_cmp);
        for w in on.windows(2) {
            if w[1] - w[0] > 1.0 {
                closest = closest.min(w[1] - w[0]);
            }
        }
    }
    closest
}

/// What [`simulate_region`] wrote.
#[derive(Debug, Clone, PartialEq)]
pub struct RegionWritten {
    /// `DIR/tracks.geojson`.
    pub tracks: PathBuf,
    /// `DIR/region.json`.
    pub info: RegionInfo,
    /// Each run's folder, in the order of `info.runs`.
    pub runs: Vec<PathBuf>,
    /// Samples over all runs.
    pub samples: u64,
}

/// Simulates a region into `dir`; `progress(run, runs)` before each run.
pub fn simulate_region(
    options: &RegionOptions,
    sim: &SimOptions,
    dir: &FsPath,
    progress: &mut dyn FnMut(usize, usize),
) -> io::Result<RegionWritten> {
    options.validate().map_err(io::Error::other)?;
    std::fs::create_dir_all(dir)?;
    let mut rng = ChaCha8Rng::seed_from_u64(sim.seed);
    let array = SimArray::new(&sim.array, &mut rng);
    let (tracks, tunnels) = match &options.tracks {
        Some(path) => (read_tracks(path)?, Vec::new()),
        None => generate(options.km, &mut rng),
    };
    let region = Region::new(tracks, &tunnels, &mut rng);
    let test_train = Vehicle::test_train(0.0, &mut rng);
    let survey_vehicle = if options.other_survey_vehicle {
        Vehicle::other(&mut rng)
    } else {
        test_train.clone()
    };
    let tracks_path = dir.join("tracks.geojson");
    std::fs::write(&tracks_path, region.geojson() + "\n")?;
    let mut plan: Vec<(String, &'static str, Vec<RegionLeg>)> = Vec::new();
    let surveys = survey_routes(&region);
    for _ in 0..options.survey_runs {
        for route in &surveys {
            let n = plan.len() + 1;
            plan.push((format!("survey-{n:02}"), "survey", route.clone()));
        }
    }
    // Test routes start on a track of 700 m or more, chosen by length, 300 m from its ends.
    let long: Vec<usize> = (0..region.tracks.len())
        .filter(|&t| region.tracks[t].path.length_m() > 700.0)
        .collect();
    let long_m: f64 = long.iter().map(|&t| region.tracks[t].path.length_m()).sum();
    if options.test_runs > 0 && long.is_empty() {
        return Err(io::Error::other(
            "no track of the network is 700 m long or more: nowhere to start a test run",
        ));
    }
    for k in 0..options.test_runs as usize {
        let mut pick = rng.random_range(0.0..long_m);
        let mut track = long[0];
        for &t in &long {
            let len = region.tracks[t].path.length_m();
            if pick < len {
                track = t;
                break;
            }
            pick -= len;
        }
        let len = region.tracks[track].path.length_m();
        let at = rng.random_range(300.0..len - 300.0);
        let dir = if rng.random_bool(0.5) { 1.0 } else { -1.0 };
        let length_m = 1000.0 * rng.random_range(options.test_km.0..=options.test_km.1);
        let mut turn_rng = ChaCha8Rng::seed_from_u64(rng.random());
        let legs = region.route((track, at, dir), length_m, &mut |_| {
            turn_rng.random_bool(0.4)
        });
        plan.push((format!("test-{:02}", k + 1), "test", legs));
    }
    let hz = f64::from(sim.array.sync_hz);
    let total_m: f64 = region.tracks.iter().map(|t| t.path.length_m()).sum();
    let closest = closest_switches_m(&region);
    let mut info = RegionInfo {
        tracks: region.tracks.iter().map(|t| t.id.clone()).collect(),
        track_length_m: region.tracks.iter().map(|t| t.path.length_m()).collect(),
        total_m,
        switch_count: region.topology.count(),
        closest_switches_m: closest,
        switches: region.topology.switches.clone(),
        tunnels: region.tracks.iter().map(|t| t.tunnels.clone()).collect(),
        runs: Vec::new(),
    };
    let mut folders = Vec::new();
    let mut samples = 0;
    let mut start_utc_s = sim.start_utc_s;
    for (i, (name, kind, legs)) in plan.iter().enumerate() {
        progress(i, plan.len());
        let mut run_rng = ChaCha8Rng::seed_from_u64(rng.random());
        let test = *kind == "test";
        let speeds = if test {
            options.speed_mps
        } else {
            options.survey_speed_mps
        };
        let cruise = run_rng.random_range(speeds.0..=speeds.1);
        let total: f64 = legs.iter().map(RegionLeg::length_m).sum();
        let mut stops = Vec::new();
        if let (true, Some((lo, hi))) = (test, options.stop_s) {
            if total > 1500.0 {
                for _ in 0..2 {
                    stops.push((
                        run_rng.random_range(500.0..total - 500.0),
                        run_rng.random_range(lo..=hi),
                    ));
                }
                stops.sort_by(|a, b| a.0.total_cmp(&b.0));
            }
        }
        let mut moves: Vec<Move> = stops
            .iter()
            .map(|&(to_u, dwell_s)| Move {
                to_u,
                cruise_mps: cruise,
                dwell_s,
            })
            .collect();
        moves.push(Move {
            to_u: total,
            cruise_mps: cruise,
            dwell_s: 0.0,
        });
        let place = |u: f64| {
            let mut rest = u;
            for (i, l) in legs.iter().enumerate() {
                let len = l.length_m();
                if rest <= len || i + 1 == legs.len() {
                    return (i, l.from_m + l.dir() * rest.clamp(0.0, len));
                }
                rest -= len;
            }
            (0, 0.0)
        };
        let states = timeline_over(&place, &moves, hz, &mut run_rng);
        let world = options.world;
        let speed_scale = 1.0 + world.speed_scale_sigma * normal(&mut run_rng);
        let interference = Interference::new(world.interference_ut, &mut run_rng);
        let drift = Drift::new(&world, array.elements.len(), hz, &mut run_rng);
        let accel_bias_mps2 = 0.02 * normal(&mut run_rng);
        let traction = options.traction_a.map(|current_a| Traction {
            hz: sim.array.traction_hz,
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
        let vehicle = if test {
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
            .filter(|_| test)
            .map(|sigma| ReceiverErrors::new(seconds, sigma, &mut run_rng));
        let mut run = Run {
            region: &region,
            array: array.clone(),
            legs: legs.clone(),
            states,
            hz,
            start_utc_s,
            receiver: if test {
                Receiver::Ordinary
            } else {
                Receiver::Survey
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
        info.runs.push(RegionRun {
            name: name.clone(),
            kind: (*kind).to_owned(),
            route: legs
                .iter()
                .map(|l| region.tracks[l.track].id.clone())
                .collect(),
            legs: legs.clone(),
            length_m: round(total, 1e3),
            start_unix_s: start_utc_s,
            cruise_mps: round(cruise, 1e3),
            stops: stops
                .iter()
                .map(|&(u, s)| (round(u, 1e3), round(s, 1e3)))
                .collect(),
        });
        start_utc_s += (run.samples() as f64 / hz).ceil() as i64 + 600;
        folders.push(folder);
    }
    progress(plan.len(), plan.len());
    let json = serde_json::to_string_pretty(&info).map_err(io::Error::other)?;
    std::fs::write(dir.join("region.json"), json + "\n")?;
    Ok(RegionWritten {
        tracks: tracks_path,
        info,
        runs: folders,
        samples,
    })
}

/// The region's tracks, switches and survey routes without simulating a run: what
/// [`simulate_region`] with the same options and `sim` drives (for tests, and for sizing a
/// region before simulating it).
pub fn plan_region(options: &RegionOptions, sim: &SimOptions) -> io::Result<RegionInfo> {
    options.validate().map_err(io::Error::other)?;
    let mut rng = ChaCha8Rng::seed_from_u64(sim.seed);
    // The same draws as `simulate_region` up to the region.
    let _ = SimArray::new(&sim.array, &mut rng);
    let (tracks, tunnels) = match &options.tracks {
        Some(path) => (read_tracks(path)?, Vec::new()),
        None => generate(options.km, &mut rng),
    };
    let region = Region::new(tracks, &tunnels, &mut rng);
    let surveys = survey_routes(&region);
    Ok(RegionInfo {
        tracks: region.tracks.iter().map(|t| t.id.clone()).collect(),
        track_length_m: region.tracks.iter().map(|t| t.path.length_m()).collect(),
        total_m: region.tracks.iter().map(|t| t.path.length_m()).sum(),
        switch_count: region.topology.count(),
        closest_switches_m: closest_switches_m(&region),
        switches: region.topology.switches.clone(),
        tunnels: region.tracks.iter().map(|t| t.tunnels.clone()).collect(),
        runs: surveys
            .into_iter()
            .enumerate()
            .map(|(k, legs)| RegionRun {
                name: format!("survey-{:02}", k + 1),
                kind: "survey".into(),
                route: legs
                    .iter()
                    .map(|l| region.tracks[l.track].id.clone())
                    .collect(),
                length_m: legs.iter().map(RegionLeg::length_m).sum(),
                legs,
                start_unix_s: 0,
                cruise_mps: 0.0,
                stops: Vec::new(),
            })
            .collect(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn region(km: f64, seed: u64) -> Region {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let (tracks, tunnels) = generate(km, &mut rng);
        Region::new(tracks, &tunnels, &mut rng)
    }

    #[test]
    fn a_generated_region_has_its_length_stations_with_throats_and_tunnels() {
        let r = region(100.0, 3);
        let total_km: f64 = r.tracks.iter().map(|t| t.path.length_m()).sum::<f64>() / 1000.0;
        assert!((97.0..110.0).contains(&total_km), "{total_km} km");
        // Every station of a double line has ten switches, of a single line two; the
        // junctions add seven.
        let stations = r.tracks.iter().filter(|t| t.id.ends_with("wx")).count();
        let loops = r.tracks.iter().filter(|t| t.id.ends_with('l')).count();
        assert!(stations >= 6, "{stations} double-line stations");
        let switches = r.topology.count();
        assert_eq!(switches, 8 * stations + 2 * loops + 7, "switches");
        // A throat's switches on B lie 20 m apart.
        assert!(
            (15.0..30.0).contains(&closest_switches_m(&r)),
            "{}",
            closest_switches_m(&r)
        );
        let tunnel_m: f64 = (r.tracks.iter().flat_map(|t| t.tunnels.iter()))
            .map(|(a, b)| b - a)
            .sum();
        assert!(tunnel_m > 2000.0, "{tunnel_m} m in tunnels");
    }

    #[test]
    fn survey_routes_drive_every_track_and_every_route_is_continuous() {
        let r = region(100.0, 4);
        let routes = survey_routes(&r);
        let mut driven = vec![0.0; r.tracks.len()];
        for route in &routes {
            for leg in route {
                driven[leg.track] += leg.length_m();
            }
            for w in route.windows(2) {
                let (a, b) = (
                    r.tracks[w[0].track].path.pose(w[0].to_m).0,
                    r.tracks[w[1].track].path.pose(w[1].from_m).0,
                );
                let gap = ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt();
                assert!(
                    gap < 1.5,
                    "a route jumps {gap} m from {} to {}",
                    r.tracks[w[0].track].id,
                    r.tracks[w[1].track].id
                );
            }
        }
        for (t, d) in driven.iter().enumerate() {
            let len = r.tracks[t].path.length_m();
            assert!(*d >= 0.95 * len, "{} driven {d} of {len} m", r.tracks[t].id);
        }
        // Far fewer runs than short tracks: a run takes every new crossover it meets.
        let short = r
            .tracks
            .iter()
            .filter(|t| t.path.length_m() <= 2000.0)
            .count();
        assert!(
            routes.len() < r.tracks.len() - short / 2,
            "{} routes",
            routes.len()
        );
    }

    #[test]
    fn a_test_route_turns_off_at_facing_switches_and_stops_before_a_buffer_stop() {
        let r = region(100.0, 5);
        let main = r.tracks.iter().position(|t| t.id == "M1").unwrap();
        let legs = r.route((main, 1000.0, 1.0), 200_000.0, &mut |_| true);
        assert!(legs.len() > 3, "{legs:?}");
        let last = legs.last().unwrap();
        let end = if last.dir() > 0.0 {
            r.tracks[last.track].path.length_m()
        } else {
            0.0
        };
        assert!(
            (last.to_m - end).abs() >= 19.0,
            "ends at {} of {}",
            last.to_m,
            end
        );
    }

    #[test]
    fn a_network_from_a_file_is_driven_over_its_own_switches() {
        let dir = tempfile::tempdir().unwrap();
        let file = dir.path().join("tracks.geojson");
        let r = region(100.0, 6);
        std::fs::write(&file, r.geojson()).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let again = Region::new(read_tracks(&file).unwrap(), &[], &mut rng);
        assert_eq!(again.tracks.len(), r.tracks.len());
        assert_eq!(again.topology.count(), r.topology.count());
        for (a, b) in r.tracks.iter().zip(&again.tracks) {
            assert_eq!(a.id, b.id);
            assert!(
                (a.path.length_m() - b.path.length_m()).abs() < 0.5,
                "{}",
                a.id
            );
        }
    }
}

#[cfg(test)]
mod simulated {
    use super::*;

    #[test]
    fn runs_over_a_network_from_a_file_follow_their_routes_and_survey_every_track() {
        // Two tracks 4 m apart and a crossover, as a tracks.geojson of another tool.
        let a = Path::resampled(&[[0.0, 0.0], [900.0, 0.0]], f64::INFINITY);
        let b = a.parallel(SPACING_M);
        let x = beside(&a, 300.0, CROSSOVER_M, &|u| {
            SPACING_M * smoothstep(u / CROSSOVER_M)
        });
        let region = Region {
            tracks: [("A", a), ("B", b), ("X", x)]
                .into_iter()
                .map(|(id, path)| Track {
                    id: id.into(),
                    path,
                    tunnels: Vec::new(),
                })
                .collect(),
            topology: Topology::default(),
            dipoles: HashMap::new(),
            earth_ut: [0.0; 3],
        };
        let dir = tempfile::tempdir().unwrap();
        let file = dir.path().join("in.geojson");
        std::fs::write(&file, region.geojson()).unwrap();
        let options = RegionOptions {
            tracks: Some(file),
            test_runs: 2,
            test_km: (0.5, 0.6),
            speed_mps: (15.0, 20.0),
            stop_s: None,
            ..RegionOptions::default()
        };
        let out = dir.path().join("out");
        let written =
            simulate_region(&options, &SimOptions::default(), &out, &mut |_, _| {}).unwrap();
        let info = &written.info;
        assert_eq!(info.switch_count, 2, "the crossover's two ends");
        // Every track surveyed over its whole length.
        for (t, id) in info.tracks.iter().enumerate() {
            let surveyed: f64 = (info.runs.iter().filter(|r| r.kind == "survey"))
                .flat_map(|r| r.route.iter().zip(&r.legs))
                .filter(|(track, _)| *track == id)
                .map(|(_, leg)| (leg.to_m - leg.from_m).abs())
                .sum();
            assert!(
                surveyed >= 0.95 * info.track_length_m[t],
                "{id}: {surveyed} m"
            );
        }
        // Each run's truth runs over its route's tracks in order and covers its length.
        for (run, folder) in info.runs.iter().zip(&written.runs) {
            let truth: Truth =
                serde_json::from_str(&std::fs::read_to_string(folder.join("truth.json")).unwrap())
                    .unwrap();
            let net = truth.network.unwrap();
            let mut seen: Vec<&String> = net.track_id.iter().collect();
            seen.dedup();
            let route: Vec<&String> = run.route.iter().collect();
            assert_eq!(seen, route, "{}", run.name);
            let travelled = net.travelled_m().last().copied().unwrap_or(0.0);
            assert!(
                (travelled - run.length_m).abs() < 0.02 * run.length_m + 2.0,
                "{}: {travelled} of {}",
                run.name,
                run.length_m
            );
            assert!(std::fs::metadata(folder.join("capture.txt")).unwrap().len() > 1000);
        }
    }
}
