//! The tracker (`msas-analyze track`, CONTRACT §8): a particle filter over (track, along-track
//! position, direction, speed) on a magnetic map, causal throughout.
//!
//! * **Motion**: every 50 ms each particle's speed follows the IMU's forward specific force
//!   (its bias estimated against the GNSS speed while there is one) with a random walk of
//!   `motion.accel_noise_mps2`; its position follows its speed; at a switch it takes one of the
//!   tracks that continue its motion, at random, so that every branch keeps particles.
//! * **Magnetic measurement**: the field norm of every sensor over the last `field.window_m`
//!   (50 ms bins), placed by each particle on its own track behind it (its speed now, the
//!   IMU's speed changes back in time), compared with the map with the thesis's L1 distance
//!   after removing each sensor's mean (offsets and slow drift do not count), every
//!   `field.update_m` of travel. Its likelihood has the measurement's own scale: per bin the
//!   variance of the sensor family's noise, of the map's run-to-run spread there and of a
//!   model error learned where the place is sure; per sensor a multivariate Student-t
//!   (`field.student_nu`) over the window's independent values (`field.correlation_m`), so that
//!   one sensor that fits nowhere cannot decide; the sensors' sum tempered by how many see
//!   the same error (`field.sensor_redundancy`) and by the windows' overlap. The fused mean L1
//!   residual `R` is what the status and the searches compare with random places.
//! * **GNSS** where present and used: position (σ `gnss.sigma_m`) and speed (σ 0.2 m/s).
//! * **Resampling** per hypothesis (track and direction): each keeps at least a twentieth of
//!   the particles while its weight is above 10⁻⁴, so that a parallel track stays alive until
//!   the signatures decide.
//! * **Cold start** (and recovery when lost): a global search of the window over every track,
//!   direction, position (1 m) and speed (1-90 m/s, 5 % steps), whose best candidates are
//!   refined (1 %, 0.5 m) and injected as particles (sensor-resetting localization, Lenser &
//!   Veloso 2000).

use std::collections::{HashMap, VecDeque};
use std::ops::Range;

use msas_mcap::messages::{covariance_type, LocationFix, Timestamp, TrackEstimate};
use msas_mcap::ArrayConfig;
use rand::{RngExt as _, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use serde::{Deserialize, Serialize};

use crate::calibration::SensorCalibration;
use crate::config::{TrackerConfig, BIN_NS};
use crate::error::Result;
use crate::field::FieldFilter;
use crate::geo::LatLon;
use crate::index::SignatureIndex;
use crate::map::Map;
use crate::network::{Network, STANDARD_GRAVITY_MPS2};
use crate::sensors::{Family, SensorId};

/// Bins kept (60 s: a window of `field.window_m` at 0.5 m/s).
const MAX_BINS: usize = (crate::config::KEPT_NS / BIN_NS) as usize;
/// Bins of a window at most (evenly thinned).
const MAX_WINDOW_BINS: usize = 48;
/// The shortest window in time, s: twelve bins (a window needs ten).
const MIN_WINDOW_S: f64 = 0.6;
/// Sensors a map may have at most.
pub const MAX_SENSORS: usize = 64;
/// Map cells per tile of the inverse variances' table, which is rebuilt tile by tile where
/// the particles score (128 m at the map's 0.25 m).
const TILE_CELLS: usize = 512;
/// The inverse variances are rebuilt at most once per this many updates (30 m).
const REBUILD_UPDATES: u32 = 10;
/// Rows every this many ns (0.1 s).
pub const ROW_NS: u64 = 100_000_000;

/// What the filter knows at a row (`track.csv`'s `status`, CONTRACT §8).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Status {
    /// One place holds the probability and its match with the map (or a GNSS fix) is sound.
    Tracking,
    /// As `tracking`, and the train stands (IMU and field still): the place is held.
    Standstill,
    /// No place yet holds the probability (a cold start): the row is the best guess, its σ
    /// the spread of every hypothesis, no track named.
    Searching,
    /// The filter held a place and no longer does (the match went bad, the hypotheses
    /// spread): no track named until it holds one again.
    Lost,
}

impl Status {
    /// The name `track.csv` and `msas.TrackEstimate` use.
    pub fn as_str(self) -> &'static str {
        match self {
            Status::Tracking => "tracking",
            Status::Standstill => "standstill",
            Status::Searching => "searching",
            Status::Lost => "lost",
        }
    }

    /// The status of a name, if it is one.
    pub fn parse(name: &str) -> Option<Status> {
        [
            Status::Tracking,
            Status::Standstill,
            Status::Searching,
            Status::Lost,
        ]
        .into_iter()
        .find(|s| s.as_str() == name)
    }

    /// Whether the filter holds a place (`tracking` or `standstill`).
    pub fn locked(self) -> bool {
        matches!(self, Status::Tracking | Status::Standstill)
    }
}

/// One row of `track.csv`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Row {
    /// Time, Unix s.
    pub unix_time_s: f64,
    /// Track, when the filter can tell.
    pub track_id: Option<String>,
    /// Along that track (the most probable one), m.
    pub along_m: f64,
    /// Latitude, degrees.
    pub lat: f64,
    /// Longitude, degrees.
    pub lon: f64,
    /// Speed, m/s.
    pub speed_mps: f64,
    /// 1-σ along-track uncertainty, m.
    pub sigma_m: f64,
    /// Whether a GNSS fix was used in the last 1.5 s.
    pub gnss_used: bool,
    /// What the filter knows.
    pub status: Status,
    /// Probability of every track (in the map's order).
    pub probability: Vec<f64>,
    /// The most probable track's index.
    pub best_track: usize,
}

#[derive(Debug, Clone, Copy)]
struct Hist {
    track: usize,
    /// Where it left that track, m.
    at_m: f64,
    /// Its direction of motion there (+1 along `along_m`).
    motion: f64,
    /// Where it entered the current one, m.
    entered_m: f64,
    /// Its direction of motion on the current track as it entered.
    entered_motion: f64,
}

#[derive(Debug, Clone, Copy)]
struct Particle {
    track: usize,
    along_m: f64,
    /// The train's orientation on the track: +1 when its front faces increasing `along_m`.
    dir: f64,
    /// Signed speed, m/s: negative while the train backs (moves against its orientation).
    speed_mps: f64,
    /// Its hypothesis of the IMU's forward bias, m/s².
    bias_mps2: f64,
    /// The gradient ahead of the vehicle (rise per metre) whose share of gravity the
    /// tracker's IMU bias already holds for this particle: the gradient where it stood when
    /// a standstill measured the bias, or 0 where the bias was measured without gradient.
    grade_ref: f64,
    log_w: f64,
    hist: Option<Hist>,
}

/// A bin of samples: mid time, the IMU's velocity change so far, per sensor mean norm.
#[derive(Debug, Clone)]
struct Bin {
    t_s: f64,
    u_mps: f64,
    /// The time spent moving so far, s: a particle's IMU bias acts on its speed only then.
    moving_s: f64,
    norm: Vec<f32>,
}

/// The bins of a window and where each lies behind the newest (for a speed `v`: `v·tau − a`).
struct Window {
    /// Per bin, per map sensor: measured norm minus nothing (means removed per particle).
    forward: Vec<Vec<f32>>,
    backward: Vec<Vec<f32>>,
    tau_s: Vec<f64>,
    a_m: Vec<f64>,
    /// ∫ (M_now − M(t)) dt from the bin to now, M the time spent moving, s²: a bias b moves
    /// the bin b times this.
    moving_s2: Vec<f64>,
    /// The path between two of its bins, m.
    spacing_m: f64,
}

/// What the filter's particles say at one time ([`Filter::estimate`]).
struct Estimate {
    /// Per track, the weight of the particles on it.
    prob: Vec<f64>,
    /// The track that holds the most.
    best: usize,
    /// The mean place on it of the cluster around the weighted median, m.
    along_m: f64,
    /// The cluster's spread, m.
    sigma_m: f64,
    /// Its mean signed speed, m/s.
    speed_mps: f64,
    /// Its orientation, +1 or −1.
    dir: f64,
    /// The weight of the best track and of the particles on other tracks beside its place
    /// (the branch just past a switch).
    place_probability: f64,
}

/// A switch end as a key: track, place in mm, moving along `along_m`.
type SwitchEnd = (usize, i64, bool);

struct Filter<'a> {
    cfg: TrackerConfig,
    map: &'a Map,
    network: &'a Network,
    particles: Vec<Particle>,
    target: usize,
    rng: ChaCha8Rng,
    /// Per junction node and direction (+1, −1): the continuations.
    continuations: HashMap<SwitchEnd, Vec<(usize, f64, f64)>>,
    /// Per track: the places of its switches, ascending.
    junction_at: Vec<Vec<f64>>,
    /// Per track: whether its start and its end are buffer stops (no switch there).
    buffer_stops: Vec<(bool, bool)>,
    /// Every map sensor's index (below [`MAX_SENSORS`]).
    all_sensors: Range<usize>,
    /// The sensors of the global search's first pass: the PNI RM3100s, whose noise is a
    /// fraction of the KMX62s' (all sensors where fewer than four are PNI).
    coarse_sensors: Range<usize>,
    /// The best residual, smoothed over a few updates, and the lowest level it has had
    /// (relaxing upward slowly): well above it, the filter may be lost.
    r_fast: Option<f64>,
    r_good: f64,
    /// The best particle's residual over the PNI sensors alone ([`Filter::coarse_sensors`]),
    /// smoothed like `r_fast`: what `status.plausible` compares with the decoys. The KMX62s'
    /// noise (25 times the PNIs') fills the residual over all sensors wherever the map holds
    /// a single run, so the true place of a map surveyed once scored 0.35-0.47 of the
    /// decoys (median per run) against the railway's 0.25 from runs in both directions.
    r_plausible: Option<f64>,
    /// The same window's residual over the PNI sensors at random places of the network (the
    /// median of `search.decoys`), smoothed like `r_fast`: what a place that is not the
    /// train's scores.
    r_decoy: Option<f64>,
    /// Updates since the decoys were last scored.
    updates_since_decoy: u32,
    sensors: usize,
    /// Whether the network gives the rails' heights (and so the gradient).
    has_heights: bool,
    /// Whether the IMU bias was last measured standing, gradient and all.
    bias_holds_grade: bool,
    /// Per map sensor, the factor between the field's deviations this vehicle measures and
    /// those of the map ([`Filter::learn_gain`]): an array mounted higher or lower than the
    /// survey's, or worn wheels, see the buried objects' fields larger or smaller.
    gain: [f32; MAX_SENSORS],
    /// Per map sensor, the variance of its noise in one bin, µT² (its family's
    /// [`Family::noise_ut`] through the low-pass and the bins).
    noise_var: [f64; MAX_SENSORS],
    /// Per map sensor, the variance of what neither the noise nor the map's spread holds,
    /// µT² ([`Filter::learn_noise`]).
    model_var: [f64; MAX_SENSORS],
    /// The `model_var` that [`Filter::inv_var`] is built with (tile by tile, where the
    /// particles score: [`Filter::refresh_tiles`]).
    built_var: [f64; MAX_SENSORS],
    /// The table's generation: it moves on when `built_var` does.
    generation: u32,
    /// Per track, per tile of [`TILE_CELLS`]: the generation its rows were built for.
    tile_built: Vec<Vec<u32>>,
    /// Per track, in the map's layout: the variance of a measured bin around the map's
    /// mean but for the model's error, µT² (noise and the map's spread).
    base_var: Vec<Vec<f32>>,
    /// Updates learned since [`Filter::inv_var`] was last built.
    updates_since_build: u32,
    /// Per track, per tile of [`TILE_CELLS`], per cell: for each sensor 1 / the variance of
    /// a measured bin around the map's mean, 1/µT² (noise, the map's spread and the model's
    /// error), then for each its logarithm (twice the map's layout). A tile is allocated
    /// when a particle first scores on it (empty until then): on a network of hundreds of
    /// kilometres the table would be twice the map's size, for the few hundred metres the
    /// particles see.
    inv_var: Vec<Vec<Vec<f32>>>,
    /// The index of the map's signatures the global search asks on a large network
    /// (`search.index_above_m`), built at the first search: a run with GNSS never needs
    /// it, and on the 314 km region it takes a second and 40 MB.
    index: std::sync::OnceLock<SignatureIndex>,
}

/// The places of the index a search on a large network scores: the true place is among the
/// first few where the field is known; a few dozen cost a few milliseconds.
const PROPOSALS: usize = 24;

/// The share of gravity that the gradient ahead of particle `p`'s vehicle puts into the
/// IMU's forward force beyond what the bias already holds for it, m/s² (0 where the network
/// gives no heights).
fn grade_accel(network: &Network, has_heights: bool, p: &Particle) -> f64 {
    if !has_heights {
        return 0.0;
    }
    STANDARD_GRAVITY_MPS2 * (grade_ahead(network, p) - p.grade_ref)
}

/// The gradient ahead of particle `p`'s vehicle (its orientation's), rise per metre.
fn grade_ahead(network: &Network, p: &Particle) -> f64 {
    p.dir * network.tracks[p.track].grade(p.along_m)
}

/// ln x for a positive, finite, normal `x` (a variance), to within 2·10⁻⁷ of `f32::ln`, in
/// arithmetic alone (no library call) for the table of inverse variances. What made the
/// table cheap was building it only where particles score ([`Filter::refresh_tiles`]):
/// this series alone left the whole-network rebuild about as costly as `logf`'s.
///
/// `x = 2^e · m` with `m` in [√½, √2), and `ln m = 2 atanh t`, `t = (m − 1)/(m + 1)`,
/// |t| ≤ 0.172, by its series to t⁹ (the first term left out is below 10⁻⁹).
fn ln_of_variance(x: f32) -> f32 {
    debug_assert!((f32::MIN_POSITIVE..f32::INFINITY).contains(&x), "{x}");
    const SQRT_HALF_BITS: i32 = 0x3f35_04f3;
    let bits = x.to_bits() as i32;
    let e = (bits - SQRT_HALF_BITS) >> 23;
    let m = f32::from_bits((bits - (e << 23)) as u32);
    let t = (m - 1.0) / (m + 1.0);
    let t2 = t * t;
    let series =
        t * (2.0 + t2 * (2.0 / 3.0 + t2 * (2.0 / 5.0 + t2 * (2.0 / 7.0 + t2 * (2.0 / 9.0)))));
    e as f32 * std::f32::consts::LN_2 + series
}

/// Where a window's bin lies on particle `p`'s track at `speed_mps`, m: behind it by the
/// speed now times `tau_s`, less the IMU's velocity change since (`a_m`), plus the
/// particle's force error (its bias and `grade_mps2`), which acted while it moved
/// (`moving_s2`). [`Filter::placed_rows`] and [`Filter::refresh_tiles`] both place by it.
fn bin_along_m(
    p: &Particle,
    speed_mps: f64,
    grade_mps2: f64,
    tau_s: f64,
    a_m: f64,
    moving_s2: f64,
) -> f64 {
    let back = speed_mps * tau_s - a_m + (p.bias_mps2 + grade_mps2) * moving_s2;
    p.along_m - p.dir * back
}

/// How the particles have moved since an earlier time (a GNSS fix's, used
/// `gnss.fix_delay_s` after it): the window's terms of [`bin_along_m`] for that time, and
/// the IMU's velocity change and time moving since.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
struct Lag {
    tau_s: f64,
    a_m: f64,
    moving_s2: f64,
    du_mps: f64,
    moving_s: f64,
}

impl Lag {
    /// Where `p` was at the lag's time: its track and place.
    fn place(&self, filter: &Filter, p: &Particle) -> (usize, f64) {
        let grade = grade_accel(filter.network, filter.has_heights, p);
        let x = bin_along_m(p, p.speed_mps, grade, self.tau_s, self.a_m, self.moving_s2);
        filter.place_of(p, x)
    }

    /// `p`'s signed speed at the lag's time, m/s.
    fn speed_mps(&self, filter: &Filter, p: &Particle) -> f64 {
        let grade = grade_accel(filter.network, filter.has_heights, p);
        p.speed_mps - self.du_mps + (p.bias_mps2 + grade) * self.moving_s
    }

    /// `p`, placed where it was at the lag's time with the speed it had then, moved on to
    /// now (a particle seeded at a fix).
    fn advance(&self, filter: &Filter, p: &mut Particle) {
        let grade = grade_accel(filter.network, filter.has_heights, p);
        p.speed_mps += self.du_mps - (p.bias_mps2 + grade) * self.moving_s;
        let back = p.speed_mps * self.tau_s - self.a_m + (p.bias_mps2 + grade) * self.moving_s2;
        p.along_m += p.dir * back;
    }
}

fn normal(rng: &mut ChaCha8Rng) -> f64 {
    rng.sample(StandardNormal)
}

impl<'a> Filter<'a> {
    /// A filter of `target` particles on `map`; `bin_noise_gain` is what share of a
    /// sample's noise reaches a bin ([`crate::field::bin_noise_gain`]).
    fn new(
        cfg: TrackerConfig,
        map: &'a Map,
        target: usize,
        seed: u64,
        bin_noise_gain: f64,
    ) -> Self {
        let network = &map.file.network;
        let mut continuations = HashMap::new();
        for j in &network.junctions {
            for p in [j.a, j.b] {
                for dir in [1.0, -1.0] {
                    continuations.insert(
                        (p.0, (p.1 * 1000.0).round() as i64, dir > 0.0),
                        network.continuations(p.0, p.1, dir),
                    );
                }
            }
        }
        let mut junction_at = vec![Vec::new(); network.tracks.len()];
        for j in &network.junctions {
            for p in [j.a, j.b] {
                junction_at[p.0].push(p.1);
            }
        }
        for marks in &mut junction_at {
            marks.sort_by(f64::total_cmp);
        }
        let all_sensors = 0..map.file.sensors.len().min(MAX_SENSORS);
        let pni: Vec<usize> = all_sensors
            .clone()
            .filter(|&k| {
                SensorId::parse(&map.file.sensors[k]).is_some_and(|s| s.family == Family::Pni)
            })
            .collect();
        // A map lists its PNIs first (CONTRACT §8), so they are one range of indices.
        let coarse_sensors = match (pni.first(), pni.last()) {
            (Some(&a), Some(&b)) if pni.len() >= 4 && b + 1 - a == pni.len() => a..b + 1,
            _ => all_sensors.clone(),
        };
        let buffer_stops = (network.tracks.iter().zip(&junction_at))
            .map(|(track, marks)| {
                let near = |at: f64| marks.iter().any(|&m| (m - at).abs() < 1.0);
                (!near(0.0), !near(track.length_m()))
            })
            .collect();
        let mut noise_var = [0.0; MAX_SENSORS];
        let mut model_var = [0.0; MAX_SENSORS];
        for k in all_sensors.clone() {
            let family = SensorId::parse(&map.file.sensors[k]).map_or(Family::Kmx, |s| s.family);
            noise_var[k] = (family.noise_ut() * bin_noise_gain).powi(2);
            let prior = cfg.field.model_prior_ut[usize::from(family == Family::Kmx)];
            model_var[k] = prior * prior;
        }
        let mut filter = Filter {
            cfg,
            map,
            network,
            junction_at,
            buffer_stops,
            all_sensors,
            coarse_sensors,
            particles: Vec::new(),
            target,
            rng: ChaCha8Rng::seed_from_u64(seed),
            continuations,
            r_fast: None,
            r_plausible: None,
            r_good: f64::INFINITY,
            r_decoy: None,
            updates_since_decoy: 0,
            sensors: map.file.sensors.len(),
            has_heights: map
                .file
                .network
                .tracks
                .iter()
                .any(|t| t.heights_m.is_some()),
            bias_holds_grade: false,
            gain: [1.0; MAX_SENSORS],
            noise_var,
            model_var,
            built_var: model_var,
            generation: 0,
            tile_built: Vec::new(),
            base_var: Vec::new(),
            updates_since_build: 0,
            inv_var: Vec::new(),
            index: std::sync::OnceLock::new(),
        };
        filter.base_var = filter.base_variances();
        let n = filter.sensors.max(1);
        filter.tile_built = (filter.base_var.iter())
            .map(|b| vec![0; (b.len() / n).div_ceil(TILE_CELLS)])
            .collect();
        filter.inv_var = (filter.tile_built.iter())
            .map(|tiles| vec![Vec::new(); tiles.len()])
            .collect();
        // Every tile is stale (generation 0): built where the particles first score.
        filter.build_inv_var();
        filter
    }

    /// The index of the map's signatures, built on the first call, on a network of more than
    /// `search.index_above_m` (None on a smaller one).
    fn index(&self) -> Option<&SignatureIndex> {
        let total_m: f64 = self.network.tracks.iter().map(|t| t.length_m()).sum();
        (total_m > self.cfg.search.index_above_m)
            .then(|| (self.index).get_or_init(|| SignatureIndex::new(&self.signatures())))
    }

    /// Per track, the index's signature: the mean of the coarse sensors' map norms over
    /// each metre's cells (NaN where fewer than half are mapped).
    fn signatures(&self) -> Vec<Vec<f32>> {
        let n = self.sensors.max(1);
        let ks = self.coarse_sensors.clone();
        let per_metre = (1.0 / self.map.file.spacing_m).round().max(1.0) as usize;
        (self.map.mean.iter())
            .map(|mean| {
                mean.chunks(n * per_metre)
                    .map(|cells| {
                        let (mut sum, mut count, mut all) = (0.0f32, 0u32, 0u32);
                        for row in cells.chunks_exact(n) {
                            for v in &row[ks.clone()] {
                                all += 1;
                                if v.is_finite() {
                                    sum += v;
                                    count += 1;
                                }
                            }
                        }
                        if count * 2 > all {
                            sum / count as f32
                        } else {
                            f32::NAN
                        }
                    })
                    .collect()
            })
            .collect()
    }

    /// [`Filter::base_var`] from the map's spread (smoothed over `field.spread_smoothing_m`,
    /// and counted `1 + 1/runs` times: a new run differs from the mean of `runs`) and each
    /// sensor's noise.
    fn base_variances(&self) -> Vec<Vec<f32>> {
        let n = self.sensors;
        let half = (self.cfg.field.spread_smoothing_m / self.map.file.spacing_m).round() as usize;
        let mut tables = Vec::with_capacity(self.map.spread.len());
        for (t, spread) in self.map.spread.iter().enumerate() {
            let runs = self.map.file.tracks.get(t).map_or(1, |m| m.runs).max(1) as f64;
            let cells = spread.len() / n.max(1);
            let mut table = vec![0.0f32; spread.len()];
            // Running sums of the finite spreads² along the track.
            let mut sum = vec![0.0f64; cells + 1];
            let mut count = vec![0u32; cells + 1];
            for k in 0..n.min(MAX_SENSORS) {
                for c in 0..cells {
                    let v = f64::from(spread[c * n + k]);
                    let ok = v.is_finite();
                    sum[c + 1] = sum[c] + if ok { v * v } else { 0.0 };
                    count[c + 1] = count[c] + u32::from(ok);
                }
                for c in 0..cells {
                    let (lo, hi) = (c.saturating_sub(half), (c + half + 1).min(cells));
                    let m = count[hi] - count[lo];
                    let map_var = if m > 0 {
                        (sum[hi] - sum[lo]) / f64::from(m) * (1.0 + 1.0 / runs)
                    } else {
                        0.0
                    };
                    table[c * n + k] = (self.noise_var[k] + map_var) as f32;
                }
            }
            tables.push(table);
        }
        tables
    }

    /// [`Filter::inv_var`] from [`Filter::base_var`] and each sensor's model error as it is
    /// now: every tile is stale, and built again where particles score next.
    fn build_inv_var(&mut self) {
        self.built_var = self.model_var;
        self.generation = self.generation.wrapping_add(1);
    }

    /// One tile of [`Filter::inv_var`] built for [`Filter::built_var`].
    fn build_tile(&mut self, track: usize, tile: usize) {
        let n = self.sensors.max(1);
        let model: Vec<f32> = (0..n)
            .map(|k| self.built_var[k.min(MAX_SENSORS - 1)] as f32)
            .collect();
        let base = &self.base_var[track];
        let cells = base.len() / n;
        let (lo, hi) = (tile * TILE_CELLS, ((tile + 1) * TILE_CELLS).min(cells));
        let Some(inv) = self.inv_var[track].get_mut(tile) else {
            return;
        };
        if lo >= hi {
            return;
        }
        inv.resize(2 * (hi - lo) * n, 0.0);
        for (b, i) in base[lo * n..hi * n]
            .chunks_exact(n)
            .zip(inv.chunks_exact_mut(2 * n))
        {
            let (i, log_i) = i.split_at_mut(n);
            for (((b, i), log_i), m) in b.iter().zip(i).zip(log_i).zip(&model) {
                // A noise variance and a spread: positive and finite already.
                let var = (b + m).clamp(f32::MIN_POSITIVE, f32::MAX);
                *i = 1.0 / var;
                *log_i = -ln_of_variance(var);
            }
        }
        self.tile_built[track][tile] = self.generation;
    }

    /// Builds the stale tiles of [`Filter::inv_var`] that window `w` reaches behind any
    /// particle (where [`Filter::placed_rows`] will look): a rebuild of the whole network's
    /// table at each change of a model error took a quarter of the tracker's time on the
    /// 10 km network, for the few hundred metres the particles see.
    fn refresh_tiles(&mut self, w: &Window) {
        let spacing = self.map.file.spacing_m;
        let mut stale: Vec<(usize, usize)> = Vec::new();
        for p in &self.particles {
            let grade = grade_accel(self.network, self.has_heights, p);
            let bins = w.tau_s.iter().zip(&w.a_m).zip(&w.moving_s2);
            for ((tau, a), m2) in bins.take(MAX_WINDOW_BINS) {
                let x = bin_along_m(p, p.speed_mps, grade, *tau, *a, *m2);
                let (track, along) = self.place_of(p, x);
                let cell = (along / spacing).round();
                if cell.is_nan() || cell < 0.0 {
                    continue;
                }
                let tile = cell as usize / TILE_CELLS;
                let old = self.tile_built[track]
                    .get(tile)
                    .is_some_and(|&g| g != self.generation);
                if old && !stale.contains(&(track, tile)) {
                    stale.push((track, tile));
                }
            }
        }
        for (track, tile) in stale {
            self.build_tile(track, tile);
        }
    }

    fn step(&mut self, accel_mps2: f64, dt_s: f64) {
        let sd = self.cfg.motion.accel_noise_mps2 * dt_s.sqrt();
        let sd_bias = self.cfg.motion.bias_walk_mps2 * dt_s.sqrt();
        let mut died = false;
        for k in 0..self.particles.len() {
            let noise = normal(&mut self.rng);
            let walk = normal(&mut self.rng);
            let p = &mut self.particles[k];
            p.bias_mps2 += sd_bias * walk;
            let grade = grade_accel(self.network, self.has_heights, p);
            p.speed_mps = (p.speed_mps + (accel_mps2 - p.bias_mps2 - grade) * dt_s + sd * noise)
                .clamp(
                    -self.cfg.motion.max_speed_mps,
                    self.cfg.motion.max_speed_mps,
                );
            let from = p.along_m;
            let to = from + p.dir * p.speed_mps * dt_s;
            // The direction of motion along the track: orientation times the speed's sign.
            let motion = if to >= from { 1.0 } else { -1.0 };
            let mut moved = *p;
            moved.along_m = to;
            let (lo, hi) = if from < to { (from, to) } else { (to, from) };
            let marks = &self.junction_at[p.track];
            let i = marks.partition_point(|&m| m <= lo);
            let crosses = marks.get(i).is_some_and(|&m| m <= hi);
            let between = if crosses {
                self.network.junctions_between(p.track, from, to)
            } else {
                Vec::new()
            };
            for a in between {
                let key = (p.track, (a * 1000.0).round() as i64, motion > 0.0);
                let options = self.continuations.get(&key).cloned().unwrap_or_default();
                if options.is_empty() {
                    continue;
                }
                let pick = options[self.rng.random_range(0..options.len())];
                if pick.0 != p.track {
                    let rest = (to - a).abs();
                    // The orientation follows the motion: backing, the train enters the
                    // new track facing against its motion there.
                    let dir = if p.speed_mps >= 0.0 { pick.2 } else { -pick.2 };
                    moved = Particle {
                        track: pick.0,
                        along_m: pick.1 + pick.2 * rest,
                        dir,
                        hist: Some(Hist {
                            track: p.track,
                            at_m: a,
                            motion,
                            entered_m: pick.1,
                            entered_motion: pick.2,
                        }),
                        ..*p
                    };
                    break;
                }
            }
            // Past the end of a track with no continuation lies a buffer stop: no train is
            // there, the particle dies (a pile-up at the end would look certain).
            let length = self.network.tracks[moved.track].length_m();
            if moved.along_m < -self.cfg.particles.end_slack_m
                || moved.along_m > length + self.cfg.particles.end_slack_m
            {
                moved.log_w = f64::NEG_INFINITY;
                died = true;
            }
            *p = moved;
        }
        if died {
            self.particles.retain(|p| p.log_w > f64::NEG_INFINITY);
            self.normalise();
        }
    }

    /// Standing still: no particle moves, every speed is 0 (a zero-velocity update).
    fn stand(&mut self) {
        for p in &mut self.particles {
            p.speed_mps = 0.0;
        }
    }

    /// The map cell row at `x` on the particle's track or, behind where it entered, on the
    /// track it came from.
    fn place_of(&self, p: &Particle, x: f64) -> (usize, f64) {
        match p.hist {
            Some(h) if h.entered_motion * (x - h.entered_m) < 0.0 => (
                h.track,
                h.at_m - h.motion * (h.entered_motion * (h.entered_m - x)),
            ),
            _ => (p.track, x),
        }
    }

    /// Whether a place lies beyond a track's end that has no switch (a buffer stop) by
    /// more than `particles.window_end_slack_m`: no train was ever there.
    fn beyond_buffer_stop(&self, (track, along): (usize, f64)) -> bool {
        let (start, end) = self.buffer_stops[track];
        (start && along < -self.cfg.particles.window_end_slack_m)
            || (end
                && along
                    > self.network.tracks[track].length_m() + self.cfg.particles.window_end_slack_m)
    }

    /// The map's row at `x` behind particle `p` and the row of its inverse variances and
    /// their logarithms ([`Filter::inv_var`]).
    fn row(&self, p: &Particle, x: f64) -> Option<(&'a [f32], &[f32])> {
        let (track, along) = self.place_of(p, x);
        let cell = (along / self.map.file.spacing_m).round();
        if cell < 0.0 {
            return None;
        }
        let (cell, n) = (cell as usize, self.sensors);
        let mean = self.map.mean[track].get(cell * n..(cell + 1) * n)?;
        // A tile no particle has scored on yet has no inverse variances: an empty row,
        // which only the residual (that does not weigh) meets.
        let (tile, at) = (cell / TILE_CELLS, cell % TILE_CELLS);
        let inv = (self.inv_var[track].get(tile))
            .and_then(|t| t.get(2 * at * n..2 * (at + 1) * n))
            .unwrap_or(&[]);
        Some((mean, inv))
    }

    /// The fused mean residual of a particle against the window (None without enough data).
    fn residual(&self, p: &Particle, w: &Window, speed_mps: f64) -> Option<f64> {
        self.residual_over(p, w, speed_mps, self.all_sensors.clone())
    }

    /// [`Self::residual`] over some of the sensors (their indices, each below
    /// [`MAX_SENSORS`]).
    fn residual_over(
        &self,
        p: &Particle,
        w: &Window,
        speed_mps: f64,
        sensors: Range<usize>,
    ) -> Option<f64> {
        self.score::<false>(p, w, speed_mps, sensors).map(|s| s.0)
    }

    /// The fused mean residual of a particle and its magnetic log-likelihood: per sensor,
    /// the deviations of the window from the map (after the sensor's window mean, the
    /// offsets and slow drift, is taken out and its gain applied), weighed by the inverse
    /// variances of [`Filter::inv_var`], scored as a multivariate Student-t
    /// (`field.student_nu`) in as many dimensions as the window holds independent values
    /// (`field.correlation_m`); the sensors' sum divided by `field.sensor_redundancy` and by how
    /// many updates see each metre of the window (`field.window_m` / `field.update_m`). The
    /// log-likelihood is left 0 unless `likelihood`.
    fn score<const LIKELIHOOD: bool>(
        &self,
        p: &Particle,
        w: &Window,
        speed_mps: f64,
        sensors: Range<usize>,
    ) -> Option<(f64, f64)> {
        let (rows, used) = self.placed_rows(p, w, speed_mps)?;
        let rows = &rows[..used];
        let ks = sensors.start.min(MAX_SENSORS)..sensors.end.min(MAX_SENSORS);
        let width = ks.len();
        let gain = &self.gain[ks.clone()];
        // Per sensor: Σd, the count, and Σ iv·d², Σ iv·d, Σ iv (the weighted square about
        // the window mean follows from them), Σ ln iv (the variances' own cost).
        let mut sum = [0.0f32; MAX_SENSORS];
        let mut n = [0.0f32; MAX_SENSORS];
        for (r, _, m) in rows {
            let (r, m) = (&r[ks.clone()], &m[ks.clone()]);
            // Branch-free over slices of one length, so that the loop runs on vectors: a
            // missing value adds 0.
            let acc = sum[..width].iter_mut().zip(&mut n[..width]);
            for ((sum, n), ((r, m), g)) in acc.zip(r.iter().zip(m).zip(gain)) {
                let d = m - g * r;
                let ok = d.is_finite();
                *sum += if ok { d } else { 0.0 };
                *n += if ok { 1.0 } else { 0.0 };
            }
        }
        let mut offset = [0.0f32; MAX_SENSORS];
        for k in 0..width {
            if n[k] > 0.0 {
                offset[k] = sum[k] / n[k];
            }
        }
        let mut total = 0.0f64;
        let mut count = 0u64;
        // Per sensor for the likelihood: Σ iv·d² and Σ ln iv (the variances' own cost).
        let mut chi2 = [0.0f32; MAX_SENSORS];
        let mut logs = [0.0f32; MAX_SENSORS];
        let n_all = self.sensors;
        for (r, iv, m) in rows {
            let (r, m) = (&r[ks.clone()], &m[ks.clone()]);
            let mut acc = 0.0f32;
            let mut c = 0u32;
            let values = r.iter().zip(m).zip(gain).zip(&offset[..width]);
            if LIKELIHOOD {
                // Every tile a particle scores on is built first (`refresh_tiles`).
                let (Some(log_iv), Some(iv)) =
                    (iv.get(n_all + ks.start..n_all + ks.end), iv.get(ks.clone()))
                else {
                    continue;
                };
                let sums = chi2[..width].iter_mut().zip(&mut logs[..width]);
                for ((chi2, logs), ((((r, m), g), o), (iv, log_iv))) in
                    sums.zip(values.zip(iv.iter().zip(log_iv)))
                {
                    let d = m - g * r - o;
                    let ok = d.is_finite();
                    let d = if ok { d } else { 0.0 };
                    acc += d.abs();
                    c += u32::from(ok);
                    *chi2 += if ok { iv * d * d } else { 0.0 };
                    *logs += if ok { *log_iv } else { 0.0 };
                }
            } else {
                for (((r, m), g), o) in values {
                    let d = m - g * r - o;
                    let ok = d.is_finite();
                    acc += if ok { d.abs() } else { 0.0 };
                    c += u32::from(ok);
                }
            }
            total += f64::from(acc);
            count += u64::from(c);
        }
        if (count as usize) * 2 < w.tau_s.len() * width {
            return None;
        }
        let mut log_l = 0.0;
        if LIKELIHOOD {
            // The window's independent values (the same for every particle: a window
            // that lost bins off the map is scored as if it had them all, at its mean),
            // and the share of the window that is new.
            let bins = w.tau_s.len() as f64;
            let dims = bins * (w.spacing_m / self.cfg.field.correlation_m).min(1.0);
            let new = (self.cfg.field.update_m / (w.spacing_m * bins)).min(1.0);
            for k in 0..width {
                if n[k] < 2.0 {
                    continue;
                }
                let chi2 = f64::from(chi2[k]);
                let q = chi2 / f64::from(n[k]) * dims;
                // −½ ln|Σ| − (ν + d)/2 · ln(1 + q/ν): a place whose map is uncertain
                // explains any window a little, and pays for it.
                log_l += 0.5 * f64::from(logs[k]) / f64::from(n[k]) * dims
                    - 0.5
                        * (self.cfg.field.student_nu + dims)
                        * (q / self.cfg.field.student_nu).ln_1p();
            }
            log_l *= new / self.cfg.field.sensor_redundancy;
        }
        Some((total / count as f64, log_l))
    }

    /// The window's bins placed behind particle `p` at `speed_mps`, each beside its map row:
    /// (map, measured) per bin, and how many; None when the window leaves the map or reaches
    /// behind a buffer stop.
    #[allow(clippy::type_complexity)]
    fn placed_rows<'w>(
        &'w self,
        p: &Particle,
        w: &'w Window,
        speed_mps: f64,
    ) -> Option<([(&'w [f32], &'w [f32], &'w [f32]); MAX_WINDOW_BINS], usize)> {
        let meas = if p.dir > 0.0 { &w.forward } else { &w.backward };
        // The gradient's change since the bias was measured acts like a bias of its own (a
        // window's 30 m see no change of it worth the name).
        let grade = grade_accel(self.network, self.has_heights, p);
        let mut rows: [(&[f32], &[f32], &[f32]); MAX_WINDOW_BINS] =
            [(&[], &[], &[]); MAX_WINDOW_BINS];
        let mut used = 0;
        let bins = (w.tau_s.iter().zip(&w.a_m).zip(&w.moving_s2).zip(meas)).take(MAX_WINDOW_BINS);
        for (((tau, a), m2), m) in bins {
            let x = bin_along_m(p, speed_mps, grade, *tau, *a, *m2);
            // A window that reaches behind a buffer stop is not the train's: matched on its
            // part on the track alone, it would fit better the fewer bins it had left.
            if self.beyond_buffer_stop(self.place_of(p, x)) {
                return None;
            }
            if let Some((r, iv)) = self.row(p, x) {
                rows[used] = (r, iv, m);
                used += 1;
            }
        }
        if used * 2 < w.tau_s.len() {
            return None;
        }
        Some((rows, used))
    }

    /// Learns each sensor's [`Filter::gain`] and its model error ([`Filter::model_var`])
    /// from the window at the heaviest particle. The gain: the least-squares factor between
    /// the measured and the mapped deviations from their window means, smoothed over
    /// updates (`field.gain_smoothing`) and kept within `field.gain_range`. The model error: how
    /// much the mean square deviation left exceeds what the noise and the map's spread
    /// hold (`field.noise_smoothing`, at least `field.model_floor_ut`). Called only while the
    /// place is sure, so that a wrong place cannot teach it.
    fn learn_noise(&mut self, w: &Window) {
        let Some(best) = self
            .particles
            .iter()
            .max_by(|a, b| a.log_w.total_cmp(&b.log_w))
            .copied()
        else {
            return;
        };
        let Some((rows, used)) = self.placed_rows(&best, w, best.speed_mps) else {
            return;
        };
        let rows = &rows[..used];
        let mut learned = self.gain;
        let mut model = self.model_var;
        for k in 0..self.sensors.min(MAX_SENSORS) {
            let (mut sm, mut sr, mut n) = (0.0f64, 0.0f64, 0u32);
            for (r, _, m) in rows {
                if r[k].is_finite() && m[k].is_finite() {
                    sm += f64::from(m[k]);
                    sr += f64::from(r[k]);
                    n += 1;
                }
            }
            if (n as usize) * 2 < rows.len() || n < 8 {
                continue;
            }
            let (mm, mr) = (sm / f64::from(n), sr / f64::from(n));
            let (mut cross, mut power) = (0.0f64, 0.0f64);
            let (mut square, mut expected) = (0.0f64, 0.0f64);
            let g_now = f64::from(self.gain[k]);
            for (r, iv, m) in rows {
                let Some(iv) = iv.get(k) else { continue };
                if r[k].is_finite() && m[k].is_finite() {
                    let dr = f64::from(r[k]) - mr;
                    let dm = f64::from(m[k]) - mm;
                    cross += dm * dr;
                    power += dr * dr;
                    square += (dm - g_now * dr).powi(2);
                    expected += 1.0 / f64::from(*iv);
                }
            }
            let excess = (square - expected) / f64::from(n) + self.model_var[k];
            // A passing train or a disturbed window moves it by little: each window's word
            // is capped at four times the variance learned so far.
            let target = excess.clamp(
                self.cfg.field.model_floor_ut * self.cfg.field.model_floor_ut,
                4.0 * self.model_var[k],
            );
            model[k] += self.cfg.field.noise_smoothing * (target - model[k]);
            // A window whose map is nearly flat for this sensor says nothing of its gain.
            if power < self.cfg.field.gain_min_power_ut2 * f64::from(n) {
                continue;
            }
            let g =
                (cross / power).clamp(self.cfg.field.gain_range[0], self.cfg.field.gain_range[1]);
            let old = f64::from(self.gain[k]);
            learned[k] = (old + self.cfg.field.gain_smoothing * (g - old)) as f32;
        }
        self.gain = learned;
        self.model_var = model;
        // The table follows once a sensor's model error has moved by a fifth.
        let moved = (0..self.sensors.min(MAX_SENSORS))
            .any(|k| (self.model_var[k] / self.built_var[k] - 1.0).abs() > 0.2);
        self.updates_since_build += 1;
        let moved = moved && self.updates_since_build >= REBUILD_UPDATES;
        if moved {
            self.build_inv_var();
            self.updates_since_build = 0;
        }
    }

    fn magnetic_update(&mut self, w: &Window) {
        self.refresh_tiles(w);
        let scores: Vec<Option<(f64, f64)>> = {
            let this = &*self;
            let work = |ps: &[Particle]| -> Vec<Option<(f64, f64)>> {
                ps.iter()
                    .map(|p| this.score::<true>(p, w, p.speed_mps, this.all_sensors.clone()))
                    .collect()
            };
            let (a, b) = self.particles.split_at(self.particles.len() / 2);
            std::thread::scope(|scope| {
                let h = scope.spawn(|| work(b));
                let mut out = work(a);
                // A worker that panicked is a bug: the panic goes on here, and `track`
                // turns it into an error naming it.
                match h.join() {
                    Ok(rest) => out.extend(rest),
                    Err(panic) => std::panic::resume_unwind(panic),
                }
                out
            })
        };
        let residuals: Vec<Option<f64>> = scores.iter().map(|s| s.map(|s| s.0)).collect();
        // The best-matching particle and its residual.
        let Some((best, best_particle)) = (residuals.iter().zip(&self.particles))
            .filter_map(|(r, p)| r.filter(|r| r.is_finite()).map(|r| (r, *p)))
            .min_by(|a, b| a.0.total_cmp(&b.0))
        else {
            return;
        };
        let fast = self.r_fast.map_or(best, |r| 0.7 * r + 0.3 * best);
        self.r_fast = Some(fast);
        self.r_good = (self.r_good * 1.002).min(fast);
        let p = &best_particle;
        if let Some(r) = self.residual_over(p, w, p.speed_mps, self.coarse_sensors.clone()) {
            self.r_plausible = Some(self.r_plausible.map_or(r, |o| 0.7 * o + 0.3 * r));
        }
        self.updates_since_decoy += 1;
        if self.r_decoy.is_none() || self.updates_since_decoy >= self.cfg.search.decoy_every {
            if let Some(decoy) = self.decoy_residual(w, &best_particle) {
                // 0.7 per update, as `r_fast`: 0.7^DECOY_EVERY per scoring.
                let keep = 0.7f64.powi(self.cfg.search.decoy_every as i32);
                self.r_decoy = Some(
                    self.r_decoy
                        .map_or(decoy, |r| keep * r + (1.0 - keep) * decoy),
                );
                self.updates_since_decoy = 0;
            }
        }
        // A particle whose window leaves the map scores as the worst one that did not.
        let worst = scores
            .iter()
            .flatten()
            .map(|s| s.1)
            .fold(f64::INFINITY, f64::min);
        for (p, s) in self.particles.iter_mut().zip(&scores) {
            p.log_w += s.map_or(worst, |s| s.1);
        }
        self.normalise();
    }

    /// The median residual of the window over the PNI sensors at `search.decoys` random
    /// places, in the orientation and at the speed of the best particle.
    fn decoy_residual(&mut self, w: &Window, best: &Particle) -> Option<f64> {
        let total_m: f64 = self.network.tracks.iter().map(|t| t.length_m()).sum();
        let mut decoys = Vec::with_capacity(self.cfg.search.decoys);
        for _ in 0..self.cfg.search.decoys * 2 {
            let mut x = self.rng.random_range(0.0..total_m.max(1.0));
            let mut track = 0;
            while track + 1 < self.network.tracks.len() && x > self.network.tracks[track].length_m()
            {
                x -= self.network.tracks[track].length_m();
                track += 1;
            }
            let p = Particle {
                track,
                along_m: x,
                hist: None,
                ..*best
            };
            if let Some(r) = self.residual_over(&p, w, p.speed_mps, self.coarse_sensors.clone()) {
                decoys.push(r);
            }
            if decoys.len() == self.cfg.search.decoys {
                break;
            }
        }
        if decoys.len() < self.cfg.search.decoys / 4 {
            return None;
        }
        decoys.sort_by(f64::total_cmp);
        Some(decoys[decoys.len() / 2])
    }

    /// Whether the field matches the best place much better than it matches places that
    /// are not the train's: the smoothed best residual over the PNI sensors is below
    /// `status.plausible` times the decoys' (a place already `held`:
    /// `status.plausible_held`). A recording that does not belong to the map never passes it.
    fn plausible(&self, held: bool) -> bool {
        let share = if held {
            self.cfg.status.plausible_held
        } else {
            self.cfg.status.plausible
        };
        match (self.r_plausible, self.r_decoy) {
            (Some(r), Some(d)) => r < share * d,
            _ => false,
        }
    }

    /// Whether the best match has become much worse than the filter's good level: lost.
    fn doubtful(&self) -> bool {
        self.r_fast.is_some_and(|r| r > 1.6 * self.r_good)
    }

    /// The distance from `plane` to the nearest particle, m (infinite without particles).
    /// The distance of a fix from the nearest particle, each where it was at the fix's time.
    fn nearest_m(&self, plane: [f64; 2], lag: &Lag) -> f64 {
        self.particles
            .iter()
            .map(|p| {
                let (track, along) = lag.place(self, p);
                let q = self.network.tracks[track].point(along);
                (q[0] - plane[0]).hypot(q[1] - plane[1])
            })
            .fold(f64::INFINITY, f64::min)
    }

    /// A fix at `plane` (and the receiver's speed), `since_s` after the last fix used: the
    /// position's log-likelihood tempered by `since_s` / `gnss.correlation_s`, so that a
    /// receiver's errors, which last tens of seconds, count once per correlation time and
    /// not once per fix.
    /// Each particle is judged where it was, and at the speed it had, at the fix's time
    /// (`lag` before now).
    fn gnss_update(&mut self, plane: [f64; 2], speed: Option<f64>, since_s: f64, lag: &Lag) {
        let weight = (since_s / self.cfg.gnss.correlation_s).clamp(0.0, 1.0);
        let var_m2 = self.cfg.gnss.sigma_m * self.cfg.gnss.sigma_m;
        let var_speed = self.cfg.gnss.speed_sigma_mps * self.cfg.gnss.speed_sigma_mps;
        let terms: Vec<f64> = (self.particles.iter())
            .map(|p| {
                let (track, along) = lag.place(self, p);
                let q = self.network.tracks[track].point(along);
                let d2 = (q[0] - plane[0]).powi(2) + (q[1] - plane[1]).powi(2);
                let mut term = weight * (0.5 * d2 / var_m2).min(12.5);
                if let Some(v) = speed {
                    let dv = lag.speed_mps(self, p).abs() - v;
                    term += (0.5 * dv * dv / var_speed).min(12.5);
                }
                term
            })
            .collect();
        for (p, term) in self.particles.iter_mut().zip(terms) {
            p.log_w -= term;
        }
        self.normalise();
    }

    fn normalise(&mut self) {
        let max = self
            .particles
            .iter()
            .map(|p| p.log_w)
            .fold(f64::NEG_INFINITY, f64::max);
        if !max.is_finite() {
            return;
        }
        let sum: f64 = self.particles.iter().map(|p| (p.log_w - max).exp()).sum();
        let shift = max + sum.ln();
        for p in &mut self.particles {
            p.log_w -= shift;
        }
    }

    fn ess(&self) -> f64 {
        let s2: f64 = self.particles.iter().map(|p| (2.0 * p.log_w).exp()).sum();
        1.0 / s2.max(1e-300)
    }

    /// Resampling per hypothesis (track, direction).
    fn resample(&mut self) {
        let mut groups: HashMap<(usize, bool), Vec<usize>> = HashMap::new();
        for (i, p) in self.particles.iter().enumerate() {
            groups.entry((p.track, p.dir > 0.0)).or_default().push(i);
        }
        let mut keys: Vec<_> = groups.keys().copied().collect();
        keys.sort_unstable();
        let weight_of = |members: &Vec<usize>| {
            members
                .iter()
                .map(|&i| self.particles[i].log_w.exp())
                .sum::<f64>()
        };
        // One hypothesis left: a third of the particles hold it as well.
        let top = groups.values().map(weight_of).fold(0.0, f64::max);
        let target = if top > 0.999 {
            self.target / 3
        } else {
            self.target
        };
        let mut out = Vec::with_capacity(self.target * 2);
        for key in keys {
            let members = &groups[&key];
            let weight: f64 = members.iter().map(|&i| self.particles[i].log_w.exp()).sum();
            if weight < self.cfg.particles.alive {
                continue;
            }
            let n = ((weight * target as f64).round() as usize)
                .max((self.cfg.particles.min_share * self.target as f64) as usize)
                .max(1);
            // Systematic resampling within the group.
            let step = weight / n as f64;
            let mut u = self.rng.random_range(0.0..step);
            let mut c = 0.0;
            let mut k = 0;
            for &i in members {
                c += self.particles[i].log_w.exp();
                while u < c && k < n {
                    let mut p = self.particles[i];
                    p.log_w = step.ln();
                    p.along_m += 0.05 * normal(&mut self.rng);
                    p.speed_mps += 0.03 * normal(&mut self.rng);
                    out.push(p);
                    u += step;
                    k += 1;
                }
            }
        }
        if !out.is_empty() {
            self.particles = out;
            self.normalise();
        }
    }

    /// The posterior: per track probability, and on the best track (its main direction) the
    /// mean along, its σ, the mean speed and how much weight lies at that place.
    fn estimate(&self) -> Estimate {
        let tracks = self.network.tracks.len();
        let mut prob = vec![0.0; tracks];
        for p in &self.particles {
            prob[p.track] += p.log_w.exp();
        }
        let best = (0..tracks)
            .max_by(|&a, &b| prob[a].total_cmp(&prob[b]))
            .unwrap_or(0);
        // The weighted median of the best track's particles, and the cluster around it: a
        // few far particles (a global search's) move neither the place nor its σ, unless
        // they weigh more than 5 %.
        let mut on: Vec<(f64, f64, f64, f64)> = self
            .particles
            .iter()
            .filter(|p| p.track == best)
            .map(|p| (p.along_m, p.log_w.exp(), p.speed_mps, p.dir))
            .collect();
        on.sort_by(|a, b| a.0.total_cmp(&b.0));
        let total: f64 = on.iter().map(|x| x.1).sum();
        let mut acc = 0.0;
        let median = on
            .iter()
            .find(|x| {
                acc += x.1;
                acc >= total / 2.0
            })
            .map_or(0.0, |x| x.0);
        let moments = |within: f64| {
            let (mut w, mut s, mut v, mut d) = (0.0, 0.0, 0.0, 0.0);
            for x in on.iter().filter(|x| (x.0 - median).abs() <= within) {
                w += x.1;
                s += x.1 * x.0;
                v += x.1 * x.2;
                d += x.1 * x.3;
            }
            let mean = s / w.max(1e-300);
            let var = on
                .iter()
                .filter(|x| (x.0 - median).abs() <= within)
                .map(|x| x.1 * (x.0 - mean).powi(2))
                .sum::<f64>()
                / w.max(1e-300);
            (w, mean, var, v / w.max(1e-300), d)
        };
        let (w_near, mean, var_near, v, d) = moments(self.cfg.status.cluster_m);
        let var = if w_near >= 0.95 * total {
            var_near
        } else {
            moments(f64::INFINITY).2
        };
        // σ: the particles' spread and, beside it, how far the map itself may lie from the
        // true places there (its placement σ, measured from how its survey runs disagree,
        // [`super::map::placement_sigma_m`]): decimetres in a tunnel the survey crossed on
        // its IMU, where the spread alone was short of the error; no constant floor.
        let placement = self.map.file.tracks[best].placement_sigma_at(mean);
        let sigma = (var + placement * placement).sqrt();
        let dir = if d >= 0.0 { 1.0 } else { -1.0 };
        // The weight at the place, whichever track holds it: just past a switch the
        // particles on the straight track and on the branch lie side by side until the two
        // part, and the filter knows where the train is before it knows which track. A
        // parallel track (`particles.same_place_m` or more away) or one that crosses on a bridge
        // (no route between them) is another place.
        let here = self.network.tracks[best].point(mean);
        let place_probability = self
            .particles
            .iter()
            .filter(|p| {
                if p.track == best {
                    return true;
                }
                let q = self.network.tracks[p.track].point(p.along_m);
                crate::network::dist(q, here) <= self.cfg.particles.same_place_m
                    && self
                        .network
                        .route_distance_m((best, mean), (p.track, p.along_m))
                        <= self.cfg.particles.branch_route_m
            })
            .map(|p| p.log_w.exp())
            .sum();
        Estimate {
            prob,
            best,
            along_m: mean,
            sigma_m: sigma,
            speed_mps: v,
            dir,
            place_probability,
        }
    }

    /// The weighted RMS distance of every particle from `here` (a point of the plane), m.
    fn spread_about(&self, here: [f64; 2]) -> f64 {
        let (mut w, mut s) = (0.0, 0.0);
        for p in &self.particles {
            let q = self.network.tracks[p.track].point(p.along_m);
            let wp = p.log_w.exp();
            w += wp;
            s += wp * ((q[0] - here[0]).powi(2) + (q[1] - here[1]).powi(2));
        }
        if w > 0.0 {
            (s / w).sqrt()
        } else {
            0.0
        }
    }

    /// The IMU's forward force error the particles hold (their weighted mean of bias and
    /// gradient terms), m/s²; 0 without particles.
    fn force_error_mps2(&self) -> f64 {
        let (mut e, mut w) = (0.0, 0.0);
        for p in &self.particles {
            let wp = p.log_w.exp();
            e += wp * (p.bias_mps2 + grade_accel(self.network, self.has_heights, p));
            w += wp;
        }
        if w > 0.0 {
            e / w
        } else {
            0.0
        }
    }

    /// What the gradient adds to the IMU's forward force beyond what its bias holds, where
    /// the particles are (their weighted mean of [`grade_accel`]), m/s².
    fn grade_force_mps2(&self) -> f64 {
        if !self.has_heights {
            return 0.0;
        }
        let (mut w, mut g) = (0.0, 0.0);
        for p in &self.particles {
            let wp = p.log_w.exp();
            w += wp;
            g += wp * grade_accel(self.network, true, p);
        }
        if w > 0.0 {
            g / w
        } else {
            0.0
        }
    }

    /// The particles' mean speed: its magnitude the weighted mean of theirs, its sign that
    /// of their weighted mean (a cold start holds both orientations of every candidate, whose
    /// signed speeds cancel).
    fn mean_speed(&self) -> f64 {
        let (signed, magnitude) = self.particles.iter().fold((0.0, 0.0), |acc, p| {
            let w = p.log_w.exp();
            (acc.0 + w * p.speed_mps, acc.1 + w * p.speed_mps.abs())
        });
        magnitude * if signed < 0.0 { -1.0 } else { 1.0 }
    }

    /// The weighted mean and standard deviation of the particles' speed magnitudes, m/s.
    fn speed_spread(&self) -> Option<(f64, f64)> {
        if self.particles.is_empty() {
            return None;
        }
        let (w, m) = self.particles.iter().fold((0.0, 0.0), |acc, p| {
            let w = p.log_w.exp();
            (acc.0 + w, acc.1 + w * p.speed_mps.abs())
        });
        let m = m / w.max(1e-300);
        let var = self
            .particles
            .iter()
            .map(|p| p.log_w.exp() * (p.speed_mps.abs() - m).powi(2))
            .sum::<f64>()
            / w.max(1e-300);
        Some((m, var.sqrt()))
    }

    /// Whether nearly all the weight (95 %) has speeds of one sign.
    fn speed_sign_clear(&self) -> bool {
        let forward: f64 = self
            .particles
            .iter()
            .filter(|p| p.speed_mps >= 0.0)
            .map(|p| p.log_w.exp())
            .sum();
        !(0.05..=0.95).contains(&forward)
    }

    /// The global search: the best candidates over every track, direction of motion,
    /// position (`search.step_m`) and speed (`search.min_speed_mps` to
    /// `motion.max_speed_mps`, 5 % steps), `count` of them, in both orientations and both signs of
    /// speed (driving, or backing: the array's lateral structure tells the orientation, the
    /// IMU the sign). Each band of speeds gets a window of `field.window_m` (and at least
    /// `search.window_s`) at its own speed, so that a slow train is matched over as many
    /// metres as a fast one.
    fn search(
        &self,
        bins: &Bins,
        mirror: &[Option<usize>],
        count: usize,
        speeds_mps: (f64, f64),
    ) -> Vec<Particle> {
        if let Some(index) = self.index() {
            return self.search_indexed(index, bins, mirror, count, speeds_mps);
        }
        let mut bands: Vec<(Window, Window, Vec<f64>)> = Vec::new();
        let highest = speeds_mps
            .1
            .clamp(self.cfg.search.min_speed_mps, self.cfg.motion.max_speed_mps);
        let mut v = speeds_mps.0.clamp(self.cfg.search.min_speed_mps, highest);
        while v <= highest {
            // A band of speeds within a factor 1.5, matched on the window of its middle.
            let mut speeds = Vec::new();
            let top = v * 1.5;
            while v < top && v <= highest {
                speeds.push(v);
                v *= 1.05;
            }
            let middle = speeds[speeds.len() / 2];
            let length_m = self
                .cfg
                .field
                .window_m
                .max(middle * self.cfg.search.window_s);
            if let Some(w) = window(bins, middle, length_m, self.sensors, mirror) {
                // A thinner window: every other bin.
                let thin = Window {
                    forward: w.forward.iter().step_by(2).cloned().collect(),
                    backward: w.backward.iter().step_by(2).cloned().collect(),
                    tau_s: w.tau_s.iter().step_by(2).copied().collect(),
                    a_m: w.a_m.iter().step_by(2).copied().collect(),
                    moving_s2: w.moving_s2.iter().step_by(2).copied().collect(),
                    spacing_m: 2.0 * w.spacing_m,
                };
                bands.push((thin, w, speeds));
            }
        }
        let mut jobs = Vec::new();
        for (t, track) in self.network.tracks.iter().enumerate() {
            let mut x = 0.0;
            while x <= track.length_m() {
                for dir in [1.0, -1.0] {
                    jobs.push((t, x, dir));
                }
                x += self.cfg.search.step_m;
            }
        }
        let candidate = |track, along_m, dir, speed_mps| Particle {
            track,
            along_m,
            dir,
            speed_mps,
            bias_mps2: 0.0,
            grade_ref: 0.0,
            log_w: 0.0,
            hist: None,
        };
        let run = |jobs: &[(usize, f64, f64)]| -> Vec<(f64, Particle, usize)> {
            let mut out = Vec::with_capacity(jobs.len());
            for &(track, x, dir) in jobs {
                let mut best = (f64::INFINITY, 0.0, 0);
                for (band, (w, _, speeds)) in bands.iter().enumerate() {
                    // Driving (speed along the orientation) and backing.
                    for v in speeds.iter().flat_map(|&v| [v, -v]) {
                        let p = candidate(track, x, dir, v);
                        if let Some(r) = self.residual_over(&p, w, v, self.coarse_sensors.clone()) {
                            if r < best.0 {
                                best = (r, v, band);
                            }
                        }
                    }
                }
                if best.0.is_finite() {
                    out.push((best.0, candidate(track, x, dir, best.1), best.2));
                }
            }
            out
        };
        let (a, b) = jobs.split_at(jobs.len() / 2);
        let mut all = std::thread::scope(|scope| {
            let h = scope.spawn(|| run(b));
            let mut out = run(a);
            match h.join() {
                Ok(rest) => out.extend(rest),
                Err(panic) => std::panic::resume_unwind(panic),
            }
            out
        });
        all.sort_by(|x, y| x.0.total_cmp(&y.0));
        // Refined with every sensor: twice as many as are kept.
        all.truncate(2 * count);
        // The best candidates refined on their band's whole window: the speed between the
        // grid's 5 % steps (1 % apart) and the place between its points (0.5 m apart). A candidate 2.5 %
        // off in speed drifts 5 m from the train in 200 m, while the particles around it,
        // all as wrong, agree with each other.
        let mut refined = all
            .into_iter()
            .map(|(_, p, band)| {
                let w = &bands[band].1;
                let mut best = (f64::INFINITY, p);
                for k in -3..=3 {
                    for dx in [-1.0, -0.5, 0.0, 0.5, 1.0] {
                        let mut q = p;
                        q.speed_mps = p.speed_mps * (1.0 + 0.01 * f64::from(k));
                        q.along_m = p.along_m + dx;
                        if let Some(r) = self.residual(&q, w, q.speed_mps) {
                            if r < best.0 {
                                best = (r, q);
                            }
                        }
                    }
                }
                best
            })
            .filter(|c| c.0.is_finite())
            .collect::<Vec<_>>();
        refined.sort_by(|x, y| x.0.total_cmp(&y.0));
        refined.truncate(count);
        refined.into_iter().map(|c| c.1).collect()
    }

    /// [`Filter::search`] on a large network: at the [`PROPOSALS`] places the index
    /// proposes (±10 m, both orientations, ±5 % of the proposed speed) instead of every
    /// metre, then refined as there.
    fn search_indexed(
        &self,
        index: &SignatureIndex,
        bins: &Bins,
        mirror: &[Option<usize>],
        count: usize,
        speeds_mps: (f64, f64),
    ) -> Vec<Particle> {
        let ks = self.coarse_sensors.clone();
        let times: Vec<f64> = bins.iter().map(|b| b.t_s).collect();
        let u: Vec<f64> = bins.iter().map(|b| b.u_mps).collect();
        let values: Vec<f32> = (bins.iter())
            .map(|b| {
                let finite: Vec<f32> = (b.norm.get(ks.clone()).unwrap_or(&[]).iter())
                    .copied()
                    .filter(|v| v.is_finite())
                    .collect();
                if finite.len() * 2 > ks.len() {
                    finite.iter().sum::<f32>() / finite.len() as f32
                } else {
                    f32::NAN
                }
            })
            .collect();
        let highest = speeds_mps
            .1
            .clamp(self.cfg.search.min_speed_mps, self.cfg.motion.max_speed_mps);
        let mut speeds = Vec::new();
        let mut v = speeds_mps.0.clamp(self.cfg.search.min_speed_mps, highest);
        while v <= highest {
            speeds.push(v);
            v *= 1.025;
        }
        let proposals = index.propose(&times, &values, &u, &speeds, PROPOSALS, 3);
        let length_of = |v: f64| self.cfg.field.window_m.max(v * self.cfg.search.window_s);
        let candidate = |track, along_m, dir, speed_mps| Particle {
            track,
            along_m,
            dir,
            speed_mps,
            bias_mps2: 0.0,
            grade_ref: 0.0,
            log_w: 0.0,
            hist: None,
        };
        let mut scored: Vec<(f64, Particle, f64)> = Vec::new();
        for p in &proposals {
            let length_m = self.network.tracks[p.track].length_m();
            for k in -2..=2 {
                let v = p.speed_mps * (1.0 + 0.025 * f64::from(k));
                let Some(w) = window(bins, v, length_of(v), self.sensors, mirror) else {
                    continue;
                };
                let thin = Window {
                    forward: w.forward.iter().step_by(2).cloned().collect(),
                    backward: w.backward.iter().step_by(2).cloned().collect(),
                    tau_s: w.tau_s.iter().step_by(2).copied().collect(),
                    a_m: w.a_m.iter().step_by(2).copied().collect(),
                    moving_s2: w.moving_s2.iter().step_by(2).copied().collect(),
                    spacing_m: 2.0 * w.spacing_m,
                };
                let mut x = (p.along_m - 10.0).max(0.0);
                while x <= (p.along_m + 10.0).min(length_m) {
                    // Moving `motion` along the track: facing along it and driving, or
                    // facing against it and backing.
                    for dir in [1.0, -1.0] {
                        let signed = v * p.motion * dir;
                        let q = candidate(p.track, x, dir, signed);
                        if let Some(r) = self.residual_over(&q, &thin, signed, ks.clone()) {
                            scored.push((r, q, v));
                        }
                    }
                    x += self.cfg.search.step_m;
                }
            }
        }
        scored.sort_by(|x, y| x.0.total_cmp(&y.0));
        // Refined: four per proposal at most (their neighbours in place and speed are
        // what the refinement looks at anyway).
        scored.truncate((2 * count).min(4 * PROPOSALS));
        let mut refined = scored
            .into_iter()
            .filter_map(|(_, p, v)| {
                let w = window(bins, v, length_of(v), self.sensors, mirror)?;
                let mut best = (f64::INFINITY, p);
                for k in -3..=3 {
                    for dx in [-1.0, -0.5, 0.0, 0.5, 1.0] {
                        let mut q = p;
                        q.speed_mps = p.speed_mps * (1.0 + 0.01 * f64::from(k));
                        q.along_m = p.along_m + dx;
                        if let Some(r) = self.residual(&q, &w, q.speed_mps) {
                            if r < best.0 {
                                best = (r, q);
                            }
                        }
                    }
                }
                best.0.is_finite().then_some(best)
            })
            .collect::<Vec<_>>();
        refined.sort_by(|x, y| x.0.total_cmp(&y.0));
        refined.truncate(count);
        refined.into_iter().map(|c| c.1).collect()
    }

    /// Replaces the least likely particles with `fresh` ones (spread ±0.5 m, ±2 %), which
    /// together weigh `search.injected`.
    fn inject(&mut self, fresh: &[Particle], share: f64) {
        if fresh.is_empty() {
            return;
        }
        let n = ((self.particles.len().max(self.target) as f64) * share) as usize;
        self.particles.sort_by(|a, b| b.log_w.total_cmp(&a.log_w));
        self.particles
            .truncate(self.particles.len().saturating_sub(n));
        // Together they weigh 1 %: they take over only where the others match worse.
        let each = (self.cfg.search.injected / n.max(1) as f64).ln();
        for i in 0..n {
            let mut p = fresh[i % fresh.len()];
            p.along_m += 0.5 * normal(&mut self.rng);
            p.speed_mps *= 1.0 + 0.02 * normal(&mut self.rng);
            p.bias_mps2 = self.cfg.motion.bias_sigma_mps2 * normal(&mut self.rng);
            p.grade_ref = self.fresh_grade_ref(&p);
            p.log_w = each;
            self.particles.push(p);
        }
        self.normalise();
    }

    /// Particles around the places of a fix on every track within 20 m, both directions of
    /// motion, both orientations.
    fn start_at_fix(&mut self, plane: [f64; 2], speed: f64, lag: &Lag) {
        let fresh = self.seeds_at_fix(plane, speed, self.target, lag);
        if fresh.is_empty() {
            return;
        }
        self.particles = fresh;
        self.normalise();
    }

    /// `count` particles at a fix: on every track within 20 m of it, both orientations and
    /// signs of speed, at the receiver's speed, each moved on from the fix's time to now
    /// (`lag`).
    fn seeds_at_fix(
        &mut self,
        plane: [f64; 2],
        speed: f64,
        count: usize,
        lag: &Lag,
    ) -> Vec<Particle> {
        let mut places = Vec::new();
        for (t, track) in self.network.tracks.iter().enumerate() {
            let q = track.project(plane);
            if q.distance_m < 20.0 {
                places.push((t, q.along_m));
            }
        }
        let mut out = Vec::with_capacity(count);
        if places.is_empty() {
            return out;
        }
        for i in 0..count {
            let (t, a) = places[i % places.len()];
            let variant = (i / places.len()) % 4;
            let dir = if variant % 2 == 0 { 1.0 } else { -1.0 };
            let sign = if variant < 2 { 1.0 } else { -1.0 };
            let mut p = Particle {
                track: t,
                along_m: a + 2.0 * normal(&mut self.rng),
                dir,
                speed_mps: sign * (speed + 0.3 * normal(&mut self.rng)).max(0.0),
                bias_mps2: self.cfg.motion.bias_sigma_mps2 * normal(&mut self.rng),
                grade_ref: 0.0,
                log_w: 0.0,
                hist: None,
            };
            p.grade_ref = self.fresh_grade_ref(&p);
            lag.advance(self, &mut p);
            out.push(p);
        }
        out
    }

    /// A new particle's [`Particle::grade_ref`]: where the bias was measured standing
    /// before the filter knew the place, the gradient at the particle's own place (a start
    /// lies near the stop); else none.
    fn fresh_grade_ref(&self, p: &Particle) -> f64 {
        if self.bias_holds_grade {
            grade_ahead(self.network, p)
        } else {
            0.0
        }
    }

    /// A standstill measured the IMU's bias with the gradient where each particle stands.
    fn bias_measured_standing(&mut self) {
        self.bias_holds_grade = true;
        for p in &mut self.particles {
            p.grade_ref = grade_ahead(self.network, p);
        }
    }
}

/// What the tracker is given, in time order: the measurements of a recording or of a
/// running array, already calibrated and filtered ([`Frontend`] makes them of raw samples).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Input {
    /// A map sensor's calibrated field norm, low-passed ([`super::field`]), µT, at the time
    /// of the sample at the filter's centre; `sensor` is its index in the map's sensors.
    Norm {
        /// The map sensor's index.
        sensor: usize,
        /// The norm, µT.
        norm_ut: f64,
    },
    /// The IMU's forward specific force, m/s².
    Accel {
        /// Along the array's forward axis, m/s².
        forward_mps2: f64,
    },
    /// A GNSS fix given to the filter (one withheld is not given at all).
    Fix {
        /// The fix's place.
        at: LatLon,
    },
    /// A GNSS speed given to the filter, m/s (a magnitude).
    Speed {
        /// Speed over ground, m/s.
        speed_mps: f64,
    },
}

/// How a [`Tracker`] is set up: what the caller chooses and what its array is.
#[derive(Debug, Clone, Copy)]
pub struct TrackerSetup {
    /// Particles.
    pub particles: usize,
    /// Seed of the filter's random numbers.
    pub seed: u64,
    /// Whether an IMU sends (its forward force drives the motion model).
    pub has_imu: bool,
    /// No row before this time, ns. The bins (50 ms) and rows (0.1 s) start at the first
    /// input, aligned to whole multiples of their length, so that whoever feeds the tracker
    /// (a recording read from its start, or an array as it sends) gets the same rows.
    pub from_ns: u64,
    /// No row at or after this time, ns (`u64::MAX` on a running array).
    pub to_ns: u64,
    /// The model's settings ([`TrackerConfig::default`] unless a file gives others).
    pub config: TrackerConfig,
}

/// What a [`Tracker`] counted over its run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrackerCounts {
    /// The mean over the bins of the median sensor's field norm, µT (None without bins).
    pub mean_field_ut: Option<f64>,
    /// Instants with a magnetic sample.
    pub samples: u64,
    /// Global searches run.
    pub searches: usize,
    /// GNSS fixes the filter used.
    pub used_fixes: usize,
    /// GNSS fixes not used because they lie farther than `gnss.off_network_m` from every
    /// track.
    pub off_network_fixes: usize,
    /// Seconds in which the field was too strong to be used (`field.strong_field_ut`).
    pub strong_field_s: f64,
    /// GNSS fixes that came later than `gnss.fix_delay_s` after their time (and so were
    /// used later than that): none from a finished recording.
    pub late_fixes: usize,
    /// The global searches' wall time, mean and longest, ms (None without a search).
    pub search_ms: Option<(f64, f64)>,
    /// The time the index of the map's signatures took to build before the first search,
    /// ms (None: not built, on a small network or without a search).
    pub index_ms: Option<f64>,
    /// The distance travelled from the first row to the first that held a place, m:
    /// from that row's speed back by the IMU's velocity changes (without an IMU, its speed
    /// over the time). The rows' own speeds before it are a search's guesses. None before
    /// a lock.
    pub first_lock_m: Option<f64>,
}

/// The tracker with no input or output of its own: it takes [`Input`]s in time order
/// ([`Tracker::push`]) and gives the rows of `track.csv` (CONTRACT §8) as soon as their time
/// has passed, every [`ROW_NS`]. The same inputs, setup and map give the same rows, whether
/// they come from a finished recording (`msas-analyze track`) or from an array as it
/// records.
pub struct Tracker<'m> {
    cfg: TrackerConfig,
    network: &'m Network,
    filter: Filter<'m>,
    n_particles: usize,
    n: usize,
    mirror: Vec<Option<usize>>,
    has_imu: bool,
    to_ns: u64,
    bins: Bins,
    stillness: Stillness,
    standing: bool,
    last_moving_gnss_s: Option<f64>,
    /// When the train last left a stop: time, the IMU's integrated force then, metres since.
    left_stop: Option<(f64, f64, f64)>,
    ever_locked: bool,
    /// Whether the last row held a place (with its grace of doubt, `status.unsure_m`).
    was_sure: bool,
    unsure_rows: usize,
    /// The distance travelled since the place was last sure, m.
    unsure_m: f64,
    plausible_run_m: f64,
    /// Global searches in a row whose best match lay where the filter holds the train, and
    /// the odometry at the first of them (`status.agree_searches`).
    agreeing: Option<(f64, usize)>,
    /// Those searches confirm the place the filter holds (`status.agree_m`).
    agreed: bool,
    off_network_fixes: usize,
    used_fixes: usize,
    cur_sum: Vec<f64>,
    cur_n: Vec<u32>,
    bin_start: u64,
    /// The integrated IMU specific force, m/s.
    u: f64,
    /// Σ u·dt and the time over the rows before the first lock, s: what the distance to it
    /// is told back from.
    u_dt: (f64, f64),
    /// See [`TrackerCounts::first_lock_m`].
    first_lock_m: Option<f64>,
    /// The same, the gradient's share taken out.
    u_level: f64,
    moving_s: f64,
    accel_sum: (f64, u32),
    accel_sq: f64,
    last_accel: f64,
    bias: f64,
    /// GNSS fixes in a row far from every particle.
    far_fixes: u32,
    /// The last row was sure of its place to within `field.gain_sigma_m`: the sensors' gains
    /// may be learned there.
    place_sure: bool,
    /// (t, gnss speed, u) at the last GNSS speed.
    bias_ref: Option<(f64, f64, f64)>,
    odometry: f64,
    last_update_odo: f64,
    last_search_s: f64,
    searches: usize,
    last_gnss_used_s: f64,
    /// Fixes (time, s; place) and GNSS speeds (time, s; m/s) taken and not used yet: each
    /// is used `gnss.fix_delay_s` after its time.
    fixes: VecDeque<(f64, [f64; 2])>,
    speeds: VecDeque<(f64, f64)>,
    /// Fixes that came after the bin they were due in had closed.
    late_fixes: usize,
    /// The global searches' wall time, total and longest, s.
    search_s: (f64, f64),
    /// The time the index of the map's signatures took to build, s (None: not built).
    index_s: Option<f64>,
    field_sum_ut: f64,
    field_bins: u64,
    /// The median sensor's field norm, averaged over the last 10 s, µT.
    field_level_ut: Option<f64>,
    /// Bins in which the field was too strong to use (`field.strong_field_ut`).
    strong_field_bins: u64,
    last_fix_seed_s: f64,
    next_row_ns: u64,
    samples: u64,
    last_sample_ns: u64,
    from_ns: u64,
    /// Whether an input came yet (the bins and rows start at the first).
    started: bool,
}

impl std::fmt::Debug for Tracker<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Tracker")
            .field("particles", &self.filter.particles.len())
            .field("bin_start_ns", &self.bin_start)
            .field("standing", &self.standing)
            .field("ever_locked", &self.ever_locked)
            .field("searches", &self.searches)
            .finish_non_exhaustive()
    }
}

impl<'m> Tracker<'m> {
    /// A tracker on `map` for an array whose samples come every `sample_period_ns` at
    /// `sync_hz` (the recording's array configuration).
    pub fn new(map: &'m Map, array: &ArrayConfig, setup: TrackerSetup) -> Result<Self> {
        let per_bin = BIN_NS / (FIELD_DECIMATION as u64 * array.sample_period_ns().max(1));
        let noise_gain = crate::field::bin_noise_gain(
            f64::from(array.sync_hz),
            FIELD_DECIMATION,
            per_bin as usize,
        )?;
        let n = map.file.sensors.len();
        let from_ns = setup.from_ns;
        setup.config.check()?;
        Ok(Tracker {
            cfg: setup.config,
            network: &map.file.network,
            filter: Filter::new(setup.config, map, setup.particles, setup.seed, noise_gain),
            n_particles: setup.particles,
            n,
            mirror: map.mirror()?,
            has_imu: setup.has_imu,
            to_ns: setup.to_ns,
            bins: Bins::new(),
            stillness: Stillness::new(setup.config, setup.has_imu),
            standing: false,
            last_moving_gnss_s: None,
            left_stop: None,
            ever_locked: false,
            was_sure: false,
            unsure_rows: usize::MAX / 2,
            unsure_m: f64::INFINITY,
            plausible_run_m: 0.0,
            agreeing: None,
            agreed: false,
            off_network_fixes: 0,
            used_fixes: 0,
            cur_sum: vec![0.0; n],
            cur_n: vec![0; n],
            bin_start: from_ns - from_ns % BIN_NS,
            u: 0.0,
            u_level: 0.0,
            moving_s: 0.0,
            u_dt: (0.0, 0.0),
            first_lock_m: None,
            accel_sum: (0.0, 0),
            accel_sq: 0.0,
            last_accel: 0.0,
            bias: 0.0,
            far_fixes: 0,
            place_sure: false,
            bias_ref: None,
            odometry: 0.0,
            last_update_odo: f64::NEG_INFINITY,
            last_search_s: f64::NEG_INFINITY,
            searches: 0,
            last_gnss_used_s: f64::NEG_INFINITY,
            fixes: VecDeque::new(),
            speeds: VecDeque::new(),
            late_fixes: 0,
            search_s: (0.0, 0.0),
            index_s: None,
            field_sum_ut: 0.0,
            field_bins: 0,
            field_level_ut: None,
            strong_field_bins: 0,
            last_fix_seed_s: f64::NEG_INFINITY,
            next_row_ns: from_ns.div_ceil(ROW_NS) * ROW_NS,
            samples: 0,
            last_sample_ns: 0,
            from_ns,
            started: false,
        })
    }

    /// Takes one input at `t_ns`; `emit` gets every row whose time has passed, in time
    /// order. Magnetic and IMU inputs come in time order; a fix or a GNSS speed may come up
    /// to `gnss.fix_delay_s` after its time (a receiver's sentences follow the samples of
    /// their second) and gives the same rows wherever it comes within that delay, since it
    /// is used that long after its time.
    pub fn push(&mut self, t_ns: u64, input: Input, emit: &mut dyn FnMut(Row)) {
        let gnss = matches!(input, Input::Fix { .. } | Input::Speed { .. });
        // The bins and rows start at the first sample: a fix, which may come after the
        // samples of its second or before them, does not start them.
        if !self.started && !gnss {
            self.started = true;
            let t0_ns = t_ns.max(self.from_ns);
            self.bin_start = t0_ns - t0_ns % BIN_NS;
            self.next_row_ns = t0_ns.div_ceil(ROW_NS) * ROW_NS;
        }
        // Close the bins before this input.
        while self.started && t_ns >= self.bin_start + BIN_NS {
            self.close_bin(emit);
        }
        let t_s = t_ns as f64 / 1e9;
        // Kept in time order (two of one time in the order they came).
        let at = |times: &mut dyn Iterator<Item = f64>| times.filter(|&q| q <= t_s).count();
        match input {
            Input::Fix { at: place } => {
                let due_s = t_s + self.cfg.gnss.fix_delay_s;
                if self.started && due_s < self.bin_start as f64 / 1e9 {
                    self.late_fixes += 1;
                }
                let i = at(&mut self.fixes.iter().map(|f| f.0));
                self.fixes.insert(i, (t_s, self.network.to_plane(place)));
            }
            Input::Speed { speed_mps } => {
                let i = at(&mut self.speeds.iter().map(|f| f.0));
                self.speeds.insert(i, (t_s, speed_mps));
            }
            Input::Accel { forward_mps2 } => {
                self.accel_sum.0 += forward_mps2;
                self.accel_sum.1 += 1;
                self.accel_sq += forward_mps2 * forward_mps2;
            }
            Input::Norm { sensor, norm_ut } => {
                // A sensor outside the map's is the caller's mistake: it weighs nothing.
                if sensor < self.n {
                    self.cur_sum[sensor] += norm_ut;
                    self.cur_n[sensor] += 1;
                }
                if t_ns != self.last_sample_ns {
                    self.samples += 1;
                    self.last_sample_ns = t_ns;
                }
            }
        }
    }

    /// How the particles moved from `t_s` to the start of the bin being closed, where
    /// they stand until its motion step: the terms [`bin_along_m`] places by, summed over
    /// the bins the particles have passed since (those before the newest).
    /// Whether a global search's best candidate `c` lies where the filter's estimate `e`
    /// holds the train: within `status.agree_within_m` in the plane, moving the same way
    /// along its track within 10 % of the speed.
    fn agrees(&self, e: &Estimate, c: &Particle) -> bool {
        let (Some(held), Some(found)) = (
            self.network.tracks.get(e.best),
            self.network.tracks.get(c.track),
        ) else {
            return false;
        };
        let (a, b) = (held.point(e.along_m), found.point(c.along_m));
        let apart_m = (a[0] - b[0]).hypot(a[1] - b[1]);
        let (v_held, v_found) = (e.dir * e.speed_mps, c.dir * c.speed_mps);
        apart_m <= self.cfg.status.agree_within_m
            && v_held.abs() > 0.5
            && v_held.signum() == v_found.signum()
            && (v_found.abs() - v_held.abs()).abs() <= 0.1 * v_held.abs()
    }

    fn lag_since(&self, t_s: f64) -> Lag {
        let now_s = self.bin_start as f64 / 1e9;
        let mut lag = Lag {
            tau_s: (now_s - t_s).max(0.0),
            ..Lag::default()
        };
        let mut passed = self.bins.iter().rev().skip(1);
        let Some(newest) = passed.next() else {
            return lag;
        };
        // Each bin's IMU terms hold from its mid time back to the previous bin's.
        let mut later_s = now_s;
        for b in std::iter::once(newest).chain(passed) {
            let from_s = b.t_s.max(t_s);
            let dt = later_s - from_s;
            if dt <= 0.0 {
                break;
            }
            lag.du_mps = newest.u_mps - b.u_mps;
            lag.moving_s = newest.moving_s - b.moving_s;
            lag.a_m += lag.du_mps * dt;
            lag.moving_s2 += lag.moving_s * dt;
            later_s = from_s;
        }
        lag
    }

    /// What the tracker counted so far.
    pub fn counts(&self) -> TrackerCounts {
        TrackerCounts {
            mean_field_ut: (self.field_bins > 0)
                .then(|| self.field_sum_ut / self.field_bins as f64),
            samples: self.samples,
            searches: self.searches,
            used_fixes: self.used_fixes,
            off_network_fixes: self.off_network_fixes,
            strong_field_s: self.strong_field_bins as f64 * BIN_NS as f64 / 1e9,
            late_fixes: self.late_fixes,
            search_ms: (self.searches > 0).then(|| {
                (
                    1e3 * self.search_s.0 / self.searches as f64,
                    1e3 * self.search_s.1,
                )
            }),
            index_ms: self.index_s.map(|s| 1e3 * s),
            first_lock_m: self.first_lock_m,
        }
    }

    /// Closes the 50 ms bin that starts at `bin_start`: the motion, GNSS and magnetic
    /// updates it is due, then the rows up to its end.
    fn close_bin(&mut self, emit: &mut dyn FnMut(Row)) {
        let t_s = (self.bin_start + BIN_NS / 2) as f64 / 1e9;
        let dt_s = BIN_NS as f64 / 1e9;
        let a = if self.accel_sum.1 > 0 {
            self.accel_sum.0 / f64::from(self.accel_sum.1)
        } else {
            self.last_accel
        };
        let accel_n = self.accel_sum.1;
        self.last_accel = a;
        self.accel_sum = (0.0, 0);
        let a = if self.has_imu { a - self.bias } else { 0.0 };
        self.u += a * dt_s;
        // The same less the gradient's share where the particles are: what the GNSS
        // speed measures the bias against.
        self.u_level += (a - self.filter.grade_force_mps2()) * dt_s;
        if !self.standing {
            self.moving_s += dt_s;
        }
        let norm: Vec<f32> = (0..self.n)
            .map(|k| {
                if self.cur_n[k] > 0 {
                    (self.cur_sum[k] / f64::from(self.cur_n[k])) as f32
                } else {
                    f32::NAN
                }
            })
            .collect();
        self.cur_sum.iter_mut().for_each(|x| *x = 0.0);
        self.cur_n.iter_mut().for_each(|x| *x = 0);
        let mut finite: Vec<f32> = norm.iter().copied().filter(|v| v.is_finite()).collect();
        if !finite.is_empty() {
            let mid = finite.len() / 2;
            let (_, median, _) = finite.select_nth_unstable_by(mid, f32::total_cmp);
            self.field_sum_ut += f64::from(*median);
            self.field_bins += 1;
            let keep = 1.0 - BIN_NS as f64 / 10e9;
            self.field_level_ut = Some(self.field_level_ut.map_or(f64::from(*median), |l| {
                keep * l + (1.0 - keep) * f64::from(*median)
            }));
        }
        self.stillness.push(
            &norm,
            accel_n,
            a + self.bias,
            std::mem::take(&mut self.accel_sq),
        );
        self.bins.push_back(Bin {
            t_s,
            u_mps: self.u,
            moving_s: self.moving_s,
            norm,
        });
        if self.bins.len() > MAX_BINS {
            self.bins.pop_front();
        }
        // The fixes and speeds due in this bin: those `gnss.fix_delay_s` old by its end
        // (the last of each used, as when one bin held several).
        let end_s = (self.bin_start + BIN_NS) as f64 / 1e9;
        let delay_s = self.cfg.gnss.fix_delay_s;
        let mut due_fix = None;
        while self.fixes.front().is_some_and(|f| f.0 + delay_s < end_s) {
            due_fix = self.fixes.pop_front();
        }
        let mut due_speed = None;
        while let Some(&(st, v)) = self.speeds.front().filter(|f| f.0 + delay_s < end_s) {
            self.speeds.pop_front();
            if v > self.cfg.standstill.gnss_mps {
                self.last_moving_gnss_s = Some(st);
            }
            due_speed = Some((st, v));
        }
        // Standstill: the train stands from the time the IMU and the field have been
        // still for a second until either moves; while it stands no particle moves and
        // the IMU's bias (with the grade's share of gravity) is what it reads.
        let was_standing = self.standing;
        let gnss_moving = self
            .last_moving_gnss_s
            .is_some_and(|s| t_s - s < self.cfg.standstill.gnss_veto_s);
        self.standing = self.stillness.standing(self.standing) && !gnss_moving;
        if was_standing && !self.standing {
            self.left_stop = Some((t_s, self.u, 0.0));
        }
        if let Some((t0, u0, travelled)) = &mut self.left_stop {
            *travelled += (self.u - *u0).abs() * dt_s;
            if t_s - *t0 > self.cfg.search.after_stop_s {
                self.left_stop = None;
            }
        }
        if self.standing {
            if let Some(raw) = self.stillness.mean_accel() {
                self.bias = raw;
            }
            if !was_standing {
                rebase_at_stop(
                    &mut self.bins,
                    self.filter.force_error_mps2(),
                    self.moving_s,
                );
                for p in &mut self.filter.particles {
                    p.bias_mps2 =
                        self.cfg.motion.still_bias_sigma_mps2 * normal(&mut self.filter.rng);
                }
                self.filter.bias_measured_standing();
            }
            self.bias_ref = None;
        }
        // Whether the field is the Earth's, and so of use.
        let usable = self
            .field_level_ut
            .is_none_or(|l| l <= self.cfg.field.strong_field_ut);
        // GNSS first (it belongs to this time), then the motion.
        if let Some((ft, plane)) = due_fix {
            let speed = due_speed
                .filter(|(st, _)| (st - ft).abs() < 0.6)
                .map(|s| s.1);
            // The particles stand at the start of this bin; the fix is older.
            let lag = self.lag_since(ft);
            if self.network.nearest_track_m(plane) > self.cfg.gnss.off_network_m {
                // A fix far from every track says nothing of where on the network the
                // train is (another line, a receiver's fault): not used, counted.
                self.off_network_fixes += 1;
            } else {
                // No particle near the fixes (a start, or the train has left the tracks
                // the particles are on, as a car turning onto the other lane): start
                // from them.
                if self.filter.nearest_m(plane, &lag) > self.cfg.gnss.restart_m {
                    self.far_fixes += 1;
                } else {
                    self.far_fixes = 0;
                }
                // A field that confirms the particles' place outvotes a receiver that
                // disagrees with it (multipath near a portal can put three fixes in a
                // row 10 m off): only a place the field does not confirm restarts.
                let restart =
                    self.far_fixes >= self.cfg.gnss.restart_fixes && !self.filter.plausible(true);
                let used = if self.filter.particles.is_empty() || restart {
                    self.filter.start_at_fix(plane, speed.unwrap_or(0.0), &lag);
                    self.far_fixes = 0;
                    true
                } else if self.far_fixes == 0 {
                    // The field no longer matches the place and the receiver is near: the
                    // train may be on a track beside the particles' that no switch joins
                    // (a car turning into the other lane, 3.5 m off, explained within the
                    // receiver's error by a reversal on its own lane). Candidates at the
                    // fix on every track there let the field decide.
                    if self.filter.doubtful()
                        && !self.filter.plausible(true)
                        && ft - self.last_fix_seed_s >= self.cfg.gnss.fix_seed_every_s
                    {
                        let fresh = self.filter.seeds_at_fix(
                            plane,
                            speed.unwrap_or(0.0),
                            self.n_particles / 4,
                            &lag,
                        );
                        self.filter.inject(&fresh, 0.3);
                        self.last_fix_seed_s = ft;
                    }
                    self.filter
                        .gnss_update(plane, speed, ft - self.last_gnss_used_s, &lag);
                    true
                } else {
                    // A far fix: held back until the next ones, or the field, tell
                    // whether the receiver or the filter is astray.
                    false
                };
                if used {
                    self.last_gnss_used_s = ft;
                    self.used_fixes += 1;
                    // Where no magnetic update follows (a field too strong to use), the
                    // fixes alone would leave the weight on a few particles and their σ
                    // at centimetres. (Where the field is used, its updates resample: a
                    // resampling here too took the candidates seeded at a fix on a lane
                    // beside the particles' before the field could confirm them.)
                    if !usable && self.filter.ess() < self.filter.particles.len() as f64 / 2.0 {
                        self.filter.resample();
                    }
                }
            }
        }
        if let Some((st, v)) = due_speed {
            // The IMU's velocity change at the speed's time.
            let u_level = self.u_level - self.lag_since(st).du_mps;
            // The GNSS speed is a magnitude: signed as the filter's, and only where the
            // sign is clear, or not at all.
            let v_filter = self.filter.mean_speed();
            // Both orientations still alive with opposite speeds: the sign is not clear.
            let v_filter = if self.filter.speed_sign_clear() {
                v_filter
            } else {
                0.0
            };
            let signed = (!self.filter.particles.is_empty() && v > 1.0 && v_filter.abs() > 1.0)
                .then(|| v.copysign(v_filter));
            match (signed, self.bias_ref) {
                (None, _) => self.bias_ref = None,
                // The IMU's bias: its velocity change against the GNSS's over ≥ 10 s.
                (Some(v), Some((t0, v0, u0))) => {
                    if st - t0 >= 10.0 && self.has_imu {
                        let err = ((u_level - u0) - (v - v0)) / (st - t0);
                        self.bias += 0.5 * err;
                        self.bias_ref = Some((st, v, u_level));
                    }
                }
                (Some(v), None) => self.bias_ref = Some((st, v, u_level)),
            }
        }
        // The filter's speed after this step (a guess of 15 m/s before it has particles).
        let mut v_now = 15.0;
        if self.standing {
            self.filter.stand();
            v_now = 0.0;
        } else if !self.filter.particles.is_empty() {
            self.filter.step(a, dt_s);
            v_now = self.filter.mean_speed();
            self.odometry += v_now.abs() * dt_s;
        }
        // The magnetic update, where the field is the Earth's.
        let due = self.odometry - self.last_update_odo >= self.cfg.field.update_m;
        if !usable {
            // Nothing the field said before still holds the place.
            self.strong_field_bins += 1;
            self.filter.r_fast = None;
            self.filter.r_plausible = None;
        }

        let moving = !self.standing && (self.filter.particles.is_empty() || v_now.abs() > 0.5);
        if usable && self.bins.len() >= 20 && moving && (due || self.filter.particles.is_empty()) {
            // At least MIN_WINDOW_S of bins: above 50 m/s a window of `field.window_m`
            // holds fewer than the ten that make a window, and a filter whose particles
            // ran that fast (a wrong start) would never be compared with the field again.
            let length_m = self.cfg.field.window_m.max(v_now.abs() * MIN_WINDOW_S);
            if let Some(w) = window(&self.bins, v_now, length_m, self.n, &self.mirror) {
                if !self.filter.particles.is_empty() {
                    self.filter.magnetic_update(&w);
                    if self.place_sure {
                        self.filter.learn_noise(&w);
                    }
                    self.last_update_odo = self.odometry;
                    if self.filter.ess() < self.filter.particles.len() as f64 / 2.0 {
                        self.filter.resample();
                    }
                }
                let (place_probability, sigma) = if self.filter.particles.is_empty() {
                    (0.0, f64::INFINITY)
                } else {
                    let e = self.filter.estimate();
                    (e.place_probability, e.sigma_m)
                };
                let recent_gnss = t_s - self.last_gnss_used_s < 5.0;
                // A place held on the last row whose field still matches far better
                // than elsewhere is disturbed, not lost: a search there only injects
                // candidates that cost the held place its weight for an update.
                let doubt =
                    self.filter.doubtful() && !(self.was_sure && self.filter.plausible(true));
                let settled = place_probability > 0.95
                    && sigma < 5.0
                    && !doubt
                    && (recent_gnss || self.filter.plausible(self.ever_locked));
                // Leaving a stop, the IMU bounds the speed (a train does not leave a
                // stop at 50 m/s) and a window needs metres travelled since.
                let since_stop = self
                    .left_stop
                    .map(|(_, u0, travelled)| ((self.u - u0).abs(), travelled));
                let ready = since_stop.is_none_or(|(_, m)| m >= self.cfg.search.after_stop_m);
                if !settled
                    && !recent_gnss
                    && ready
                    && t_s - self.last_search_s >= 2.0
                    && self.bins.back().map_or(0.0, |b| b.t_s)
                        - self.bins.front().map_or(0.0, |b| b.t_s)
                        > 1.5
                {
                    // The speeds to try: those the IMU allows after a stop, and those the
                    // particles agree on when they do (a search while tracking looks for
                    // the place, not the speed).
                    let (mut lo, mut hi) =
                        (self.cfg.search.min_speed_mps, self.cfg.motion.max_speed_mps);
                    if let Some((dv, _)) = since_stop {
                        hi = dv + self.cfg.search.stop_speed_slack_mps;
                    }
                    // Particles whose place the field does not confirm know no speed
                    // either: searched at theirs alone, a wrong start keeps itself.
                    if let Some((m, sd)) = self.filter.speed_spread() {
                        if sd < 1.0 && self.filter.plausible(true) {
                            lo = lo.max(0.7 * m - 1.0);
                            hi = hi.min(1.3 * m + 1.0);
                        }
                    }
                    if self.index_s.is_none() {
                        let started = std::time::Instant::now();
                        if self.filter.index().is_some() {
                            self.index_s = Some(started.elapsed().as_secs_f64());
                        }
                    }
                    let held_before =
                        (!self.filter.particles.is_empty()).then(|| self.filter.estimate());
                    let started = std::time::Instant::now();
                    let fresh = self.filter.search(
                        &self.bins,
                        &self.mirror,
                        self.n_particles / 4,
                        (lo, hi),
                    );
                    // Whether the network's best match is where the filter holds the train,
                    // search after search as it moves on.
                    let agrees = match (&held_before, fresh.first()) {
                        (Some(e), Some(c)) => self.agrees(e, c),
                        _ => false,
                    };
                    self.agreeing = agrees.then(|| {
                        let (from, n) = self.agreeing.unwrap_or((self.odometry, 0));
                        (from, n + 1)
                    });
                    let window_m =
                        (self.cfg.field.window_m).max(v_now.abs() * self.cfg.search.window_s);
                    // Over a window's travel at least, the first search's window and the
                    // last's share no bin.
                    self.agreed = self.agreeing.is_some_and(|(from, n)| {
                        n >= self.cfg.status.agree_searches
                            && self.odometry - from >= self.cfg.status.agree_m.max(window_m)
                    });
                    let took_s = started.elapsed().as_secs_f64();
                    self.search_s = (self.search_s.0 + took_s, self.search_s.1.max(took_s));
                    self.searches += 1;
                    self.last_search_s = t_s;
                    if self.filter.particles.is_empty() {
                        self.filter.particles = fresh
                            .iter()
                            .cycle()
                            .take(self.n_particles)
                            .copied()
                            .collect();
                        for k in 0..self.filter.particles.len() {
                            let mut p = self.filter.particles[k];
                            p.along_m += 0.5 * normal(&mut self.filter.rng);
                            p.speed_mps *= 1.0 + 0.02 * normal(&mut self.filter.rng);
                            p.bias_mps2 =
                                self.cfg.motion.bias_sigma_mps2 * normal(&mut self.filter.rng);
                            p.grade_ref = self.filter.fresh_grade_ref(&p);
                            self.filter.particles[k] = p;
                        }
                        self.filter.normalise();
                    } else {
                        self.filter.inject(&fresh, 0.3);
                    }
                    self.last_update_odo = self.odometry;
                }
            }
        }
        self.bin_start += BIN_NS;
        // Rows.
        while self.next_row_ns < self.bin_start && self.next_row_ns < self.to_ns {
            if !self.filter.particles.is_empty() {
                let Estimate {
                    prob,
                    best,
                    along_m: along,
                    sigma_m: sigma,
                    speed_mps: speed,
                    dir,
                    place_probability,
                } = self.filter.estimate();
                // The filter stands at the end of the bin: back to the row's time.
                let t_row = self.next_row_ns as f64 / 1e9;
                let along = along - dir * speed * (self.bin_start as f64 / 1e9 - t_row);
                let at = self.network.to_geodetic((best, along));
                let gnss_used = t_row - self.last_gnss_used_s < 1.5;
                // With a GNSS fix in the last seconds the place is known; then the field
                // must match it.
                let gnss_recent = t_row - self.last_gnss_used_s < self.cfg.gnss.trusted_s;
                // A place still held through a moment of doubt keeps the looser test: one
                // row whose weight dipped below `status.locked` does not make the place new.
                let held = self.ever_locked && self.was_sure;
                // A new place is taken on the field's word only once it has matched for
                // `status.plausible_run_m`: a chance match elsewhere fails within metres.
                let plausible = self.filter.plausible(held);
                self.plausible_run_m = if plausible {
                    self.plausible_run_m + speed.abs() * ROW_NS as f64 / 1e9
                } else {
                    0.0
                };
                // Or once the global searches have found it the network's best match over
                // windows that share no bin (`status.agree_searches`).
                let matched = (plausible
                    && (held || self.plausible_run_m >= self.cfg.status.plausible_run_m))
                    || (self.agreed && self.filter.plausible(true));
                // Where the field is not used, the fixes alone hold the place, but not
                // the track where another line runs beside it within their error: a
                // double track's lines lie 4 m apart, an ordinary receiver's fixes err
                // by 2-3 m for minutes on end.
                let gnss_holds = gnss_recent
                    && (usable
                        || !self.network.other_track_beside(
                            (best, along),
                            3.0 * self.cfg.gnss.sigma_m,
                            self.cfg.particles.branch_route_m,
                        ));
                let sure_now = place_probability >= self.cfg.status.locked
                    && sigma < self.cfg.status.locked_sigma_m
                    && (gnss_holds || matched);
                // A held place is let go after a second of doubt, not at one doubtful
                // update; it is held again at once.
                self.unsure_rows = if sure_now { 0 } else { self.unsure_rows + 1 };
                self.unsure_m = if sure_now {
                    0.0
                } else {
                    self.unsure_m + speed.abs() * ROW_NS as f64 / 1e9
                };
                let sure = sure_now
                    || (self.ever_locked
                        && (self.unsure_rows <= self.cfg.status.unsure_rows
                            || self.unsure_m < self.cfg.status.unsure_m)
                        && place_probability >= self.cfg.status.named
                        && sigma < self.cfg.status.locked_sigma_m);
                let status = match (sure, self.standing) {
                    (true, true) => Status::Standstill,
                    (true, false) => Status::Tracking,
                    (false, _) if self.ever_locked => Status::Lost,
                    (false, _) => Status::Searching,
                };
                if !self.ever_locked {
                    // The speed at each earlier row is this speed less the IMU's velocity
                    // change since: v(t) = v − (u_now − u(t)), integrated over the rows.
                    let (u_sum, span_s) = self.u_dt;
                    if sure {
                        self.first_lock_m = Some((speed * span_s - self.u * span_s + u_sum).abs());
                    } else {
                        let row_s = ROW_NS as f64 / 1e9;
                        self.u_dt = (u_sum + self.u * row_s, span_s + row_s);
                    }
                }
                if self.was_sure && !sure {
                    // A place let go is confirmed anew.
                    self.agreeing = None;
                    self.agreed = false;
                }
                self.ever_locked |= sure;
                self.was_sure = sure;
                self.place_sure = sure_now && sigma < self.cfg.field.gain_sigma_m;
                // Just past a switch the branch and the straight track lie side by
                // side, and whichever the particles favour, the field cannot tell them
                // apart yet: the place is given, the track only once they have parted.
                let motion = if speed.abs() < 0.1 {
                    0.0
                } else {
                    (dir * speed).signum()
                };
                let beside = self.network.beside_branch(
                    (best, along),
                    motion,
                    self.cfg.particles.same_place_m,
                    self.cfg.particles.branch_route_m,
                );
                // A row that holds no place claims only a place, whichever track the
                // train is on: its σ is the spread of every hypothesis about it, those
                // on other tracks and far along the best one included, not the
                // cluster's alone.
                let sigma = if sure {
                    sigma
                } else {
                    sigma.max(
                        self.filter
                            .spread_about(self.network.tracks[best].point(along)),
                    )
                };
                let row = Row {
                    unix_time_s: t_row,
                    track_id: (sure && prob[best] >= self.cfg.status.named && !beside)
                        .then(|| self.network.tracks[best].id.clone()),
                    along_m: along,
                    lat: at.lat,
                    lon: at.lon,
                    speed_mps: speed,
                    sigma_m: sigma,
                    gnss_used,
                    status,
                    probability: prob,
                    best_track: best,
                };
                emit(row);
            }
            self.next_row_ns += ROW_NS;
        }
    }
}

/// A row as the tracker's messages: its log time, ns, its `/msas/localization` and its
/// `/msas/track` (the same in `track.mcap` and served live).
pub fn row_messages(r: &Row) -> (u64, LocationFix, TrackEstimate) {
    let t_ns = (r.unix_time_s * 1e9).round() as u64;
    let timestamp = Timestamp::from_ns(t_ns);
    let var = r.sigma_m * r.sigma_m;
    let fix = LocationFix {
        timestamp,
        frame_id: "msas".to_owned(),
        latitude: r.lat,
        longitude: r.lon,
        altitude: 0.0,
        position_covariance: [var, 0.0, 0.0, 0.0, var, 0.0, 0.0, 0.0, var],
        position_covariance_type: covariance_type::APPROXIMATED,
    };
    let estimate = TrackEstimate {
        timestamp,
        track_id: r.track_id.clone().unwrap_or_default(),
        along_m: r.along_m,
        speed_mps: r.speed_mps,
        sigma_m: r.sigma_m,
        status: r.status.as_str().to_owned(),
    };
    (t_ns, fix, estimate)
}

/// The bins of the last [`MAX_BINS`] × 50 ms, oldest first.
type Bins = std::collections::VecDeque<Bin>;

/// Bins the stillness of the IMU and the field is judged over (0.5 s).
const STILL_BINS: usize = 10;
/// Bins the train must have been still for to be standing (1 s).
const STILL_ENTER_BINS: usize = 20;

/// The window's IMU history made to hold the force error the particles believed until the
/// train stopped (`error_mps2`, their bias and gradient terms), as the stop measures the bias
/// afresh and their hypotheses start again from it.
///
/// A bin's place behind the newest is `v·τ − a + e·m2`: the speed now, the IMU's velocity
/// change since the bin and the particle's force error `e` over the time spent moving since.
/// Before the stop that error was the old bias's and the gradient's since the last stop
/// (on the suite's world 0.06 m/s² where the train stops on a 0.6 % grade), after it the new
/// bias's: a window reaching back over the stop, placed with the new error alone, bent
/// its bins before the stop, and the particles that bent them back were the ones too slow
/// by that much: leaving the stop, every one of them lagged the train by 0.05 m/s more
/// each second. So each older bin's velocity change takes the old error in, and its moving
/// time stops at the stop's, so that the new error acts on what comes after only.
fn rebase_at_stop(bins: &mut Bins, error_mps2: f64, moving_at_stop_s: f64) {
    for b in bins.iter_mut() {
        b.u_mps += error_mps2 * (moving_at_stop_s - b.moving_s);
        b.moving_s = moving_at_stop_s;
    }
}

/// Whether the train stands: the IMU's vibration and the field's change over the last bins.
#[derive(Debug)]
struct Stillness {
    cfg: TrackerConfig,
    imu: bool,
    /// Per bin: samples, sum and sum of squares of the raw forward force.
    accel: std::collections::VecDeque<(u32, f64, f64)>,
    /// Per bin: every sensor's mean norm.
    norms: std::collections::VecDeque<Vec<f32>>,
    /// Consecutive bins judged still.
    still_run: usize,
    /// Sum and count of the raw forward force while standing.
    standing_accel: (f64, u64),
}

impl Stillness {
    fn new(cfg: TrackerConfig, imu: bool) -> Self {
        Stillness {
            cfg,
            imu,
            accel: std::collections::VecDeque::new(),
            norms: std::collections::VecDeque::new(),
            still_run: 0,
            standing_accel: (0.0, 0),
        }
    }

    /// A closed bin: its norms, and its IMU samples (count, mean, sum of squares).
    fn push(&mut self, norm: &[f32], accel_n: u32, accel_mean: f64, accel_sq: f64) {
        self.accel
            .push_back((accel_n, accel_mean * f64::from(accel_n), accel_sq));
        self.norms.push_back(norm.to_vec());
        if self.accel.len() > STILL_BINS {
            self.accel.pop_front();
            self.norms.pop_front();
        }
        if self.still_now() {
            self.still_run += 1;
        } else {
            self.still_run = 0;
        }
    }

    fn still_now(&self) -> bool {
        if self.norms.len() < STILL_BINS {
            return false;
        }
        if self.imu {
            let (n, sum, sq) = self.accel.iter().fold((0u32, 0.0, 0.0), |acc, b| {
                (acc.0 + b.0, acc.1 + b.1, acc.2 + b.2)
            });
            if n < 10 {
                return false;
            }
            let mean = sum / f64::from(n);
            let sd = (sq / f64::from(n) - mean * mean).max(0.0).sqrt();
            // The IMU decides: the field's own change over half a second is no larger
            // than the environment's interference at a walking pace (measured on the
            // simulated railway: 0.13-0.2 µT moving at 6 m/s, 0.08-0.16 standing).
            return sd <= self.cfg.standstill.accel_mps2;
        }
        let sensors = self.norms.back().map_or(0, Vec::len);
        let mut sds: Vec<f64> = (0..sensors)
            .filter_map(|k| {
                let v: Vec<f64> = self
                    .norms
                    .iter()
                    .map(|b| f64::from(b[k]))
                    .filter(|x| x.is_finite())
                    .collect();
                (v.len() >= STILL_BINS / 2).then(|| {
                    let m = v.iter().sum::<f64>() / v.len() as f64;
                    (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / v.len() as f64).sqrt()
                })
            })
            .collect();
        if sds.is_empty() {
            return false;
        }
        sds.sort_by(f64::total_cmp);
        // The quietest quarter of the sensors (the PNI family's noise is 25 times lower).
        sds[sds.len() / 4] < self.cfg.standstill.field_ut
    }

    /// Whether the train stands now, given whether it stood at the last bin.
    fn standing(&mut self, was: bool) -> bool {
        let now = if was {
            self.still_run > 0
        } else {
            self.still_run >= STILL_ENTER_BINS
        };
        if now {
            if let Some(&(n, sum, _)) = self.accel.back() {
                self.standing_accel.0 += sum;
                self.standing_accel.1 += u64::from(n);
            }
        } else {
            self.standing_accel = (0.0, 0);
        }
        now
    }

    /// The mean raw forward force since the train stopped, m/s² (its IMU bias and grade).
    fn mean_accel(&self) -> Option<f64> {
        let (sum, n) = self.standing_accel;
        (self.imu && n >= 20).then(|| sum / n as f64)
    }
}

/// The window of the last `length_m` travelled (at signed speed `v_now`, the IMU's speed
/// changes back in time): at most [`MAX_WINDOW_BINS`] bins, picked evenly over the distance
/// travelled (a stop inside it counts once, not for every bin it lasted), with their time
/// behind the newest and the IMU's distance term.
fn window(
    bins: &Bins,
    v_now: f64,
    length_m: f64,
    sensors: usize,
    mirror: &[Option<usize>],
) -> Option<Window> {
    let newest = bins.back()?;
    let v_now = if v_now.abs() < 0.5 {
        0.5f64.copysign(v_now)
    } else {
        v_now
    };
    let step_m = length_m / MAX_WINDOW_BINS as f64;
    // a_j = ∫ (u_now − u(t)) dt from t_j to now.
    let mut chosen = Vec::new();
    let mut a = 0.0;
    let mut m2 = 0.0;
    let mut prev = newest;
    let mut path_m = 0.0;
    let mut since_pick_m = f64::INFINITY;
    for b in bins.iter().rev() {
        let dt = prev.t_s - b.t_s;
        a += (newest.u_mps - b.u_mps) * dt;
        m2 += (newest.moving_s - b.moving_s) * dt;
        // The speed then, as the IMU tells it against the speed now.
        let v_then = v_now - (newest.u_mps - b.u_mps);
        path_m += v_then.abs() * dt;
        since_pick_m += v_then.abs() * dt;
        prev = b;
        if path_m > length_m {
            break;
        }
        if since_pick_m >= step_m {
            // The filter stands at the end of the newest bin.
            let tau = newest.t_s + BIN_NS as f64 / 2e9 - b.t_s;
            chosen.push((b, tau, a, m2));
            since_pick_m = 0.0;
        }
    }
    if chosen.len() < 10 {
        return None;
    }
    let forward = chosen.iter().map(|c| c.0.norm.clone()).collect();
    let backward = chosen
        .iter()
        .map(|(b, ..)| {
            (0..sensors)
                .map(|k| mirror[k].map_or(f32::NAN, |j| b.norm[j]))
                .collect()
        })
        .collect();
    Some(Window {
        forward,
        backward,
        tau_s: chosen.iter().map(|c| c.1).collect(),
        a_m: chosen.iter().map(|c| c.2).collect(),
        moving_s2: chosen.iter().map(|c| c.3).collect(),
        spacing_m: path_m.min(length_m) / chosen.len() as f64,
    })
}

/// A magnetometer's samples made the tracker's [`Input::Norm`]s: its calibration applied,
/// then the low-pass that takes the traction current out and keeps the bins from aliasing
/// ([`super::field`]), decimated by [`FIELD_DECIMATION`].
#[derive(Debug)]
pub struct FieldFront {
    cal: Vec<Option<SensorCalibration>>,
    field: FieldFilter,
}

impl FieldFront {
    /// For the map's sensors on an array configured as `array`; `calibration` per map
    /// sensor, in the map's order (None: the sensor's readings as they are).
    pub fn new(array: &ArrayConfig, calibration: Vec<Option<SensorCalibration>>) -> Result<Self> {
        Ok(FieldFront {
            field: FieldFilter::new(calibration.len(), array, FIELD_DECIMATION)?,
            cal: calibration,
        })
    }

    /// How much later than its time a norm comes out, ns (the filter's delay).
    pub fn delay_ns(&self) -> u64 {
        self.field.delay_ns()
    }

    /// How long a [`Reorder`] must hold the inputs of a recording read in time order to
    /// give them in time order: the filter's delay and [`REORDER_MARGIN_NS`].
    pub fn hold_ns(&self) -> u64 {
        self.field.delay_ns() + REORDER_MARGIN_NS
    }

    /// Takes map sensor `sensor`'s raw field at `t_ns`, µT; gives a norm and its time when
    /// one is due (every [`FIELD_DECIMATION`]th sample, once the filter is full).
    pub fn push(&mut self, sensor: usize, t_ns: u64, field_ut: [f64; 3]) -> Option<(u64, Input)> {
        let c = self.cal.get(sensor)?;
        let b = c.as_ref().map_or(field_ut, |c| c.apply(field_ut));
        let (centre_ns, norm_ut) = self.field.push(sensor, t_ns, b)?;
        Some((centre_ns, Input::Norm { sensor, norm_ut }))
    }
}

/// How much later than the field filter's delay an input of a recording read in time
/// order may come and still be given in time order, ns: 4 periods of the array's 200 Hz
/// (the recorder gives the samples of one instant together, two periods behind the
/// newest). A row waits this long for the last of its samples, so it is most of an
/// estimate's delay on board.
pub const REORDER_MARGIN_NS: u64 = 20_000_000;

/// Puts items that arrive nearly in time order into time order: an item of time `t_ns` is
/// given once one has arrived at `t_ns + hold_ns` or later (so nothing earlier can come),
/// or at [`Reorder::finish`]. Items of one time keep their order of arrival.
#[derive(Debug)]
pub struct Reorder<T> {
    hold_ns: u64,
    pending: std::collections::BTreeMap<(u64, u64), T>,
    seq: u64,
    newest_ns: u64,
}

impl<T> Reorder<T> {
    /// Holding every item `hold_ns` past its time.
    pub fn new(hold_ns: u64) -> Self {
        Reorder {
            hold_ns,
            pending: Default::default(),
            seq: 0,
            newest_ns: 0,
        }
    }

    /// Takes an item of time `t_ns` that arrived at `arrival_ns`; `out` gets every item now
    /// due, in time order.
    pub fn push(&mut self, arrival_ns: u64, t_ns: u64, item: T, out: &mut impl FnMut(u64, T)) {
        self.newest_ns = self.newest_ns.max(arrival_ns);
        self.pending.insert((t_ns, self.seq), item);
        self.seq += 1;
        while let Some(entry) = self.pending.first_entry() {
            if entry.key().0.saturating_add(self.hold_ns) > self.newest_ns {
                break;
            }
            let ((t, _), item) = entry.remove_entry();
            out(t, item);
        }
    }

    /// Gives every item still held, in time order.
    pub fn finish(&mut self, out: &mut impl FnMut(u64, T)) {
        for ((t, _), item) in std::mem::take(&mut self.pending) {
            out(t, item);
        }
    }
}

/// How many samples of a sensor make one filtered norm for the bins: 40 Hz at the array's
/// 200 Hz, two per 50 ms bin.
const FIELD_DECIMATION: usize = 5;

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use crate::map::{MapFile, MapTrack, CELL_M, FORMAT};
    use crate::network::TrackLine;

    const SENSORS: usize = 4;
    const LENGTH_M: f64 = 400.0;

    /// A fine structure of about 1 µT that decorrelates within a metre or two, different
    /// per sensor (a sum of sines of incommensurate wavelengths).
    fn field(sensor: usize, x: f64) -> f64 {
        let k = sensor as f64;
        0.6 * (x / 1.3 + k).sin()
            + 0.5 * (x / 2.9 + 2.0 * k).sin()
            + 0.4 * (x / 0.7 + 3.0 * k).sin()
    }

    /// One straight track of [`LENGTH_M`], mapped by three runs with a spread of 0.1 µT
    /// (0.5 µT between `spread_from_m` and `spread_to_m`).
    fn map(spread: (f64, f64, f64)) -> Map {
        map_of(LENGTH_M, spread)
    }

    /// [`map`] of a track `length_m` long.
    fn map_of(length_m: f64, spread: (f64, f64, f64)) -> Map {
        map_with(length_m, spread, field)
    }

    /// A value in [-0.5, 0.5) mixed from `z` (splitmix64's finaliser).
    fn unit_hash(mut z: u64) -> f64 {
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        (z >> 11) as f64 / (1u64 << 53) as f64 - 0.5
    }

    /// Beside [`field`], objects of 1-3 µT a few metres deep that every sensor sees alike:
    /// values at random every 5 m, joined smoothly.
    fn rich_field(sensor: usize, x: f64) -> f64 {
        let knot = |i: i64| {
            unit_hash((i as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ 0x5851_F42D_4C95_7F2D) * 4.0
        };
        let i = (x / 5.0).floor();
        let f = x / 5.0 - i;
        let w = 0.5 - 0.5 * (std::f64::consts::PI * f).cos();
        field(sensor, x) + knot(i as i64) * (1.0 - w) + knot(i as i64 + 1) * w
    }

    /// [`map_of`] of the field `f`.
    fn map_with(length_m: f64, spread: (f64, f64, f64), f: fn(usize, f64) -> f64) -> Map {
        let track = TrackLine::new("A".into(), vec![[0.0, 0.0], [length_m, 0.0]]);
        let network = Network::from_tracks([48.0, 11.0], vec![track]);
        let cells = (length_m / CELL_M) as usize + 1;
        let (mut mean, mut spreads) = (Vec::new(), Vec::new());
        for c in 0..cells {
            let x = c as f64 * CELL_M;
            let s = if (spread.1..spread.2).contains(&x) {
                spread.0
            } else {
                0.1
            };
            for k in 0..SENSORS {
                mean.push(f(k, x) as f32);
                spreads.push(s as f32);
            }
        }
        let file = MapFile {
            format: FORMAT.into(),
            spacing_m: CELL_M,
            sensors: (1..=SENSORS).map(|e| format!("e{e:02}/pni")).collect(),
            lateral_m: vec![0.0; SENSORS],
            tracks: vec![MapTrack {
                id: "A".into(),
                length_m,
                cells,
                file: "track-000.f32".into(),
                runs: 3,
                covered: 1.0,
                placement_sigma_m: Vec::new(),
            }],
            runs: Vec::new(),
            calibration: None,
            network,
        };
        Map {
            file,
            mean: vec![mean],
            spread: vec![spreads],
        }
    }

    /// The inputs of a train on [`map`]'s track from `from_m` at 10 m/s for `seconds`, no
    /// IMU: every map sensor's norm at 40 Hz, and a GNSS fix and speed each second before
    /// `gnss_until_s`; with the train's place at each time.
    fn drive(from_m: f64, seconds: f64, gnss_until_s: f64) -> Vec<(u64, Input)> {
        drive_at(from_m, 10.0, seconds, gnss_until_s)
    }

    /// [`drive`] at `speed_mps`.
    fn drive_at(from_m: f64, speed_mps: f64, seconds: f64, gnss_until_s: f64) -> Vec<(u64, Input)> {
        drive_with(from_m, speed_mps, seconds, gnss_until_s, field)
    }

    /// [`drive_at`] through the field `f`.
    fn drive_with(
        from_m: f64,
        speed_mps: f64,
        seconds: f64,
        gnss_until_s: f64,
        f: fn(usize, f64) -> f64,
    ) -> Vec<(u64, Input)> {
        let network = map_of(from_m + speed_mps * seconds + 10.0, (0.1, 0.0, 0.0))
            .file
            .network;
        let start_ns = 1_700_000_000_000_000_000u64;
        let mut inputs = Vec::new();
        for i in 0..(seconds * 40.0) as u64 {
            let t_ns = start_ns + i * 25_000_000;
            let t_s = (t_ns - start_ns) as f64 / 1e9;
            let x = from_m + speed_mps * t_s;
            if i % 40 == 0 && t_s < gnss_until_s {
                let at = network.to_geodetic((0, x));
                inputs.push((t_ns, Input::Fix { at }));
                inputs.push((t_ns, Input::Speed { speed_mps }));
            }
            for k in 0..SENSORS {
                let norm_ut = 48.0 + f(k, x);
                inputs.push((t_ns, Input::Norm { sensor: k, norm_ut }));
            }
        }
        inputs
    }

    fn run_tracker(inputs: &[(u64, Input)], seed: u64) -> Vec<Row> {
        run_configured(inputs, seed, TrackerConfig::default())
    }

    fn run_configured(inputs: &[(u64, Input)], seed: u64, config: TrackerConfig) -> Vec<Row> {
        run_on(&map((0.1, 0.0, 0.0)), inputs, seed, config).0
    }

    /// The rows of a tracker on `map` fed `inputs`, and what it counted.
    fn run_on(
        map: &Map,
        inputs: &[(u64, Input)],
        seed: u64,
        config: TrackerConfig,
    ) -> (Vec<Row>, TrackerCounts) {
        let setup = TrackerSetup {
            particles: 500,
            seed,
            has_imu: false,
            from_ns: inputs[0].0,
            to_ns: u64::MAX,
            config,
        };
        let mut tracker = Tracker::new(map, &ArrayConfig::default(), setup).unwrap();
        let mut rows = Vec::new();
        for &(t_ns, input) in inputs {
            tracker.push(t_ns, input, &mut |row| rows.push(row));
        }
        (rows, tracker.counts())
    }

    #[test]
    fn the_tracker_fed_a_trains_inputs_gives_a_row_every_tenth_of_a_second_and_keeps_the_place_without_gnss(
    ) {
        let inputs = drive(20.0, 30.0, 8.0);
        let rows = run_tracker(&inputs, 1);
        let start_s = inputs[0].0 as f64 / 1e9;
        // From the first row on, one every 0.1 s, in time order, to the last input's bin.
        assert!(rows.len() >= 295, "{} rows", rows.len());
        for pair in rows.windows(2) {
            assert!((pair[1].unix_time_s - pair[0].unix_time_s - 0.1).abs() < 1e-6);
        }
        // The GNSS ends after 8 s; the field holds the place to the end (100-320 m).
        let late: Vec<&Row> = (rows.iter())
            .filter(|r| r.unix_time_s - start_s > 10.0)
            .collect();
        assert!(!late.is_empty());
        for r in &late {
            let truth_m = 20.0 + 10.0 * (r.unix_time_s - start_s);
            assert!(
                (r.along_m - truth_m).abs() < 1.5,
                "{:.1} s: {:.2} m, truth {truth_m:.2}",
                r.unix_time_s - start_s,
                r.along_m
            );
            assert_eq!(r.status, Status::Tracking);
            assert_eq!(r.track_id.as_deref(), Some("A"));
        }
        // The same inputs and seed give the same rows.
        assert_eq!(run_tracker(&inputs, 1), rows);
    }

    /// Asserts that more than `min_rows` rows come `after_s` after the first input, and that
    /// each is `tracking` within `tolerance_m` of a train from `from_m` at `speed_mps`.
    fn assert_tracking_after(
        rows: &[Row],
        inputs: &[(u64, Input)],
        after_s: f64,
        (from_m, speed_mps): (f64, f64),
        tolerance_m: f64,
        min_rows: usize,
    ) {
        let start_s = inputs[0].0 as f64 / 1e9;
        let late: Vec<&Row> = (rows.iter())
            .filter(|r| r.unix_time_s - start_s > after_s)
            .collect();
        assert!(late.len() > min_rows, "{} rows", late.len());
        for r in &late {
            let truth_m = from_m + speed_mps * (r.unix_time_s - start_s);
            assert!(
                (r.along_m - truth_m).abs() < tolerance_m,
                "{:.1} s: {:.2} m, truth {truth_m:.2}, {:?}",
                r.unix_time_s - start_s,
                r.along_m,
                r.status
            );
            assert_eq!(r.status, Status::Tracking);
        }
    }

    #[test]
    fn a_train_found_cold_at_70_mps_is_compared_with_the_field_and_held() {
        // At 70 m/s a window of `field.window_m` (30 m) holds 0.43 s, fewer than the ten
        // bins a window needs: the filter started by the search was never compared with the
        // field again, nor searched again.
        let length_m = 3_000.0;
        let inputs = drive_at(100.0, 70.0, 38.0, 0.0);
        let (rows, _) = run_on(
            &map_of(length_m, (0.1, 0.0, 0.0)),
            &inputs,
            1,
            TrackerConfig::default(),
        );
        assert_tracking_after(&rows, &inputs, 20.0, (100.0, 70.0), 3.0, 100);
    }

    /// A noise of about `sigma_ut` (1 σ), the same for the same sensor, index and salt: the
    /// sum of four uniform hashes.
    fn noise(sensor: usize, i: u64, salt: u64, sigma_ut: f64) -> f64 {
        let mut sum = 0.0;
        for j in 0..4u64 {
            let z = (i.wrapping_mul(4) + j) ^ ((sensor as u64) << 40) ^ (salt << 56);
            sum += unit_hash(z.wrapping_mul(0x9E37_79B9_7F4A_7C15));
        }
        // Four uniforms of variance 1/12 each.
        sum * sigma_ut * 3.0f64.sqrt()
    }

    #[test]
    fn a_cold_start_on_a_map_surveyed_once_is_held_although_the_noisier_sensors_fill_the_residual()
    {
        // Four PNIs and four KMX62s over the same field; the KMXs' map (a single run) and
        // their measurement each carry a noise of their own of 2 µT (which the map's spread
        // says, so the likelihood weighs them rightly), the PNIs' none. Over all eight
        // sensors the true place's residual was then about half the decoys', and the tracker
        // never said `tracking`; on the PNIs alone it is unmistakable.
        const KMX_NOISE_UT: f64 = 2.0;
        let length_m = 1_500.0;
        let sensors: Vec<String> = (1..=4)
            .map(|e| format!("e{e:02}/pni"))
            .chain((1..=4).map(|e| format!("e{e:02}/kmx")))
            .collect();
        let field_of = |k: usize, x: f64| rich_field(k % 4, x);
        let mut map = map_with(length_m, (0.1, 0.0, 0.0), rich_field);
        let cells = map.file.tracks[0].cells;
        let (mut mean, mut spread) = (Vec::new(), Vec::new());
        for c in 0..cells {
            let x = c as f64 * CELL_M;
            for k in 0..sensors.len() {
                let n = if k >= 4 {
                    noise(k, c as u64, 1, KMX_NOISE_UT)
                } else {
                    0.0
                };
                mean.push((field_of(k, x) + n) as f32);
                spread.push(if k >= 4 { KMX_NOISE_UT as f32 } else { 0.1 });
            }
        }
        map.file.sensors = sensors.clone();
        map.file.lateral_m = vec![0.0; sensors.len()];
        map.file.tracks[0].runs = 1;
        map.mean = vec![mean];
        map.spread = vec![spread];
        let (from_m, speed_mps) = (300.0, 15.0);
        let start_ns = 1_700_000_000_000_000_000u64;
        let mut inputs = Vec::new();
        for i in 0..(60.0 * 40.0) as u64 {
            let t_ns = start_ns + i * 25_000_000;
            let x = from_m + speed_mps * (t_ns - start_ns) as f64 / 1e9;
            for k in 0..sensors.len() {
                let n = if k >= 4 {
                    noise(k, i, 2, KMX_NOISE_UT)
                } else {
                    0.0
                };
                let norm_ut = 48.0 + field_of(k, x) + n;
                inputs.push((t_ns, Input::Norm { sensor: k, norm_ut }));
            }
        }
        let (rows, _) = run_on(&map, &inputs, 1, TrackerConfig::default());
        // From 450 m of travel on, held within 2 m.
        assert_tracking_after(&rows, &inputs, 30.0, (from_m, speed_mps), 2.0, 200);
    }

    /// A cold start at 10 m/s on [`rich_field`] whose map and measurement each carry a noise
    /// of `noise_ut` on every sensor (which the map's spread says): the rows, with and
    /// without the searches' agreement (`status.agree_searches`).
    fn noisy_cold_start(noise_ut: f64, agree: bool) -> (Vec<Row>, Vec<(u64, Input)>) {
        let length_m = 1_500.0;
        let mut map = map_with(length_m, (noise_ut, 0.0, length_m), rich_field);
        let cells = map.file.tracks[0].cells;
        for c in 0..cells {
            for k in 0..SENSORS {
                map.mean[0][c * SENSORS + k] += noise(k, c as u64, 1, noise_ut) as f32;
            }
        }
        map.file.tracks[0].runs = 1;
        let (from_m, speed_mps) = (200.0, 10.0);
        let start_ns = 1_700_000_000_000_000_000u64;
        let mut inputs = Vec::new();
        for i in 0..(90.0 * 40.0) as u64 {
            let t_ns = start_ns + i * 25_000_000;
            let x = from_m + speed_mps * (t_ns - start_ns) as f64 / 1e9;
            for k in 0..SENSORS {
                let norm_ut = 48.0 + rich_field(k, x) + noise(k, i, 2, noise_ut);
                inputs.push((t_ns, Input::Norm { sensor: k, norm_ut }));
            }
        }
        let mut config = TrackerConfig::default();
        if !agree {
            config.status.agree_searches = usize::MAX;
        }
        (run_on(&map, &inputs, 1, config).0, inputs)
    }

    #[test]
    fn the_distance_to_the_first_lock_is_the_trains_not_the_searches_guesses() {
        // A cold start at 10 m/s without an IMU: before the lock the rows' speeds are the
        // candidates' (up to 90 m/s); the distance told back from the speed at the lock is
        // the train's.
        let (rows, counts) = run_on(
            &map_with(1_500.0, (0.1, 0.0, 0.0), rich_field),
            &drive_with(100.0, 10.0, 40.0, 0.0, rich_field),
            1,
            TrackerConfig::default(),
        );
        let first = rows.iter().find(|r| r.status.locked()).unwrap();
        // From the first row (the first search's), as `track.json`'s time to the lock.
        let truth_m = 10.0 * (first.unix_time_s - rows[0].unix_time_s);
        let told_m = counts.first_lock_m.unwrap();
        assert!(
            (told_m - truth_m).abs() < 0.05 * truth_m + 1.0,
            "{told_m} m, truth {truth_m} m"
        );
    }

    #[test]
    fn a_place_the_searches_find_best_over_and_over_is_held_though_it_matches_only_fairly() {
        // A map surveyed once whose every sensor carries a noise of 0.6 µT, and a train as
        // noisy: the true place's residual is too near the decoys' for `status.plausible`
        // ever to pass, and without the searches' agreement the train was never tracked.
        let (rows, _) = noisy_cold_start(0.6, false);
        assert!(rows.iter().all(|r| !r.status.locked()));
        // Search after search finds its best match where the filter holds the train: held
        // from 150 m of travel on (the searches need 60 m and two windows), within 2 m.
        // (Over the first 85 s of the 90: in the drive's last second the place, matched only
        // fairly, is let go.)
        let (mut rows, inputs) = noisy_cold_start(0.6, true);
        let start_s = inputs[0].0 as f64 / 1e9;
        rows.retain(|r| r.unix_time_s - start_s < 85.0);
        assert_tracking_after(&rows, &inputs, 15.0, (200.0, 10.0), 2.0, 650);
    }

    #[test]
    fn on_a_large_network_the_search_scores_only_the_places_the_index_proposes_and_finds_the_train()
    {
        // The index on the 6 km track as on a network above `search.index_above_m`.
        let length_m = 6_000.0;
        let mut config = TrackerConfig::default();
        config.search.index_above_m = 1_000.0;
        let inputs = drive_with(3_000.0, 20.0, 50.0, 0.0, rich_field);
        let (rows, counts) = run_on(
            &map_with(length_m, (0.1, 0.0, 0.0), rich_field),
            &inputs,
            1,
            config,
        );
        // From 500 m of travel on, held within 2 m.
        assert_tracking_after(&rows, &inputs, 25.0, (3_000.0, 20.0), 2.0, 200);
        assert!(counts.searches >= 1);
    }

    #[test]
    fn a_field_far_above_the_earths_is_not_used_and_sigma_grows_without_gnss() {
        // A DC line: 350 µT on every sensor that swing by 20 µT as the load changes, on top
        // of the place's field. GNSS for 8 s, then the field alone would have to hold it.
        let inputs: Vec<(u64, Input)> = drive(20.0, 30.0, 8.0)
            .into_iter()
            .map(|(t_ns, input)| match input {
                Input::Norm { sensor, norm_ut } => {
                    let t_s = t_ns as f64 / 1e9;
                    let load = 350.0 + 20.0 * (t_s * 0.7).sin() * (1.0 + sensor as f64 / 4.0);
                    (
                        t_ns,
                        Input::Norm {
                            sensor,
                            norm_ut: norm_ut + load,
                        },
                    )
                }
                other => (t_ns, other),
            })
            .collect();
        let (rows, counts) = run_on(&map((0.1, 0.0, 0.0)), &inputs, 1, TrackerConfig::default());
        let start_s = inputs[0].0 as f64 / 1e9;
        assert!(counts.strong_field_s > 25.0, "{counts:?}");
        // With the fixes, the place is theirs, and σ what they can say (not centimetres).
        let with_gnss: Vec<&Row> = (rows.iter())
            .filter(|r| (3.0..8.0).contains(&(r.unix_time_s - start_s)))
            .collect();
        assert!(!with_gnss.is_empty());
        for r in &with_gnss {
            let truth_m = 20.0 + 10.0 * (r.unix_time_s - start_s);
            assert!(
                (r.along_m - truth_m).abs() < 3.0 * r.sigma_m.max(1.0),
                "{r:?}"
            );
            assert!(r.sigma_m > 0.3, "σ {} m from fixes of 2.5 m", r.sigma_m);
        }
        // After them nothing holds the place: it is let go, and σ grows with the time.
        let late: Vec<&Row> = (rows.iter())
            .filter(|r| r.unix_time_s - start_s > 20.0)
            .collect();
        assert!(!late.is_empty());
        for r in &late {
            assert!(!r.status.locked() && r.track_id.is_none(), "{r:?}");
            let truth_m = 20.0 + 10.0 * (r.unix_time_s - start_s);
            assert!((r.along_m - truth_m).abs() < 3.0 * r.sigma_m, "{r:?}");
        }
        assert!(late[late.len() - 1].sigma_m > with_gnss[0].sigma_m);
    }

    /// [`drive`] on a DC line (350 µT, so the field is not used): the fixes alone hold the
    /// place.
    fn fixes_alone(seconds: f64) -> Vec<(u64, Input)> {
        drive(20.0, seconds, seconds)
            .into_iter()
            .map(|(t_ns, input)| match input {
                Input::Norm { sensor, norm_ut } => (
                    t_ns,
                    Input::Norm {
                        sensor,
                        norm_ut: norm_ut + 350.0,
                    },
                ),
                other => (t_ns, other),
            })
            .collect()
    }

    /// `inputs` with every fix and GNSS speed given `late_s` after its time, among the
    /// samples of then (as a receiver's sentences come on board).
    fn fixes_given_late(inputs: &[(u64, Input)], late_s: f64) -> Vec<(u64, Input)> {
        let late_ns = (late_s * 1e9) as u64;
        let mut out: Vec<(u64, u64, Input)> = (inputs.iter())
            .map(|&(t_ns, input)| match input {
                Input::Fix { .. } | Input::Speed { .. } => (t_ns + late_ns, t_ns, input),
                _ => (t_ns, t_ns, input),
            })
            .collect();
        out.sort_by_key(|&(given_ns, ..)| given_ns);
        out.into_iter()
            .map(|(_, t_ns, input)| (t_ns, input))
            .collect()
    }

    #[test]
    fn a_fix_is_used_where_the_train_was_at_its_time_though_used_later() {
        // 10 m/s: a fix used 0.5 s after its time is 5 m behind the train by then.
        let inputs = fixes_alone(30.0);
        let (rows, counts) = run_on(&map((0.1, 0.0, 0.0)), &inputs, 1, TrackerConfig::default());
        assert_eq!(counts.late_fixes, 0);
        let start_s = inputs[0].0 as f64 / 1e9;
        let errors: Vec<f64> = (rows.iter())
            .filter(|r| r.unix_time_s - start_s > 5.0)
            .map(|r| r.along_m - (20.0 + 10.0 * (r.unix_time_s - start_s)))
            .collect();
        assert!(errors.len() > 200);
        let mean = errors.iter().sum::<f64>() / errors.len() as f64;
        let rms = (errors.iter().map(|e| e * e).sum::<f64>() / errors.len() as f64).sqrt();
        assert!(
            mean.abs() < 1.0 && rms < 2.0,
            "mean {mean:.2} m, RMS {rms:.2} m"
        );
    }

    #[test]
    fn a_fix_that_comes_within_its_delay_gives_the_rows_of_one_in_time_order() {
        let config = TrackerConfig::default();
        let inputs = fixes_alone(20.0);
        let (in_order, _) = run_on(&map((0.1, 0.0, 0.0)), &inputs, 1, config);
        // On board the sentences come 0.1-0.45 s after their time.
        let late = fixes_given_late(&inputs, 0.45);
        assert_ne!(late, inputs);
        let (rows, counts) = run_on(&map((0.1, 0.0, 0.0)), &late, 1, config);
        assert_eq!(counts.late_fixes, 0);
        assert_eq!(rows, in_order);
        // Later than the delay: used when they come, and counted.
        let (_, counts) = run_on(
            &map((0.1, 0.0, 0.0)),
            &fixes_given_late(&inputs, 0.8),
            1,
            config,
        );
        assert!(counts.late_fixes >= 19, "{counts:?}");
    }

    #[test]
    fn the_spread_about_a_place_counts_every_hypothesis_those_on_other_tracks_included() {
        // Two lines 50 m apart, both mapped: 60 % of the weight about 100 m along A, 40 %
        // at 300 m along B. A row at the first claims only a place; its σ is the RMS
        // distance of every hypothesis from it, the one on B included.
        let two = two_lines(50.0);
        let mut filter = Filter::new(TrackerConfig::default(), &two, 100, 1, 0.25);
        filter.particles = (0..100)
            .map(|i| {
                let (track, along_m) = if i < 60 {
                    (0, 99.0 + 0.05 * i as f64)
                } else {
                    (1, 300.0)
                };
                Particle {
                    track,
                    along_m,
                    ..particle(along_m)
                }
            })
            .collect();
        filter.normalise();
        let here = filter.network.tracks[0].point(100.0);
        let expected = (0.4f64 * (200.0f64.powi(2) + 50.0f64.powi(2))).sqrt();
        let spread = filter.spread_about(here);
        assert!(
            (spread - expected).abs() < 1.0,
            "{spread} m, expected about {expected} m"
        );
        // The cluster on A alone says centimetres: a searching row takes the larger.
        let e = filter.estimate();
        assert_eq!(e.best, 0);
        assert!(e.sigma_m < 2.0 && spread > 100.0, "{} m", e.sigma_m);
    }

    /// [`map`] with a second line B beside A, `apart_m` to its left, mapped alike.
    fn two_lines(apart_m: f64) -> Map {
        let mut two = map((0.1, 0.0, 0.0));
        let b = TrackLine::new("B".into(), vec![[0.0, apart_m], [LENGTH_M, apart_m]]);
        let a = two.file.network.tracks[0].clone();
        two.file.network = Network::from_tracks([48.0, 11.0], vec![a, b]);
        let mut track_b = two.file.tracks[0].clone();
        track_b.id = "B".into();
        two.file.tracks.push(track_b);
        two.mean.push(two.mean[0].clone());
        two.spread.push(two.spread[0].clone());
        two
    }

    #[test]
    fn without_the_field_fixes_alone_name_no_track_where_another_runs_beside_it() {
        // A DC line's field (not used) and GNSS all along, the train on A.
        let inputs = fixes_alone(20.0);
        // Fixes whose errors do not last: each counts fully, so that they soon make one
        // line near-certain when nothing else is asked.
        let mut config = TrackerConfig::default();
        config.gnss.correlation_s = 1.0;
        let rows_on = |map: &Map| run_on(map, &inputs, 1, config).0;
        // B 4 m beside A, as on a double track: the fixes cannot tell them apart.
        let rows = rows_on(&two_lines(4.0));
        assert!(rows.len() > 150);
        assert!(rows
            .iter()
            .all(|r| r.track_id.is_none() && !r.status.locked()));
        // B 50 m away: the fixes hold the place and name the track.
        let rows = rows_on(&two_lines(50.0));
        let late: Vec<&Row> = rows.iter().skip(50).collect();
        assert!(
            late.iter().all(|r| r.track_id.as_deref() == Some("A")),
            "{:?}",
            late[0]
        );
    }

    #[test]
    fn a_setting_reaches_the_tracker_and_a_bad_one_stops_it_before_any_row() {
        let inputs = drive(20.0, 20.0, 20.0);
        // A place is held only when the cluster's σ is below status.locked_sigma_m: at 1 µm
        // no row holds one, although the fixes and the field agree all along.
        let mut config = TrackerConfig::default();
        config.status.locked_sigma_m = 1e-6;
        let rows = run_configured(&inputs, 1, config);
        assert!(rows.len() > 150);
        assert!(rows
            .iter()
            .all(|r| !r.status.locked() && r.track_id.is_none()));
        assert!(run_tracker(&inputs, 1)
            .iter()
            .any(|r| r.status == Status::Tracking));
        // A setting out of range (set in code, not read from a file) is refused too.
        config.field.update_m = 100.0;
        let setup = TrackerSetup {
            particles: 100,
            seed: 1,
            has_imu: false,
            from_ns: 0,
            to_ns: u64::MAX,
            config,
        };
        let map = map((0.1, 0.0, 0.0));
        let error = Tracker::new(&map, &ArrayConfig::default(), setup).expect_err("refused");
        assert!(error.to_string().contains("field.update_m"), "{error}");
    }

    #[test]
    fn the_reorder_buffer_gives_items_in_time_order_once_nothing_earlier_can_come() {
        let mut order = Reorder::new(100);
        let mut out = Vec::new();
        // (arrival, time): a filtered norm comes 60 ns after its time, a fix at once.
        for (arrival, t, item) in [
            (60, 0, "n0"),
            (70, 70, "fix"),
            (120, 60, "n1"),
            (250, 190, "n2"),
        ] {
            order.push(arrival, t, item, &mut |t, i| out.push((t, i)));
        }
        assert_eq!(out, vec![(0, "n0"), (60, "n1"), (70, "fix")]);
        order.finish(&mut |t, i| out.push((t, i)));
        assert_eq!(out.last(), Some(&(190, "n2")));
    }

    /// The window of a train at `at_m` moving forward at 10 m/s: 30 m of bins 0.5 m apart,
    /// newest first, the field plus `disturb(sensor, x)`.
    fn window(at_m: f64, disturb: impl Fn(usize, f64) -> f64) -> Window {
        let (speed, spacing) = (10.0, 0.5);
        let bins = (TrackerConfig::default().field.window_m / spacing) as usize;
        let mut forward = Vec::new();
        let mut tau_s = Vec::new();
        for b in 0..bins {
            let x = at_m - b as f64 * spacing;
            forward.push(
                (0..SENSORS)
                    .map(|k| (field(k, x) + disturb(k, x)) as f32)
                    .collect(),
            );
            tau_s.push(b as f64 * spacing / speed);
        }
        Window {
            backward: forward.clone(),
            forward,
            a_m: vec![0.0; bins],
            moving_s2: vec![0.0; bins],
            tau_s,
            spacing_m: spacing,
        }
    }

    fn particle(along_m: f64) -> Particle {
        Particle {
            track: 0,
            along_m,
            dir: 1.0,
            speed_mps: 10.0,
            bias_mps2: 0.0,
            grade_ref: 0.0,
            log_w: 0.0,
            hist: None,
        }
    }

    /// The magnetic log-likelihood of a particle at `along_m`, its table's tiles built as
    /// a magnetic update builds them.
    fn log_l(filter: &mut Filter, w: &Window, along_m: f64) -> f64 {
        let p = particle(along_m);
        filter.particles = vec![p];
        filter.refresh_tiles(w);
        filter
            .score::<true>(&p, w, p.speed_mps, filter.all_sensors.clone())
            .unwrap()
            .1
    }

    #[test]
    fn the_true_place_is_the_likeliest_and_a_metre_off_is_far_less_likely() {
        let map = map((0.1, 0.0, 0.0));
        let mut filter = Filter::new(TrackerConfig::default(), &map, 100, 1, 0.25);
        let w = window(200.0, |_, _| 0.0);
        let at = log_l(&mut filter, &w, 200.0);
        for off_m in [-1.0, 1.0, 5.0, 40.0] {
            assert!(
                at > log_l(&mut filter, &w, 200.0 + off_m) + 1.0,
                "{off_m} m off"
            );
        }
    }

    #[test]
    fn a_changed_model_error_reaches_the_rows_the_particles_score() {
        let map = map((0.1, 0.0, 0.0));
        let mut filter = Filter::new(TrackerConfig::default(), &map, 100, 1, 0.25);
        filter.particles = vec![particle(200.0)];
        let n = filter.sensors;
        let row = |f: &Filter, x: f64| f.row(&particle(x), x).unwrap().1.to_vec();
        let before_far = row(&filter, 10.0);
        filter.model_var = [0.5; MAX_SENSORS];
        filter.build_inv_var();
        filter.refresh_tiles(&window(200.0, |_, _| 0.0));
        // Where the window lies behind the particle: the new model error.
        for x in [171.0, 185.0, 200.0] {
            let cell = (x / CELL_M).round() as usize;
            let iv = row(&filter, x);
            for k in 0..n {
                let var = filter.base_var[0][cell * n + k] + 0.5;
                assert!((iv[k] - 1.0 / var).abs() < 1e-6, "{x} m, sensor {k}");
                assert!((iv[n + k] + var.ln()).abs() < 1e-6, "{x} m, sensor {k}");
            }
        }
        // 190 m away, no particle scores: built when one does.
        assert_eq!(row(&filter, 10.0), before_far);
        assert!(
            before_far.is_empty(),
            "a tile no particle reached is not even allocated"
        );
    }

    #[test]
    fn the_variances_logarithm_is_the_librarys_to_float_precision() {
        let mut worst = 0.0f32;
        let mut x = f32::MIN_POSITIVE;
        while x < 1e38 {
            let (ours, theirs) = (ln_of_variance(x), x.ln());
            worst = worst.max((ours - theirs).abs() / theirs.abs().max(1.0));
            x *= 1.000_37;
        }
        assert!(worst < 2e-7, "{worst}");
    }

    /// Bins of a train that brakes at 0.6 m/s² from 8 m/s to a stop, stands 20 s and
    /// leaves at 0.6 m/s² for 10 s, with its true distance to the end of each bin; the IMU
    /// reads the acceleration plus `error_before_mps2` until the stop and exactly after it
    /// (the stop measured its bias), and the stop's `rebase_at_stop` runs where `rebase`.
    fn stop_and_go(error_before_mps2: f64, rebase: bool) -> (Bins, Vec<f64>) {
        let dt_s = BIN_NS as f64 / 1e9;
        let (brake, stand, leave) = (
            (8.0 / 0.6 / dt_s).round() as usize,
            (20.0 / dt_s) as usize,
            (10.0 / dt_s) as usize,
        );
        let (mut bins, mut x_m) = (Bins::new(), Vec::new());
        let (mut v, mut x, mut u, mut moving_s) = (8.0f64, 0.0, 0.0, 0.0);
        for k in 0..brake + stand + leave {
            let (accel, error, moving) = if k < brake {
                (-0.6, error_before_mps2, true)
            } else if k < brake + stand {
                (0.0, 0.0, false)
            } else {
                (0.6, 0.0, true)
            };
            if k == brake && rebase {
                rebase_at_stop(&mut bins, error_before_mps2, moving_s);
            }
            v = (v + accel * dt_s).max(0.0);
            x += v * dt_s;
            u += (accel + error) * dt_s;
            if moving {
                moving_s += dt_s;
            }
            bins.push_back(Bin {
                t_s: k as f64 * dt_s,
                u_mps: u,
                moving_s,
                norm: vec![0.0],
            });
            x_m.push(x);
        }
        (bins, x_m)
    }

    /// The largest error of a 50 m window's bins placed behind the train leaving the stop
    /// (its speed and force error known), m.
    fn worst_window_place_m(bins: &Bins, x_m: &[f64]) -> f64 {
        let v_now = 6.0;
        let w = super::window(bins, v_now, 50.0, 1, &[None]).unwrap();
        let dt_s = BIN_NS as f64 / 1e9;
        let now_s = bins.back().unwrap().t_s;
        let newest_m = *x_m.last().unwrap();
        let mut worst = 0.0f64;
        for ((tau, a), m2) in w.tau_s.iter().zip(&w.a_m).zip(&w.moving_s2) {
            // The filter stands at the end of the newest bin, `tau` after the bin's time.
            let k = ((now_s + dt_s / 2.0 - tau) / dt_s).round() as usize;
            let back_m = v_now * tau - a + 0.0 * m2;
            worst = worst.max((back_m - (newest_m - x_m[k])).abs());
        }
        worst
    }

    #[test]
    fn a_window_reaching_back_over_a_stop_keeps_the_force_error_believed_before_it() {
        // The stop measured the bias afresh; before it the IMU's force was 0.06 m/s² off
        // (the old bias and the gradient where the train stopped).
        let (bins, x_m) = stop_and_go(0.06, true);
        let worst = worst_window_place_m(&bins, &x_m);
        // As well placed as the window of an IMU that was never off (whose 0.17 m are the
        // bins' 50 ms at up to 6 m/s).
        let (exact_bins, exact_x_m) = stop_and_go(0.0, false);
        let exact = worst_window_place_m(&exact_bins, &exact_x_m);
        assert!(exact < 0.2, "the error-free window lay {exact} m off");
        assert!((worst - exact).abs() < 1e-3, "{worst} m against {exact} m");
        // Without the rebase, the old error bends the bins before the stop by metres.
        let (bins, x_m) = stop_and_go(0.06, false);
        let bent = worst_window_place_m(&bins, &x_m);
        assert!(bent > 1.5, "the bins before the stop lay only {bent} m off");
    }

    #[test]
    fn one_sensor_that_fits_nowhere_does_not_decide_the_place() {
        // Sensor 0 carries a disturbance of 20 µT that no place of the map explains (a
        // broken element, a passing train's field at one end of the array). Its square
        // error would differ between places by far more than the other three sensors'
        // whole evidence; the Student-t counts its logarithm, and the three decide.
        let map = map((0.1, 0.0, 0.0));
        let mut filter = Filter::new(TrackerConfig::default(), &map, 100, 1, 0.25);
        let w = window(
            200.0,
            |k, x| if k == 0 { 20.0 * (x / 3.7).sin() } else { 0.0 },
        );
        let at = log_l(&mut filter, &w, 200.0);
        for off_m in [-3.0, 2.0, 7.0, 60.0] {
            assert!(at > log_l(&mut filter, &w, 200.0 + off_m), "{off_m} m off");
        }
    }

    #[test]
    fn a_place_whose_map_is_uncertain_pays_for_what_it_explains() {
        // The field of 200 m measured with 0.3 µT of noise; cells 300-340 m have a spread
        // of 3 µT: without the variances' own cost (−½ ln|Σ|) any window would fit there
        // better than at its true place.
        let map = map((3.0, 300.0, 340.0));
        let mut filter = Filter::new(TrackerConfig::default(), &map, 100, 1, 0.25);
        let noise = |k: usize, x: f64| 0.3 * ((7.3 * x + k as f64).sin() * 1e3).sin();
        let w = window(200.0, noise);
        assert!(log_l(&mut filter, &w, 200.0) > log_l(&mut filter, &w, 335.0) + 1.0);
    }
}
