//! The tracker's settings: every constant of its model in one place, with where it comes
//! from, and settable from a TOML file (`msas-analyze track --config tracker.toml`,
//! `msas-record --map DIR --tracker-config tracker.toml`).
//!
//! A file gives only what it changes; every key it leaves out keeps the default below, and a
//! key that is not one of these is an error (a misspelt setting must not pass unnoticed):
//!
//! ```toml
//! [field]
//! window_m = 40.0
//!
//! [gnss]
//! sigma_m = 4.0
//! ```
//!
//! The defaults are those the tracker's figures in `docs/benchmarks.md` were measured with;
//! `docs/tracker.toml` lists every key with its default. What stays compile-time is what the
//! rest of the system depends on: the 50 ms bins and 0.1 s rows (CONTRACT §8), the field's
//! low-pass (a map is built through the same filter) and the sizes of the tables.

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};

/// A bin of samples, ns (10 samples at 200 Hz): the tracker's time step.
pub(crate) const BIN_NS: u64 = 50_000_000;

/// A bin, s.
const BIN_S: f64 = BIN_NS as f64 / 1e9;

/// The longest `gnss.fix_delay_s`, s: the bins kept reach back far enough for any, but a
/// fix used seconds late holds the place only as well as the motion since.
const MAX_FIX_DELAY_S: f64 = 5.0;

/// How far back the tracker keeps its bins, ns (60 s: a window of 30 m at 0.5 m/s); a
/// window or search longer than this cannot be set.
pub(crate) const KEPT_NS: u64 = 60_000_000_000;

/// Every setting of the tracker, in the sections of its TOML file.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TrackerConfig {
    /// `[motion]`
    pub motion: MotionConfig,
    /// `[gnss]`
    pub gnss: GnssConfig,
    /// `[field]`
    pub field: FieldConfig,
    /// `[search]`
    pub search: SearchConfig,
    /// `[status]`
    pub status: StatusConfig,
    /// `[particles]`
    pub particles: ParticlesConfig,
    /// `[standstill]`
    pub standstill: StandstillConfig,
}

impl TrackerConfig {
    /// The settings of a TOML text (keys left out keep their defaults), checked.
    pub fn from_toml(text: &str) -> Result<Self> {
        let config: TrackerConfig =
            toml::from_str(text).map_err(|e| Error::Input(one_line(&e.to_string())))?;
        config.check()?;
        Ok(config)
    }

    /// The settings of a TOML file (`track --config`, `msas-record --tracker-config`); the
    /// error names the file, and the key where one is wrong.
    pub fn load(path: &std::path::Path) -> Result<Self> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| Error::Input(format!("{}: cannot be read: {e}", path.display())))?;
        Self::from_toml(&text).map_err(|e| Error::Input(format!("{}: {e}", path.display())))
    }

    /// The settings as a TOML text, every key written.
    pub fn to_toml(&self) -> String {
        // Every field is a number or an array of numbers: serialising cannot fail.
        toml::to_string(self).unwrap_or_default()
    }

    /// Whether the settings make a tracker: the error names the first key that does not.
    pub fn check(&self) -> Result<()> {
        let bad = |key: &str, why: &str| Err(Error::Input(format!("setting {key} {why}")));
        let positive = [
            ("motion.accel_noise_mps2", self.motion.accel_noise_mps2),
            ("motion.bias_sigma_mps2", self.motion.bias_sigma_mps2),
            (
                "motion.still_bias_sigma_mps2",
                self.motion.still_bias_sigma_mps2,
            ),
            ("motion.max_speed_mps", self.motion.max_speed_mps),
            ("gnss.sigma_m", self.gnss.sigma_m),
            ("gnss.correlation_s", self.gnss.correlation_s),
            ("gnss.speed_sigma_mps", self.gnss.speed_sigma_mps),
            ("gnss.off_network_m", self.gnss.off_network_m),
            ("gnss.restart_m", self.gnss.restart_m),
            ("field.window_m", self.field.window_m),
            ("field.update_m", self.field.update_m),
            ("field.student_nu", self.field.student_nu),
            ("field.correlation_m", self.field.correlation_m),
            ("field.sensor_redundancy", self.field.sensor_redundancy),
            ("field.model_prior_ut[0]", self.field.model_prior_ut[0]),
            ("field.model_prior_ut[1]", self.field.model_prior_ut[1]),
            ("field.model_floor_ut", self.field.model_floor_ut),
            ("field.gain_range[0]", self.field.gain_range[0]),
            ("field.gain_sigma_m", self.field.gain_sigma_m),
            ("field.strong_field_ut", self.field.strong_field_ut),
            ("search.window_s", self.search.window_s),
            ("search.step_m", self.search.step_m),
            ("search.min_speed_mps", self.search.min_speed_mps),
            ("status.locked_sigma_m", self.status.locked_sigma_m),
            ("status.agree_m", self.status.agree_m),
            ("status.agree_within_m", self.status.agree_within_m),
            ("status.cluster_m", self.status.cluster_m),
            ("particles.same_place_m", self.particles.same_place_m),
            ("standstill.accel_mps2", self.standstill.accel_mps2),
            ("standstill.field_ut", self.standstill.field_ut),
        ];
        for (key, value) in positive {
            if !(value.is_finite() && value > 0.0) {
                return bad(key, &format!("is {value}: it must be a positive number"));
            }
        }
        let non_negative = [
            ("motion.bias_walk_mps2", self.motion.bias_walk_mps2),
            ("gnss.trusted_s", self.gnss.trusted_s),
            ("gnss.fix_seed_every_s", self.gnss.fix_seed_every_s),
            ("field.spread_smoothing_m", self.field.spread_smoothing_m),
            ("field.gain_min_power_ut2", self.field.gain_min_power_ut2),
            ("search.after_stop_s", self.search.after_stop_s),
            ("search.index_above_m", self.search.index_above_m),
            (
                "search.stop_speed_slack_mps",
                self.search.stop_speed_slack_mps,
            ),
            ("search.after_stop_m", self.search.after_stop_m),
            ("status.plausible_run_m", self.status.plausible_run_m),
            ("status.unsure_m", self.status.unsure_m),
            ("particles.branch_route_m", self.particles.branch_route_m),
            ("particles.end_slack_m", self.particles.end_slack_m),
            (
                "particles.window_end_slack_m",
                self.particles.window_end_slack_m,
            ),
            ("standstill.gnss_mps", self.standstill.gnss_mps),
            ("standstill.gnss_veto_s", self.standstill.gnss_veto_s),
        ];
        for (key, value) in non_negative {
            if !(value.is_finite() && value >= 0.0) {
                return bad(key, &format!("is {value}: it must be a number ≥ 0"));
            }
        }
        let shares = [
            ("field.noise_smoothing", self.field.noise_smoothing),
            ("field.gain_smoothing", self.field.gain_smoothing),
            ("search.injected", self.search.injected),
            ("status.plausible", self.status.plausible),
            ("status.plausible_held", self.status.plausible_held),
            ("status.locked", self.status.locked),
            ("status.named", self.status.named),
            ("particles.min_share", self.particles.min_share),
            ("particles.alive", self.particles.alive),
        ];
        for (key, value) in shares {
            if !(value > 0.0 && value <= 1.0) {
                return bad(key, &format!("is {value}: it must lie in (0, 1]"));
            }
        }
        if self.field.update_m > self.field.window_m {
            return bad("field.update_m", "is longer than field.window_m");
        }
        let [lo, hi] = self.field.gain_range;
        if !(hi.is_finite() && lo <= 1.0 && hi >= 1.0) {
            return bad(
                "field.gain_range",
                &format!("is [{lo}, {hi}]: it must hold 1"),
            );
        }
        if self.search.min_speed_mps >= self.motion.max_speed_mps {
            return bad("search.min_speed_mps", "is not below motion.max_speed_mps");
        }
        let kept_s = KEPT_NS as f64 / 1e9;
        if self.field.window_m / self.search.min_speed_mps > kept_s {
            return bad(
                "search.min_speed_mps",
                &format!(
                    "is too slow: a window of field.window_m must fit the {kept_s} s of bins kept"
                ),
            );
        }
        if self.search.window_s > kept_s {
            return bad(
                "search.window_s",
                &format!("is longer than the {kept_s} s of bins kept"),
            );
        }
        if self.status.plausible > self.status.plausible_held {
            return bad("status.plausible", "is above status.plausible_held");
        }
        if self.search.decoys < 4 {
            return bad("search.decoys", "is below 4");
        }
        if self.search.decoy_every == 0 {
            return bad("search.decoy_every", "is 0");
        }
        if !(BIN_S..=MAX_FIX_DELAY_S).contains(&self.gnss.fix_delay_s) {
            return bad(
                "gnss.fix_delay_s",
                &format!(
                    "is {}: it must lie between {BIN_S} and {MAX_FIX_DELAY_S} s",
                    self.gnss.fix_delay_s
                ),
            );
        }
        if self.gnss.restart_fixes == 0 {
            return bad("gnss.restart_fixes", "is 0");
        }
        if self.status.unsure_rows == 0 {
            return bad("status.unsure_rows", "is 0");
        }
        if self.status.agree_searches < 2 {
            return bad(
                "status.agree_searches",
                "is below 2: one search's best match is a chance match as often as not",
            );
        }
        Ok(())
    }
}

/// The first line of a parser's message, with its place in the file.
fn one_line(message: &str) -> String {
    let lines: Vec<&str> = message
        .lines()
        .map(str::trim)
        .filter(|l| !l.is_empty())
        .collect();
    match lines.as_slice() {
        [] => "tracker settings: cannot be read".to_owned(),
        [first, ..] => match lines.last() {
            Some(last) if lines.len() > 1 && !last.starts_with('|') && !last.starts_with('^') => {
                format!("tracker settings: {first}: {last}")
            }
            _ => format!("tracker settings: {first}"),
        },
    }
}

/// How a particle moves between two bins.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MotionConfig {
    /// Random walk of the speed, m/s² (1 σ).
    pub accel_noise_mps2: f64,
    /// Spread of the particles' first IMU bias, m/s² (1 σ): a mounting tilt of 0.3°.
    pub bias_sigma_mps2: f64,
    /// Random walk of the IMU bias, m/s² per √s.
    pub bias_walk_mps2: f64,
    /// Spread of the particles' IMU bias after a standstill measured it, m/s² (1 σ). A stop
    /// measures the bias to a few mm/s² but not what changes as the train leaves (the body's
    /// pitch under traction, the gradient ahead): with 0.005 every particle left seed 2's
    /// tunnel stop 0.2 m/s too slow, 2.4 m off at σ 0.6 m, and the filter lost the place.
    pub still_bias_sigma_mps2: f64,
    /// The fastest a train goes, m/s (324 km/h): the bound of the speed and of the search.
    pub max_speed_mps: f64,
}

impl Default for MotionConfig {
    fn default() -> Self {
        MotionConfig {
            accel_noise_mps2: 0.08,
            bias_sigma_mps2: 0.05,
            bias_walk_mps2: 0.002,
            still_bias_sigma_mps2: 0.02,
            max_speed_mps: 90.0,
        }
    }
}

/// How GNSS fixes and speeds are weighed, and when they restart the filter.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GnssConfig {
    /// GNSS position noise, m (1 σ per axis): an ordinary receiver's (u-blox M8: 2.5 m CEP in
    /// the open, 2.1 m per axis; more near walls and portals).
    pub sigma_m: f64,
    /// How long an ordinary receiver's position errors last, s (multipath and the ionosphere:
    /// 30-120 s): fixes within this time share their error, so together they count as one
    /// (the GNSS update).
    pub correlation_s: f64,
    /// GNSS speed noise, m/s.
    pub speed_sigma_mps: f64,
    /// A GNSS fix this far from every track is not used, m: it cannot be on the network.
    pub off_network_m: f64,
    /// GNSS fixes this far from every particle start the filter again from the last of them, m,
    /// once `gnss.restart_fixes` come in a row.
    pub restart_m: f64,
    /// Fixes in a row far from every particle that restart the filter: an ordinary receiver's
    /// fixes near a portal scatter by up to 9 m for a second or two (multipath), while a
    /// filter that is really elsewhere stays far from every fix.
    pub restart_fixes: u32,
    /// After the last GNSS fix used, the place is held without the field's confirmation for
    /// this long, s (a portal, a U-turn at the end of a lane).
    pub trusted_s: f64,
    /// Candidates are seeded at a GNSS fix, while the field does not match the place, at most
    /// once in this many seconds.
    pub fix_seed_every_s: f64,
    /// A fix (and a GNSS speed) is used this long after its time, s, each particle taken
    /// back to where it was at the fix's time by its own motion since. On board the
    /// receiver's sentences of a second come 0.1-0.3 s after its time pulse (u-blox M8 at
    /// 115 200 baud; later at 9 600) and the recorder shows them once the burst is complete
    /// (0.1 s of quiet), so a fix reaches the tracker about 0.45 s after its time; waiting
    /// for it here, rather than holding every sample until it comes, keeps the estimates'
    /// delay at the field filter's. A fix later than this (and the field filter's delay) on
    /// board is used when it comes and counted as late; the rows then differ from those of
    /// the finished recording.
    pub fix_delay_s: f64,
}

impl Default for GnssConfig {
    fn default() -> Self {
        GnssConfig {
            sigma_m: 2.5,
            correlation_s: 60.0,
            speed_sigma_mps: 0.2,
            off_network_m: 30.0,
            restart_m: 10.0,
            restart_fixes: 3,
            trusted_s: 10.0,
            fix_seed_every_s: 2.0,
            fix_delay_s: 0.5,
        }
    }
}

/// The magnetic measurement: its window and its likelihood.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FieldConfig {
    /// Length of the magnetic window, m.
    pub window_m: f64,
    /// Travel between two magnetic updates, m.
    pub update_m: f64,
    /// Degrees of freedom of the Student-t of each sensor's window: the variance of a
    /// sensor's residual is not known exactly (a passing train, a disturbed sensor, a place
    /// where the map is off) and is integrated over a scaled inverse-χ² prior with this many
    /// degrees of freedom (Gelman et al., *Bayesian Data Analysis*, §17.2), so that a sensor
    /// that does not fit at all costs the logarithm of its misfit, not its square. 4 is the
    /// usual robust choice (Lange, Little & Taylor 1989).
    pub student_nu: f64,
    /// The distance over which a sensor's residual stays correlated, m: the autocorrelation
    /// of the map's fine structure falls to 1/e within 1.25 m on the simulated railway (all
    /// sensors, seed 1; the sensors ride 0.35 m above the rails, and the 7 Hz low-pass
    /// resolves 1.4 m at 20 m/s), so a window of 30 m holds about 24 independent values per
    /// sensor, not its 48 bins.
    pub correlation_m: f64,
    /// How many sensors see one and the same error: the whole array rides on one car body,
    /// so the map's own misplacement, the body's play and roll and the survey vehicle's steel
    /// disturb the elements alike; the sensors' log-likelihoods are summed and divided by it.
    /// Fitted on simulator seeds 11-12 to the 2σ coverage; reported on seeds 1-3.
    pub sensor_redundancy: f64,
    /// The model's error of a sensor's residual before the tracker has measured it
    /// (learned where the place is sure), µT (1 σ), PNI and KMX: what the map's spread and the
    /// sensor's noise do not hold (the test vehicle's own steel, its mounting and roll, the
    /// map's resolution). About what the tracker learns on simulator seeds 11-12 (0.12-0.6
    /// PNI, 0.3-0.75 KMX over a run).
    pub model_prior_ut: [f64; 2],
    /// The least model error a sensor is given, µT.
    pub model_floor_ut: f64,
    /// How fast the model error is learned, per update at a sure place.
    pub noise_smoothing: f64,
    /// The map's run-to-run spread is taken as its RMS over this many metres either side of a
    /// cell: two or three runs give one cell's spread with one or two degrees of freedom.
    pub spread_smoothing_m: f64,
    /// The range of a sensor's learned gain: the fields of the shallow
    /// objects (0.4-1.5 m below an array 0.35 m above the rail) fall as the cube of the
    /// distance, so an array 10 cm higher or lower than the survey's sees them 25-40 % weaker or
    /// stronger; 0.6-1.6 holds that and more.
    pub gain_range: [f64; 2],
    /// The share of a new window's gain that enters the learned one: about 20 updates (60 m)
    /// to settle.
    pub gain_smoothing: f64,
    /// The gains are learned only where the place is sure to within this, m.
    pub gain_sigma_m: f64,
    /// A window whose mapped deviations' mean square is below this teaches no gain, µT².
    pub gain_min_power_ut2: f64,
    /// Where the median sensor's field norm, averaged over the last 10 s, is above this, µT,
    /// the field is not used: it is not the Earth's (at most 66 µT) with a train's steel but a
    /// DC line's current (1-4 kA put 120-1 000 µT on the array) or steel at the array, whose
    /// changes with the load are hundreds of times the signatures. On the simulated DC line
    /// the field kept the place nowhere and made the filter sure of wrong ones (71 % of the
    /// rows that claimed σ ≤ 2.5 m were more than 5 m off, seed 1); without it the place
    /// follows the IMU and GNSS, and σ grows where GNSS is missing.
    pub strong_field_ut: f64,
}

impl Default for FieldConfig {
    fn default() -> Self {
        FieldConfig {
            window_m: 30.0,
            update_m: 3.0,
            student_nu: 4.0,
            correlation_m: 1.25,
            sensor_redundancy: 5.0,
            model_prior_ut: [0.25, 0.35],
            model_floor_ut: 0.01,
            noise_smoothing: 0.02,
            spread_smoothing_m: 2.0,
            gain_range: [0.6, 1.6],
            gain_smoothing: 0.05,
            gain_sigma_m: 1.0,
            gain_min_power_ut2: 0.01,
            strong_field_ut: 150.0,
        }
    }
}

/// The global search of a cold start and of a recovery, and the decoys that tell a true match from a chance one.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SearchConfig {
    /// The global search's window lasts at least this long, s: the field is low-passed at 7 Hz
    /// (the field filter), so at 60 m/s a 30 m window holds 0.5 s, about seven independent
    /// values, and a chance match somewhere on the network beats the true place; 2.5 s holds
    /// 35 at any speed.
    pub window_s: f64,
    /// The global search's grid of places, m (its best candidates are refined to 0.5 m). The
    /// field is low-passed at 7 Hz and the map built from survey runs at 12-20 m/s, so it
    /// changes over 2-3 m, but a 2 m grid took the median distance to a cold start's lock from
    /// 34 to 56 m on seeds 1-3 of the simulated railway, for a search 1.6 times as fast.
    pub step_m: f64,
    /// The slowest speed the global search tries, m/s (below it a window of `field.window_m` spans
    /// more than the bins kept).
    pub min_speed_mps: f64,
    /// For this long after leaving a stop the IMU bounds the global search's speeds, s.
    pub after_stop_s: f64,
    /// What the IMU's speed since a stop may be wrong by, m/s (a bias error of 0.03 m/s² over
    /// a minute, and margin).
    pub stop_speed_slack_mps: f64,
    /// After a stop, the global search waits for this much travel (the IMU's), m.
    pub after_stop_m: f64,
    /// Places of the network a window is also compared at, every `search.decoy_every` updates, for
    /// `status.plausible`.
    pub decoys: usize,
    /// The decoys are scored every this many updates (9 m), smoothed as if every update had
    /// scored them: random places of a large network miss every cache, and on the 10 km network
    /// scoring them at each update took a third of the tracker's time.
    pub decoy_every: u32,
    /// The weight of the particles a global search injects into a running filter.
    pub injected: f64,
    /// On a network with more track than this, m, the global search looks only where an
    /// index of the map's signatures proposes (62 m segments of the PNI sensors' mean norm,
    /// hashed by their shape and looked up for each speed, the best-voted places checked on
    /// the whole measured signature; module `index`): checking every metre of a 314 km
    /// network took a minute per search. Below it every metre is checked: a search costs
    /// little there, and the index needs 160 m of travel before it proposes anything.
    pub index_above_m: f64,
}

impl Default for SearchConfig {
    fn default() -> Self {
        SearchConfig {
            window_s: 2.5,
            step_m: 1.0,
            min_speed_mps: 1.0,
            after_stop_s: 60.0,
            stop_speed_slack_mps: 2.0,
            after_stop_m: 20.0,
            decoys: 64,
            decoy_every: 3,
            injected: 0.01,
            index_above_m: 50_000.0,
        }
    }
}

/// When a place is held, named and let go (`track.csv`'s `status`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct StatusConfig {
    /// A match is plausible while its residual over the PNI sensors is below this share of
    /// the decoys' median: on the simulated railway (seed 11, two survey runs per route) a
    /// true match scores 0.14-0.26 (p10-p90 over its test runs' rows), on a region surveyed
    /// once (`msas-sim --seed 2 region --km 80`) 0.15-0.44, and a recording of another
    /// network (seed 977) 0.40 at its best (p1 0.42-0.49). Over all sensors the true place
    /// of the region scored up to 0.47 at its median, where the KMX62s' noise, not the field,
    /// fills the residual.
    pub plausible: f64,
    /// A place held (by the field or GNSS) stays plausible below this share: a single-run map
    /// of a car's lane matches less well than a railway's, and a recording that never passed
    /// `status.plausible` never gets here.
    pub plausible_held: f64,
    /// A place is held when its track's probability is this high ...
    pub locked: f64,
    /// ... and its 1-σ is below this, m.
    pub locked_sigma_m: f64,
    /// A place found by the field alone is taken once it has been plausible over this much
    /// travel, m.
    pub plausible_run_m: f64,
    /// A place found by the field alone is also taken, plausible by `status.plausible_held`,
    /// once this many global searches in a row, over the whole network, found their best
    /// match where the filter holds the train (within `status.agree_within_m`, moving the same
    /// way within 10 % of its speed) ...
    pub agree_searches: usize,
    /// ... over at least this much travel, m, and one of the searches' windows: the first and
    /// the last compared windows that share no bin, each with every place of the network. A
    /// chance match is the best of a network for one window, not for the next at the place
    /// the motion predicts; the true place stays best, though on a map surveyed once it
    /// matches the decoys' median less well than `status.plausible` asks (on the 314 km
    /// region, seed 1, at 10 m/s its ratio lay between 0.30 and 0.48 for minutes).
    pub agree_m: f64,
    /// See `status.agree_searches`, m.
    pub agree_within_m: f64,
    /// A held place is let go after this many rows of doubt (1 s) ...
    pub unsure_rows: usize,
    /// ... once the train has also moved this far in doubt, m (a second at 15 m/s). Braking
    /// into a stop or leaving one, a window of 30 m spans ten seconds and more, over which the
    /// environment's field changes in time, and the true place matches hardly better than the
    /// decoys; the IMU carries the place over such metres.
    pub unsure_m: f64,
    /// A track is named once its probability is this high.
    pub named: f64,
    /// Particles this close to the median make the estimate, m.
    pub cluster_m: f64,
}

impl Default for StatusConfig {
    fn default() -> Self {
        StatusConfig {
            plausible: 0.33,
            plausible_held: 0.45,
            locked: 0.95,
            locked_sigma_m: 5.0,
            plausible_run_m: 25.0,
            agree_searches: 3,
            agree_m: 60.0,
            agree_within_m: 5.0,
            unsure_rows: 10,
            unsure_m: 15.0,
            named: 0.8,
            cluster_m: 25.0,
        }
    }
}

/// Which particles live and which make the estimate.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ParticlesConfig {
    /// A hypothesis' share of the particles while it is alive.
    pub min_share: f64,
    /// Below this weight a hypothesis dies.
    pub alive: f64,
    /// Particles on two tracks closer than this are at one place (the straight track and the
    /// branch just past a switch), m: half the narrowest distance between the centre lines of
    /// a double track (3.5 m on old European lines; 4.0 m on new ones and in the simulator).
    pub same_place_m: f64,
    /// ... when a route over the graph this short joins them, m: a switch behind, not a bridge.
    pub branch_route_m: f64,
    /// How far past a track's last coordinate a buffer stop may lie, m: the survey's geometry
    /// is good to a few metres.
    pub end_slack_m: f64,
    /// How far a magnetic window may reach behind a buffer stop, m: the IMU's drift over a
    /// window after a long stop (an uncorrected 0.005 m/s² over 45 s).
    pub window_end_slack_m: f64,
}

impl Default for ParticlesConfig {
    fn default() -> Self {
        ParticlesConfig {
            min_share: 0.05,
            alive: 1e-4,
            same_place_m: 1.75,
            branch_route_m: 100.0,
            end_slack_m: 2.0,
            window_end_slack_m: 5.0,
        }
    }
}

/// When the train is judged to stand.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct StandstillConfig {
    /// The IMU's forward force varies less than this while the train stands, m/s² (1 σ over
    /// 0.5 s): a standing car body's auxiliaries shake it by about 0.015 (with the Xsens's own
    /// noise, 0.017 measured on the simulated railway), a moving train by 0.1-0.3 (rail joints,
    /// track irregularity) and a car on a road by 0.05 or more.
    pub accel_mps2: f64,
    /// A GNSS speed above this in the last `standstill.gnss_veto_s` says the train moves, whatever
    /// the IMU says, m/s.
    pub gnss_mps: f64,
    /// See `standstill.gnss_mps`, s.
    pub gnss_veto_s: f64,
    /// Without an IMU: the field norm of the quietest quarter of the sensors, 50 ms means,
    /// varies less than this over 0.5 s, µT. Conservative: where the environment's interference
    /// is as strong as the simulator's TRAIN world (0.09 µT RMS) a standing train is not told
    /// from a slow one by the field, and the filter goes on with its speed's random walk.
    pub field_ut: f64,
}

impl Default for StandstillConfig {
    fn default() -> Self {
        StandstillConfig {
            accel_mps2: 0.03,
            gnss_mps: 0.5,
            gnss_veto_s: 1.5,
            field_ut: 0.04,
        }
    }
}
