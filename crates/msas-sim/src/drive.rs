//! The drive scenario (thesis chapter 4): a car (or train) with the array behind it drives the
//! same route again and again, back to the start between runs, over a field shaped by buried
//! ferromagnetic objects.

use rand::RngExt as _;
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

use crate::array::SimArray;
use crate::capture::ElementReading;
use crate::consist::{random_wheelsets, Consist, Onboard, Placement};
use crate::field::{dipoles_field_ut, Dipole};
use crate::geometry::{add, norm, scale, Origin, Rotation, Vec3};
use crate::gnss::GnssFix;
use crate::route::{default_paths, Path};
use crate::truth::{DriveTruth, LatLon, PassingTruth, PathTruth, PpsTruth, RunTruth, SampleTruth};
use crate::world::{Drift, Interference, Oncoming, World};
use crate::Model;

/// Kind of vehicle.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Vehicle {
    /// A road vehicle: varying lateral offset, 7–11 m/s.
    Car,
    /// A train: keeps to its rails, 12–20 m/s.
    Train,
    /// A person walking the sensors along the route: 0.5–0.9 m/s.
    Walk,
}

impl Vehicle {
    /// `car`, `train` or `walk`.
    pub fn name(self) -> &'static str {
        match self {
            Vehicle::Car => "car",
            Vehicle::Train => "train",
            Vehicle::Walk => "walk",
        }
    }

    /// The vehicle of a name.
    pub fn parse(name: &str) -> Option<Vehicle> {
        [Vehicle::Car, Vehicle::Train, Vehicle::Walk]
            .into_iter()
            .find(|v| v.name() == name)
    }
}

/// Parameters of a drive.
#[derive(Debug, Clone, PartialEq)]
pub struct DriveOptions {
    /// Runs from start to end.
    pub runs: u32,
    /// Length of the route, m.
    pub route_length_m: f64,
    /// The vehicle.
    pub vehicle: Vehicle,
    /// Whether the route forks; every third run then takes the branch.
    pub fork: bool,
    /// Trains on a neighbouring track level with the vehicle during a run, one per run from
    /// run 2 on (spread over the runs when there are fewer): head-on and overtaken in turn.
    pub passing_trains: u32,
    /// How hard the world is: run-to-run offsets, the GNSS speed's errors, interference,
    /// traffic ([`World::CAR`] by default; [`World::ideal`] for the kind world).
    pub world: World,
    /// The magnetometers that send, as `(element, family)`; `None`: all of them. The IMU
    /// sends only when its element is among them.
    pub sensors: Option<Vec<(u8, crate::sensors::Family)>>,
}

impl Default for DriveOptions {
    fn default() -> Self {
        DriveOptions {
            runs: 10,
            route_length_m: 360.0,
            vehicle: Vehicle::Car,
            fork: false,
            passing_trains: 0,
            world: World::CAR,
            sensors: None,
        }
    }
}

/// Height of the sensors above the road, m.
pub(crate) const SENSOR_HEIGHT_M: f64 = 0.35;
/// Dipoles further along the path than this are left out of a sample's field, m.
const WINDOW_M: f64 = 30.0;
/// Lateral offset of the lane driven back in, m (left of the outbound lane).
const RETURN_LANE_M: f64 = -3.5;
/// Lateral distance of the neighbouring track from the outbound lane, m (to the right).
const NEIGHBOUR_TRACK_M: f64 = 4.0;
/// Along-track distance within which a passing train counts as under way, m.
const PASSING_REACH_M: f64 = 10.0;
/// Along-track distance beyond which a passing train's field is left out, m.
const PASSING_WINDOW_M: f64 = 60.0;

/// A train on the neighbouring track, meeting the vehicle head-on during a run.
#[derive(Debug, Clone)]
struct Passing {
    run: u32,
    /// Sample at which the train's front is level with the array.
    meet_index: usize,
    speed_mps: f64,
    /// +1 the vehicle's way, −1 toward it.
    direction: f64,
    consist: Consist,
    /// Samples during which its field is computed.
    from_index: usize,
    to_index: usize,
}

#[derive(Debug, Clone, Copy)]
struct State {
    path: u8,
    s_m: f64,
    lateral_m: f64,
    reversed: bool,
    speed_mps: f64,
    accel_mps2: f64,
    run: u32,
    /// The GNSS speed's scale during this passage (1 + its error).
    speed_scale: f64,
}

/// The drive's model.
#[derive(Debug)]
pub struct Drive {
    array: SimArray,
    paths: Vec<Path>,
    /// Per path: dipoles near it with their arc-length projection, sorted.
    dipoles: Vec<Vec<(f64, Dipole)>>,
    states: Vec<State>,
    runs: Vec<RunTruth>,
    earth_ut: Vec3,
    vehicle_dipole: Dipole,
    vehicle: Vehicle,
    passing: Vec<Passing>,
    origin: Origin,
    start_utc_s: i64,
    sync_hz: f64,
    world: World,
    interference: Interference,
    oncoming: Vec<Oncoming>,
    drift: Option<Drift>,
    sensors: Option<Vec<(u8, crate::sensors::Family)>>,
}

pub(crate) fn normal(rng: &mut ChaCha8Rng) -> f64 {
    rng.sample(StandardNormal)
}

/// Kinds of buried object.
pub(crate) struct ObjectClass {
    pub(crate) lateral_max_m: f64,
    pub(crate) depth_m: (f64, f64),
    pub(crate) median_moment_am2: f64,
    pub(crate) per_m: f64,
}

/// Many small shallow objects (rebar, manhole covers, pipes) and a few large deep ones, so
/// that each sensor sees a few µT with spatial periods from a few metres to tens of metres.
pub(crate) const OBJECTS: [ObjectClass; 2] = [
    ObjectClass {
        lateral_max_m: 6.0,
        depth_m: (0.4, 1.5),
        median_moment_am2: 40.0,
        per_m: 0.8,
    },
    ObjectClass {
        lateral_max_m: 10.0,
        depth_m: (1.5, 5.0),
        median_moment_am2: 800.0,
        per_m: 0.06,
    },
];

pub(crate) fn unit(v: Vec3) -> Vec3 {
    scale(v, 1.0 / norm(v).max(1e-12))
}

/// One object of `class` near `path`, from arc length `from_m` on, scattered across a strip
/// `centre_m` to the right of the path.
pub(crate) fn one_object(
    path: &Path,
    from_m: f64,
    centre_m: f64,
    class: &ObjectClass,
    earth: Vec3,
    rng: &mut ChaCha8Rng,
) -> Dipole {
    let length = path.length_m();
    let s = rng.random_range(from_m - 20.0..length + 20.0);
    let lateral = centre_m + rng.random_range(-class.lateral_max_m..class.lateral_max_m);
    let depth = rng.random_range(class.depth_m.0..class.depth_m.1);
    let clamped = s.clamp(0.0, length);
    let mut position = path.offset_point(clamped, lateral, -depth);
    // Beyond the ends of the path the road goes on straight.
    let (_, heading) = path.pose(clamped);
    position[0] += (s - clamped) * heading.sin();
    position[1] += (s - clamped) * heading.cos();
    let magnitude = class.median_moment_am2 * (0.6 * normal(rng)).exp();
    // Induced magnetisation along the Earth's field plus a random remanent part.
    let remanent = unit([normal(rng), normal(rng), normal(rng)]);
    let direction = unit(add(scale(unit(earth), 0.6), scale(remanent, 0.8)));
    Dipole {
        position_m: position,
        moment_am2: scale(direction, magnitude),
    }
}

/// Objects scattered along a path from arc length `from_m` on.
fn scatter(path: &Path, from_m: f64, earth: Vec3, rng: &mut ChaCha8Rng) -> Vec<Dipole> {
    let span = path.length_m() - from_m + 40.0;
    let mut out = Vec::new();
    for class in &OBJECTS {
        for _ in 0..(span * class.per_m).round() as usize {
            out.push(one_object(path, from_m, 0.0, class, earth, rng));
        }
    }
    out
}

/// Arc length of the point of `path` nearest to `p`, and the distance to it.
fn project(path: &Path, p: Vec3) -> (f64, f64) {
    let mut best = (0.0, f64::INFINITY);
    for (i, q) in path.points().iter().enumerate() {
        let d = ((q[0] - p[0]).powi(2) + (q[1] - p[1]).powi(2)).sqrt();
        if d < best.1 {
            best = (i as f64 * crate::route::STEP_M, d);
        }
    }
    best
}

/// Speed along a passage of length `l` at arc length `u`: accelerate, cruise with slow
/// variation, brake to a stop.
fn speed_at(u: f64, l: f64, cruise: f64, accel: f64, wave: (f64, f64)) -> f64 {
    let v0 = 0.3;
    let up = (v0 * v0 + 2.0 * accel * u.max(0.0)).sqrt();
    let down = (v0 * v0 + 2.0 * accel * (l - u).max(0.0)).sqrt();
    let cruise = cruise * (1.0 + 0.12 * (2.0 * std::f64::consts::PI * u / wave.0 + wave.1).sin());
    up.min(down).min(cruise)
}

impl Drive {
    /// Builds the route, the objects, the timeline and the array.
    pub fn new(
        options: &DriveOptions,
        array: SimArray,
        sync_hz: u32,
        start_utc_s: i64,
        rng: &mut ChaCha8Rng,
    ) -> Self {
        let earth = crate::field::earth_field_ut(EARTH_FIELD_UT, 64.0, 3.0);
        let paths = default_paths(options.route_length_m, options.fork);
        let mut all = scatter(&paths[0], 0.0, earth, rng);
        if let Some(branch) = paths.get(1) {
            all.extend(scatter(branch, 120.0, earth, rng));
        }
        let dipoles = paths
            .iter()
            .map(|path| {
                let mut near: Vec<(f64, Dipole)> = all
                    .iter()
                    .filter_map(|d| {
                        let (s, dist) = project(path, d.position_m);
                        (dist < 15.0).then_some((s, *d))
                    })
                    .collect();
                near.sort_by(|a, b| a.0.total_cmp(&b.0));
                near
            })
            .collect();

        let hz = f64::from(sync_hz);
        let dt = 1.0 / hz;
        let (accel, cruise_range) = match options.vehicle {
            Vehicle::Car => (1.2, 7.0..11.0),
            Vehicle::Train => (0.6, 12.0..20.0),
            Vehicle::Walk => (0.5, 0.5..0.9),
        };
        let mut states = Vec::new();
        let mut runs = Vec::new();
        let pause = |states: &mut Vec<State>, seconds: f64, at: State| {
            for _ in 0..(seconds * hz) as usize {
                states.push(State {
                    speed_mps: 0.0,
                    accel_mps2: 0.0,
                    run: 0,
                    ..at
                });
            }
        };
        let mut last = State {
            path: 0,
            s_m: 0.0,
            lateral_m: 0.0,
            reversed: false,
            speed_mps: 0.0,
            accel_mps2: 0.0,
            run: 0,
            speed_scale: 1.0,
        };
        let world = options.world;
        // Each run's lateral offset in the outbound lane, drawn ahead: the passage back ends
        // where the next run starts.
        let bases: Vec<f64> = (0..=options.runs)
            .map(|_| {
                (world.lateral_spread_m * normal(rng))
                    .clamp(-world.lateral_max_m, world.lateral_max_m)
            })
            .collect();
        let jitter = world.weave_m;
        last.lateral_m = bases[0];
        pause(&mut states, 3.0, last);
        let smooth = |x: f64| {
            let x = x.clamp(0.0, 1.0);
            x * x * (3.0 - 2.0 * x)
        };
        for run in 1..=options.runs {
            let path_index = if options.fork && run % 3 == 0 { 1 } else { 0 };
            let l = paths[path_index].length_m();
            let base = bases[run as usize - 1];
            let next_base = bases[run as usize];
            let jitter_phase = rng.random_range(0.0..6.3);
            let wobble = |u: f64| {
                jitter
                    * ((std::f64::consts::TAU * u / 37.0 + jitter_phase).sin() - jitter_phase.sin())
            };
            let end_lateral = base + wobble(l);
            let back_lane = RETURN_LANE_M + 0.2 * normal(rng);
            let turn = (l / 3.0).min(15.0);
            for back in [false, true] {
                // Drawn only when asked for, so that the ideal world's draws stay the same.
                let speed_scale = if world.speed_scale_sigma > 0.0 {
                    1.0 + world.speed_scale_sigma * normal(rng)
                } else {
                    1.0
                };
                let cruise = rng.random_range(cruise_range.clone());
                let wave = (rng.random_range(40.0..90.0), rng.random_range(0.0..6.3));
                let lateral_at = |u: f64| {
                    if !back {
                        base + wobble(u)
                    } else if u < l / 2.0 {
                        // Turning into the other lane, then back to the start of the next run.
                        end_lateral + (back_lane - end_lateral) * smooth(u / turn)
                    } else {
                        back_lane + (next_base - back_lane) * smooth((u - (l - turn)) / turn)
                    }
                };
                let start_index = states.len() as u64;
                let mut u = 0.0;
                let mut v_prev = 0.0;
                let mut speed_sum = 0.0;
                while u < l {
                    let v = speed_at(u, l, cruise, accel, wave);
                    last = State {
                        path: path_index as u8,
                        s_m: if back { l - u } else { u },
                        lateral_m: lateral_at(u),
                        reversed: back,
                        speed_mps: v,
                        accel_mps2: (v - v_prev) * hz,
                        run: if back { 0 } else { run },
                        speed_scale,
                    };
                    states.push(last);
                    speed_sum += v;
                    v_prev = v;
                    u += v * dt;
                }
                if !back {
                    let end_index = states.len() as u64 - 1;
                    runs.push(RunTruth {
                        run,
                        path: path_index,
                        start_index,
                        end_index,
                        lateral_offset_m: base,
                        mean_speed_mps: speed_sum / (end_index - start_index + 1) as f64,
                    });
                }
                pause(&mut states, 3.0, last);
            }
        }
        // Whole seconds, so that the capture ends at an RST.
        let whole = states.len().div_ceil(sync_hz as usize) * sync_hz as usize;
        while states.len() < whole {
            states.push(State {
                speed_mps: 0.0,
                accel_mps2: 0.0,
                run: 0,
                ..last
            });
        }
        let vehicle_dipole = match options.vehicle {
            // The car's body ahead of the array (FRD): a few µT at the sensors.
            Vehicle::Car => Dipole {
                position_m: [1.8, 0.0, -0.3],
                moment_am2: [30.0, 5.0, 20.0],
            },
            Vehicle::Train => Dipole {
                position_m: [2.5, 0.0, -0.6],
                moment_am2: [150.0, 0.0, 100.0],
            },
            // A trolley's frame and the walker's phone: tenths of a µT at the sensors.
            Vehicle::Walk => Dipole {
                position_m: [0.8, 0.0, -0.2],
                moment_am2: [0.3, 0.05, 0.2],
            },
        };
        let interference = Interference::new(world.interference_ut, rng);
        let mut oncoming = Vec::new();
        // Poisson arrivals at the rate per km driven (no draw at all without traffic, so that
        // the ideal world's draws stay the same).
        for run in runs.iter().filter(|_| world.vehicles_per_km > 0.0) {
            let (from, to) = (run.start_index as f64 / hz, run.end_index as f64 / hz);
            let l = paths[run.path].length_m();
            let mean_gap_s = (to - from) / (world.vehicles_per_km * l / 1000.0);
            let mut t = from;
            loop {
                t += -mean_gap_s * (1.0 - rng.random_range(0.0..1.0f64)).ln();
                if t >= to || t.is_nan() {
                    break;
                }
                let own = states[(t * hz) as usize].speed_mps;
                oncoming.push(Oncoming::random(t, own, RETURN_LANE_M, rng));
            }
        }
        let drift = Drift::new(&world, array.elements.len(), hz, rng);
        let mut drive = Drive {
            world,
            drift,
            sensors: options.sensors.clone(),
            interference,
            oncoming,
            array,
            paths,
            dipoles,
            states,
            runs,
            earth_ut: earth,
            vehicle_dipole,
            vehicle: options.vehicle,
            passing: Vec::new(),
            origin: ORIGIN,
            start_utc_s,
            sync_hz: hz,
        };
        drive.passing = drive.draw_passing(options.passing_trains, rng);
        drive
    }

    /// Trains on the neighbouring track: the n-th is level with the array in the middle part
    /// of run 2 + n (spread over runs 2… when there are fewer runs than trains).
    fn draw_passing(&self, count: u32, rng: &mut ChaCha8Rng) -> Vec<Passing> {
        let runs = self.runs.len();
        if count == 0 || runs == 0 {
            return Vec::new();
        }
        let later = runs.saturating_sub(1).max(1);
        (0..count as usize)
            .map(|i| {
                let run = &self.runs[(1 + i * later / count as usize).min(runs - 1)];
                let span = (run.end_index - run.start_index) as f64;
                let meet_index =
                    run.start_index as usize + (rng.random_range(0.3..0.7) * span) as usize;
                // Every other train is met head-on; the others run the same way, slowly (leaving
                // a station), and the vehicle overtakes them.
                let (speed_mps, direction) = if i % 2 == 0 {
                    (rng.random_range(8.0..16.0), -1.0)
                } else {
                    (rng.random_range(0.5..3.0), 1.0)
                };
                let mut wheelsets = random_wheelsets(rng);
                // A locomotive's traction motors at the front: far stronger than a coach's
                // wheelsets, so that the array's near side sees as much as the route's own
                // signature (thesis §5.2).
                for offset in [3.0, 5.5, 14.0, 16.5] {
                    let m = rng.random_range(1500.0..3000.0);
                    wheelsets.push((
                        offset,
                        [
                            m * rng.random_range(0.5..1.0),
                            m * rng.random_range(-0.3..0.3),
                            -m * rng.random_range(0.3..0.8),
                        ],
                    ));
                }
                let onboard = Onboard::random(rng);
                let consist = Consist::new(wheelsets, onboard, rng);
                let mut passing = Passing {
                    run: run.run,
                    meet_index,
                    speed_mps,
                    direction,
                    consist,
                    from_index: meet_index,
                    to_index: meet_index,
                };
                let near = |p: &Passing, k: usize| {
                    let at = self.passing_placement(p, k);
                    let tail = at.front_m - at.direction * p.consist.length_m();
                    at.front_m.min(tail) < PASSING_WINDOW_M
                        && at.front_m.max(tail) > -PASSING_WINDOW_M
                };
                while passing.from_index > run.start_index as usize
                    && near(&passing, passing.from_index)
                {
                    passing.from_index -= 1;
                }
                while passing.to_index < run.end_index as usize && near(&passing, passing.to_index)
                {
                    passing.to_index += 1;
                }
                passing
            })
            .collect()
    }

    /// Where the front of a passing train is at sample `index`, along the track ahead of the
    /// array, m.
    fn passing_front_m(&self, passing: &Passing, index: usize) -> f64 {
        let s_meet = self.states[passing.meet_index].s_m;
        let s_now = self.states[index].s_m;
        let dt = (index as f64 - passing.meet_index as f64) / self.sync_hz;
        s_meet + passing.direction * passing.speed_mps * dt - s_now
    }

    fn passing_placement(&self, passing: &Passing, index: usize) -> Placement {
        Placement {
            front_m: self.passing_front_m(passing, index),
            direction: passing.direction,
            track_y_m: NEIGHBOUR_TRACK_M,
            rail_z_m: -SENSOR_HEIGHT_M,
            travelled_m: passing.speed_mps * index as f64 / self.sync_hz,
        }
    }

    /// The passing trains' field at element `lateral_m`, body axes (FRD), µT.
    fn passing_ut(&self, index: u64, lateral_m: f64) -> Vec3 {
        let index = index as usize;
        let point = [0.0, lateral_m, 0.0];
        self.passing
            .iter()
            .filter(|p| (p.from_index..=p.to_index).contains(&index))
            .fold([0.0; 3], |acc, p| {
                // The track frame has Z up; the body's Z points down.
                let b = p.consist.field_ut(self.passing_placement(p, index), point);
                add(acc, [b[0], b[1], -b[2]])
            })
    }

    /// Pose of the array at a sample: where element `lateral_m` is and how the body is turned.
    fn element_point(&self, st: &State, lateral_m: f64) -> (Vec3, f64) {
        let path = &self.paths[usize::from(st.path)];
        let side = if st.reversed { -1.0 } else { 1.0 };
        let p = path.offset_point(st.s_m, st.lateral_m + side * lateral_m, SENSOR_HEIGHT_M);
        let (_, heading) = path.pose(st.s_m);
        let heading = if st.reversed {
            heading + std::f64::consts::PI
        } else {
            heading
        };
        (p, heading)
    }

    /// The anomaly (objects only, no Earth, no vehicle) at a world point near arc length `s`
    /// of a path, µT in the world frame.
    pub fn anomaly_ut(&self, path: usize, s_m: f64, point: Vec3) -> Vec3 {
        let near = &self.dipoles[path];
        let lo = near.partition_point(|(s, _)| *s < s_m - WINDOW_M);
        let hi = near.partition_point(|(s, _)| *s <= s_m + WINDOW_M);
        dipoles_field_ut(near[lo..hi].iter().map(|(_, d)| d), point)
    }

    /// The noise-free field norm (Earth and objects) that element `lateral_m` sees on a run
    /// along `path` at lateral offset 0, sampled every `step_m`: the true signature.
    pub fn true_signature(&self, path: usize, lateral_m: f64, step_m: f64) -> Vec<f64> {
        let p = &self.paths[path];
        let n = (p.length_m() / step_m) as usize;
        (0..n)
            .map(|i| {
                let s = i as f64 * step_m;
                let point = p.offset_point(s, lateral_m, SENSOR_HEIGHT_M);
                norm(add(self.earth_ut, self.anomaly_ut(path, s, point)))
            })
            .collect()
    }

    fn passing_truth(&self, passing: &Passing) -> PassingTruth {
        let mut within = (passing.from_index..=passing.to_index).filter(|&k| {
            passing
                .consist
                .wheelset_x_m(self.passing_placement(passing, k))
                .any(|x| x.abs() <= PASSING_REACH_M)
        });
        let first = within.next().unwrap_or(passing.meet_index);
        let last = within.next_back().unwrap_or(first);
        let peak_ut = self
            .array
            .elements
            .iter()
            .map(|e| {
                (passing.from_index..=passing.to_index)
                    .map(|k| norm(self.passing_ut(k as u64, e.lateral_m)))
                    .fold(0.0, f64::max)
            })
            .collect();
        let unix = |k: usize| self.start_utc_s as f64 + k as f64 / self.sync_hz;
        PassingTruth {
            run: passing.run,
            start_unix_s: unix(first),
            end_unix_s: unix(last),
            from_s_m: self.states[first].s_m,
            to_s_m: self.states[last].s_m,
            side: "right".to_owned(),
            nearest_element: self
                .array
                .elements
                .iter()
                .max_by(|a, b| a.lateral_m.total_cmp(&b.lateral_m))
                .map_or(0, |e| e.element),
            speed_mps: passing.speed_mps,
            same_direction: passing.direction > 0.0,
            peak_ut,
        }
    }

    /// The route's lanes as tracks (CONTRACT §8): `out` (the path), `back` (the lane driven
    /// back in, 3.5 m to the left), and with a fork `branch-out` and `branch-back` from
    /// where the branch leaves the route.
    pub fn tracks_geojson(&self) -> String {
        let mut lines = vec![
            ("out".to_owned(), &self.paths[0], 0.0, 0.0),
            ("back".to_owned(), &self.paths[0], RETURN_LANE_M, 0.0),
        ];
        if let Some(branch) = self.paths.get(1) {
            // The first point of the branch 0.5 m off the route, less a step: its first
            // coordinate lies on the route (a switch).
            let main = &self.paths[0];
            let leaves = (0..branch.points().len())
                .map(|i| i as f64 * crate::route::STEP_M)
                .find(|&s| {
                    let (a, _) = branch.pose(s);
                    let (b, _) = main.pose(s);
                    (a[0] - b[0]).hypot(a[1] - b[1]) > 0.5
                })
                .unwrap_or(0.0);
            let from = (leaves - crate::route::STEP_M).max(0.0);
            lines.push(("branch-out".to_owned(), branch, 0.0, from));
            lines.push(("branch-back".to_owned(), branch, RETURN_LANE_M, from));
        }
        geojson(&lines)
    }

    /// The paths of the route.
    pub fn paths(&self) -> &[Path] {
        &self.paths
    }

    /// The truth of the drive.
    pub fn truth(&self) -> DriveTruth {
        let geo = |p: [f64; 2]| {
            let (lat, lon) = self.origin.to_geodetic([p[0], p[1], 0.0]);
            LatLon { lat, lon }
        };
        DriveTruth {
            vehicle: self.vehicle.name().to_owned(),
            paths: self
                .paths
                .iter()
                .map(|p| PathTruth {
                    start: geo(p.pose(0.0).0),
                    end: geo(p.pose(p.length_m()).0),
                    length_m: p.length_m(),
                })
                .collect(),
            runs: self.runs.clone(),
            pps: self
                .states
                .iter()
                .step_by(self.sync_hz as usize)
                .enumerate()
                .map(|(second, st)| {
                    let (p, _) = self.element_point(st, 0.0);
                    let (lat, lon) = self.origin.to_geodetic(p);
                    PpsTruth {
                        utc_s: self.start_utc_s + second as i64,
                        lat,
                        lon,
                        speed_mps: st.speed_mps,
                    }
                })
                .collect(),
            samples: SampleTruth {
                run: self.states.iter().map(|s| s.run).collect(),
                path: self.states.iter().map(|s| s.path).collect(),
                s_m: self
                    .states
                    .iter()
                    .map(|s| ((s.s_m * 1000.0).round() / 1000.0) as f32)
                    .collect(),
                speed_mps: self
                    .states
                    .iter()
                    .map(|s| ((s.speed_mps * 1000.0).round() / 1000.0) as f32)
                    .collect(),
            },
            passing: self.passing.iter().map(|p| self.passing_truth(p)).collect(),
        }
    }
}

/// Intensity of the Earth's field at the test site, µT (thesis §2.2.1).
pub const EARTH_FIELD_UT: f64 = 48.0;

/// The test site: the DLR campus in Oberpfaffenhofen.
pub const ORIGIN: Origin = Origin {
    latitude_deg: 48.0867,
    longitude_deg: 11.2800,
    altitude_m: 590.0,
};

/// Position noise of the receiver, m (1 σ per horizontal axis).
const GNSS_POSITION_NOISE_M: f64 = 0.25;
/// Largest position error per horizontal axis, m: the errors stay below 1 m (thesis §4.2.3).
const GNSS_POSITION_MAX_M: f64 = 0.6;

impl Model for Drive {
    fn samples(&self) -> u64 {
        self.states.len() as u64
    }

    fn reading(&mut self, index: u64, rng: &mut ChaCha8Rng) -> Vec<ElementReading> {
        let st = self.states[index as usize];
        let (_, heading) = self.element_point(&st, 0.0);
        let body = Rotation::from_heading(heading);
        let path = usize::from(st.path);
        let vehicle = self.vehicle_dipole;
        let earth = self.earth_ut;
        let t_s = index as f64 / self.sync_hz;
        let (common, gradient) = self.interference.at(t_s);
        // The oncoming cars near enough to be felt.
        let near: Vec<&Oncoming> = (self.oncoming.iter())
            .filter(|o| (t_s - o.meet_s).abs() * o.closing_mps <= crate::world::ONCOMING_REACH_M)
            .collect();
        let fields: Vec<Vec3> = self
            .array
            .elements
            .iter()
            .map(|e| {
                let (p, _) = self.element_point(&st, e.lateral_m);
                let world = add(earth, self.anomaly_ut(path, st.s_m, p));
                let mut b = add(
                    add(
                        body.to_body(world),
                        vehicle.field_ut([0.0, e.lateral_m, 0.0]),
                    ),
                    self.passing_ut(index, e.lateral_m),
                );
                b = add(b, add(common, scale(gradient, e.lateral_m)));
                for o in &near {
                    b = add(b, o.field_ut(t_s, e.lateral_m));
                }
                b
            })
            .collect();
        // Centripetal acceleration v²κ toward the inside of the bend (right positive).
        let p = &self.paths[path];
        let (_, h0) = p.pose(st.s_m - 0.5);
        let (_, h1) = p.pose(st.s_m + 0.5);
        let dh = (h1 - h0 + std::f64::consts::PI).rem_euclid(2.0 * std::f64::consts::PI)
            - std::f64::consts::PI;
        let direction = if st.reversed { -1.0 } else { 1.0 };
        let curvature_accel = st.speed_mps * st.speed_mps * dh * direction;
        let vibration = match self.vehicle {
            Vehicle::Car => 0.05,
            Vehicle::Train => 0.02,
            // The gait.
            Vehicle::Walk => 0.3,
        };
        let force = [
            st.accel_mps2 + vibration * normal(rng),
            curvature_accel + vibration * normal(rng),
            -STANDARD_GRAVITY_MPS2 + vibration * normal(rng),
        ];
        let mut readings = Drift::read(self.drift.as_mut(), &self.array, &fields, force, rng);
        if let Some(kept) = &self.sensors {
            let has = |element: u8, family| kept.contains(&(element, family));
            for r in &mut readings {
                if !has(r.element, crate::sensors::Family::Pni) {
                    r.pni = None;
                }
                if !has(r.element, crate::sensors::Family::Kmx) {
                    r.kmx = None;
                }
                if r.pni.is_none() && r.kmx.is_none() {
                    r.xsens_accel = None;
                }
            }
        }
        readings
    }

    fn fix(&self, second: u64, rng: &mut ChaCha8Rng) -> Option<GnssFix> {
        let index = (second as f64 * self.sync_hz) as usize;
        let st = self.states.get(index)?;
        let (p, heading) = self.element_point(st, 0.0);
        let mut error = || {
            (GNSS_POSITION_NOISE_M * normal(rng)).clamp(-GNSS_POSITION_MAX_M, GNSS_POSITION_MAX_M)
        };
        let (east, north) = (p[0] + error(), p[1] + error());
        let (lat, lon) = self.origin.to_geodetic([east, north, 0.0]);
        // The receiver states the speed of a moment ago, with its passage's scale error.
        let lag = (self.world.speed_latency_s * self.sync_hz).round() as usize;
        let then = &self.states[index.saturating_sub(lag)];
        let speed =
            (then.speed_mps * st.speed_scale + self.world.speed_noise_mps * normal(rng)).max(0.0);
        Some(GnssFix {
            utc_s: self.start_utc_s + second as i64,
            latitude_deg: lat,
            longitude_deg: lon,
            altitude_m: self.origin.altitude_m + 0.5 * normal(rng),
            speed_mps: speed,
            course_deg: (st.speed_mps > 0.5)
                .then(|| (heading.to_degrees() + 0.3 * normal(rng)).rem_euclid(360.0)),
        })
    }
}

/// Value of 1 g, m/s².
pub const STANDARD_GRAVITY_MPS2: f64 = 9.80665;

/// A GeoJSON `FeatureCollection` of tracks (CONTRACT §8): each `(id, path, lateral offset to
/// the right, m, first arc length, m)`, a coordinate every 5 m and at the end.
pub(crate) fn geojson(lines: &[(String, &Path, f64, f64)]) -> String {
    geojson_with_heights(lines, &|_, _| None)
}

/// [`geojson`] with the rails' height as a third coordinate where `height_m(line, s)` gives
/// one (line index, arc length).
pub(crate) fn geojson_with_heights(
    lines: &[(String, &Path, f64, f64)],
    height_m: &dyn Fn(usize, f64) -> Option<f64>,
) -> String {
    let features: Vec<serde_json::Value> = lines
        .iter()
        .enumerate()
        .map(|(line, (id, path, lateral_m, from_m))| {
            let span = path.length_m() - from_m;
            let n = (span / 5.0).ceil().max(1.0) as usize;
            let coordinates: Vec<Vec<f64>> = (0..=n)
                .map(|i| {
                    let s = (from_m + i as f64 * 5.0).min(path.length_m());
                    let p = path.offset_point(s, *lateral_m, 0.0);
                    let (lat, lon) = ORIGIN.to_geodetic([p[0], p[1], 0.0]);
                    let mut c = vec![(lon * 1e8).round() / 1e8, (lat * 1e8).round() / 1e8];
                    if let Some(h) = height_m(line, s) {
                        c.push((h * 1e3).round() / 1e3);
                    }
                    c
                })
                .collect();
            serde_json::json!({
                "type": "Feature",
                "properties": { "id": id },
                "geometry": { "type": "LineString", "coordinates": coordinates },
            })
        })
        .collect();
    serde_json::json!({ "type": "FeatureCollection", "features": features }).to_string()
}
