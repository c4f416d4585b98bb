//! Where a recording's train was on the network, from its GNSS: the fixes map-matched onto the
//! track graph by a hidden Markov model over candidate track positions (Newson & Krumm 2009:
//! the emission a Gaussian of the distance to the track, the transition an exponential of how
//! much the route distance over the graph differs from the straight distance between fixes),
//! then every moment between two matched fixes placed on the route that joins them, by the
//! distance travelled (GNSS speed, or across a long gap such as a tunnel the IMU's speed, its
//! drift a line fitted to the GNSS speeds either side), with how far each place may be off.

use msas_mcap::messages::{GnssVelocity, LocationFix, Vector3};
use msas_mcap::topics::{sensor_topic, SensorKind, GNSS_FIX, GNSS_VELOCITY};
use msas_mcap::RawMessage;
use msas_mcap::Recording;

use super::{Network, Place, STANDARD_GRAVITY_MPS2};
use crate::core::geo::LatLon;
use crate::error::{decode, Result};
/// Placements with the gradient taken out of the IMU at the place found before: at most this
/// many, until no place moves by more than [`GRADE_SETTLED_M`]. Each pass takes out the
/// gradient where the one before put the train, and a train misplaced by tens of metres on a
/// vertical curve (10 km radius: 0.1 ‰ per metre) feels the wrong gradient; in a 5 km tunnel
/// the passes settle within 5-15.
const GRADE_PASSES: usize = 40;
/// The largest move between two passes at which the placement has settled, m.
const GRADE_SETTLED_M: f64 = 0.005;

/// Fixes farther than this from every track match nothing, m.
pub const CANDIDATE_M: f64 = 20.0;
/// The log-likelihood price of a transition that no route explains.
const RESTART: f64 = 25.0;
/// Gaps between fixes longer than this are bridged with the IMU's speed, s.
const LONG_GAP_S: f64 = 3.0;
/// Before and after such a gap, the GNSS speeds over this long fix the IMU's drift, s: long
/// enough to average 30 of a receiver's speeds at 1 Hz, short enough that the train's
/// accelerometer bias stays what it was.
const SPEED_FIT_S: f64 = 30.0;
/// A receiver's speed error where one speed alone pins an end of a gap, m/s (a survey
/// receiver's 0.02 m/s, and the car body's vibration in the IMU's integral beside it).
const PINNED_SPEED_SIGMA_MPS: f64 = 0.04;
/// The accelerometer's velocity random walk, m/s/√s: the Xsens MTi-1's noise density of
/// 120 µg/√Hz (its datasheet) is 0.0012 m/s²/√Hz.
pub const VELOCITY_RANDOM_WALK: f64 = 0.0012;
/// Step of a [`Timeline`], ns.
pub const TIMELINE_STEP_NS: u64 = 10_000_000;

/// What a recording says about the train's motion: GNSS fixes and speeds, the IMU's
/// along-track specific force.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Motion {
    /// Fix times, ns, and positions.
    pub fixes: Vec<(u64, LatLon)>,
    /// GNSS speed over ground: times, ns, and m/s.
    pub speeds: Vec<(u64, f64)>,
    /// The IMU's forward specific force: times, ns, and m/s² (empty without an IMU).
    pub accel: Vec<(u64, f64)>,
}

/// The part of a `msas.Imu` message the placement needs; the rest is skipped while parsing.
#[derive(Debug, serde::Deserialize)]
struct AccelOnly {
    accel: Vector3,
}

impl Motion {
    /// The topics a [`Motion`] is read from: `/gnss/fix`, `/gnss/velocity` and the first IMU
    /// element's `imu`.
    pub fn topics(recording: &Recording) -> Vec<String> {
        let mut topics = vec![GNSS_FIX.to_owned(), GNSS_VELOCITY.to_owned()];
        topics.extend(
            (recording.elements(SensorKind::Imu).into_iter())
                .take(1)
                .map(|e| sensor_topic(e, SensorKind::Imu)),
        );
        topics
    }

    /// Reads those topics in one pass.
    pub fn read(recording: &Recording) -> Result<Self> {
        let topics = Motion::topics(recording);
        let refs: Vec<&str> = topics.iter().map(String::as_str).collect();
        let mut out = Motion::default();
        let mut messages = recording.raw_messages(&refs)?;
        let path = recording.path().to_path_buf();
        while let Some(m) = messages.next_raw()? {
            out.take(&path, &m)?;
        }
        Ok(out)
    }

    /// Takes one message of [`Motion::topics`] (a message of any other topic is taken for
    /// the IMU's, so the caller sorts them first).
    pub fn take(&mut self, path: &std::path::Path, m: &RawMessage<'_>) -> Result<()> {
        match &**m.topic {
            GNSS_FIX => {
                let f: LocationFix = decode(path, m)?;
                self.fixes.push((m.log_time_ns, LatLon::from(&f)));
            }
            GNSS_VELOCITY => {
                let v: GnssVelocity = decode(path, m)?;
                self.speeds.push((m.log_time_ns, v.speed_mps));
            }
            _ => {
                let imu: AccelOnly = decode(path, m)?;
                self.accel.push((m.log_time_ns, imu.accel.x));
            }
        }
        Ok(())
    }

    /// GNSS speed at `t`, linearly interpolated (the nearest outside the fixes).
    pub fn speed_at(&self, t_ns: u64) -> Option<f64> {
        interpolate(&self.speeds, t_ns)
    }
}

fn interpolate(series: &[(u64, f64)], t_ns: u64) -> Option<f64> {
    let i = series.partition_point(|(t, _)| *t <= t_ns);
    match (i.checked_sub(1).map(|k| series[k]), series.get(i)) {
        (Some(a), Some(b)) if b.0 > a.0 => {
            let f = (t_ns - a.0) as f64 / (b.0 - a.0) as f64;
            Some(a.1 + f * (b.1 - a.1))
        }
        (Some(a), _) => Some(a.1),
        (None, Some(b)) => Some(b.1),
        (None, None) => None,
    }
}

/// The map matching of fixes: the most likely place of each (None where no track is near
/// or the fix cannot be joined to its neighbours), Viterbi over candidates on every track.
pub fn match_fixes(
    network: &Network,
    fixes: &[(u64, [f64; 2])],
    sigma_m: f64,
) -> Vec<Option<Place>> {
    let mut out = vec![None; fixes.len()];
    // Per fix: candidates (place, log emission).
    let candidates: Vec<Vec<(Place, f64)>> = fixes
        .iter()
        .map(|(_, p)| {
            network
                .tracks
                .iter()
                .enumerate()
                .filter_map(|(i, t)| {
                    let q = t.project(*p);
                    (q.distance_m < CANDIDATE_M)
                        .then(|| ((i, q.along_m), -0.5 * (q.distance_m / sigma_m).powi(2)))
                })
                .collect()
        })
        .collect();
    // Chains of fixes that can be joined; each is decoded on its own.
    let mut start = 0;
    while start < fixes.len() {
        if candidates[start].is_empty() {
            start += 1;
            continue;
        }
        let mut score: Vec<f64> = candidates[start].iter().map(|c| c.1).collect();
        let mut back: Vec<Vec<usize>> = vec![vec![0; score.len()]];
        let mut k = start;
        while k + 1 < fixes.len() && !candidates[k + 1].is_empty() {
            let (t0, p0) = fixes[k];
            let (t1, p1) = fixes[k + 1];
            let straight = super::dist(p0, p1);
            let dt_s = (t1.saturating_sub(t0)) as f64 / 1e9;
            let beta = 2.0 + 0.5 * dt_s;
            let mut next = Vec::with_capacity(candidates[k + 1].len());
            let mut from = Vec::with_capacity(candidates[k + 1].len());
            for (q, emission) in &candidates[k + 1] {
                let mut best = (f64::NEG_INFINITY, 0);
                for (j, (p, _)) in candidates[k].iter().enumerate() {
                    let route = network.route_distance_m(*p, *q);
                    // A jump no track explains (a turn off the mapped lines, a receiver's
                    // glitch) costs a fixed price rather than being impossible.
                    let jump = ((route - straight).abs() / beta).min(RESTART);
                    let s = score[j] - if route.is_finite() { jump } else { RESTART };
                    if s > best.0 {
                        best = (s, j);
                    }
                }
                next.push(best.0 + emission);
                from.push(best.1);
            }
            if next.iter().all(|s| !s.is_finite()) {
                break;
            }
            score = next;
            back.push(from);
            k += 1;
        }
        let mut j = (0..score.len())
            .max_by(|&a, &b| score[a].total_cmp(&score[b]))
            .unwrap_or(0);
        for step in (0..back.len()).rev() {
            let fix = start + step;
            out[fix] = Some(candidates[fix][j].0);
            j = back[step][j];
        }
        start = k + 1;
    }
    out
}

/// A place and the direction of motion (+1 along `along_m`, −1 against it).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Placed {
    /// Track index.
    pub track: usize,
    /// Arc length, m.
    pub along_m: f64,
    /// +1 or −1.
    pub dir: f64,
}

/// Fixes further apart in time than this do not belong to one drive: the timeline, sized by
/// the time from its first fix to its last, keeps the longest run of fixes without such a gap,
/// so that one mis-dated fix (a receiver's week rollover) cannot stretch it to years.
pub const MAX_FIX_GAP_NS: u64 = 30 * 60 * 1_000_000_000;

/// The longest stretch of time-ordered `fixes` with no gap over [`MAX_FIX_GAP_NS`].
fn longest_run<T>(fixes: Vec<(u64, T)>) -> Vec<(u64, T)> {
    let mut best = (0, 0);
    let mut start = 0;
    for i in 0..fixes.len() {
        if i > 0 && fixes[i].0.saturating_sub(fixes[i - 1].0) > MAX_FIX_GAP_NS {
            start = i;
        }
        if i + 1 - start > best.1 - best.0 {
            best = (start, i + 1);
        }
    }
    fixes
        .into_iter()
        .skip(best.0)
        .take(best.1 - best.0)
        .collect()
}

/// Every [`TIMELINE_STEP_NS`] from the first to the last matched fix: where the train was.
#[derive(Debug, Clone, PartialEq)]
pub struct Timeline {
    /// Time of the first entry, ns.
    pub start_ns: u64,
    /// The entries (None where the fixes around could not be joined).
    pub places: Vec<Option<Placed>>,
    /// The matched fixes: time, place.
    pub matched: Vec<(u64, Place)>,
    /// The gaps between fixes that the IMU bridged, in time order.
    pub gaps: Vec<Bridge>,
}

/// A gap between matched fixes that the IMU's speed bridged (a tunnel).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Bridge {
    /// The fix before, ns.
    pub from_ns: u64,
    /// The fix after, ns.
    pub to_ns: u64,
    /// Variance of the fitted drift's slope ([`imu_drift`]), (m/s²)².
    pub slope_variance: f64,
}

impl Timeline {
    /// Places the train at every step between matched fixes.
    pub fn new(network: &Network, motion: &Motion, sigma_m: f64) -> Self {
        let plane: Vec<(u64, [f64; 2])> = motion
            .fixes
            .iter()
            .map(|(t, f)| (*t, network.to_plane(*f)))
            .collect();
        let places = match_fixes(network, &plane, sigma_m);
        let matched: Vec<(u64, Place)> = plane
            .iter()
            .zip(&places)
            .filter_map(|((t, _), p)| p.map(|p| (*t, p)))
            .collect();
        let matched = longest_run(matched);
        let Some((&(first, _), &(last, _))) = matched.first().zip(matched.last()) else {
            return Timeline {
                start_ns: 0,
                places: Vec::new(),
                matched,
                gaps: Vec::new(),
            };
        };
        let steps = ((last - first) / TIMELINE_STEP_NS + 1) as usize;
        // The IMU's velocity change since the start, at every step.
        let (mut out, mut gaps) = place_between(
            network,
            motion,
            &matched,
            &integrate_accel(&motion.accel, first, steps),
            first,
            steps,
        );
        // Where the network gives the rails' heights, the gradient's share of gravity is
        // taken out of the IMU's forward force at the place found, and the train placed
        // again: a gradient that changes inside a tunnel would otherwise misplace it by
        // metres (a change of 10 ‰ is 0.1 m/s²).
        // Each pass places the gradient better, and with it the train, until the places
        // settle (the first is off by as much as the gradient misplaced the run: hundreds
        // of metres in a 5 km tunnel, each pass taking out about 60 % of what is left).
        let graded =
            network.tracks.iter().any(|t| t.heights_m.is_some()) && !motion.accel.is_empty();
        for _ in 0..if graded { GRADE_PASSES } else { 0 } {
            let timeline = Timeline {
                start_ns: first,
                places: out,
                matched: Vec::new(),
                gaps: Vec::new(),
            };
            let level: Vec<(u64, f64)> = motion
                .accel
                .iter()
                .map(|&(t, a)| {
                    let g = timeline
                        .at(t)
                        .map_or(0.0, |p| p.dir * network.tracks[p.track].grade(p.along_m));
                    (t, a - STANDARD_GRAVITY_MPS2 * g)
                })
                .collect();
            let (next, next_gaps) = place_between(
                network,
                motion,
                &matched,
                &integrate_accel(&level, first, steps),
                first,
                steps,
            );
            let moved_m = next
                .iter()
                .zip(&timeline.places)
                .filter_map(|(a, b)| match (a, b) {
                    // A step beside a switch may change track between passes.
                    (Some(a), Some(b)) if a.track == b.track => Some((a.along_m - b.along_m).abs()),
                    _ => None,
                })
                .fold(0.0, f64::max);
            (out, gaps) = (next, next_gaps);
            if moved_m <= GRADE_SETTLED_M {
                break;
            }
        }
        Timeline {
            start_ns: first,
            places: out,
            matched,
            gaps,
        }
    }

    /// How far the placement at `t` may lie from the true place, m (1 σ), where the IMU
    /// alone placed the train: 0 between fixes a second apart (the receiver's own error is
    /// the map matching's), None outside the fixes. Across a gap from `t₀` to `t₁`, with
    /// `a = t − t₀`, `b = t₁ − t`, `T = a + b`, two errors of the speed add up ([`imu_drift`]
    /// fits a straight line to the IMU's drift, and the distance is scaled to the route's
    /// length, which takes out any constant speed error):
    /// * the fitted line's slope, of variance `V` from the fit, tilts the speed and puts the
    ///   train `slope · a b / 2` off;
    /// * the accelerometer's white noise, a random walk of the velocity of intensity `q`
    ///   ([`VELOCITY_RANDOM_WALK`]), pinned at both ends in speed and in distance, leaves
    ///   `q a b / √(12 T)` (the variance of an integrated Brownian bridge, itself pinned).
    ///
    /// Both grow with the square of the time in the middle: a survey that crossed a 5 km
    /// tunnel at 15 m/s lies about half a metre off there, one that crossed 1.3 km a tenth.
    pub fn imu_sigma_m(&self, t_ns: u64) -> Option<f64> {
        let (first, last) = (self.matched.first()?.0, self.matched.last()?.0);
        if t_ns < first || t_ns > last {
            return None;
        }
        let i = self.gaps.partition_point(|g| g.to_ns < t_ns);
        let Some(gap) = self.gaps.get(i).filter(|g| g.from_ns <= t_ns) else {
            return Some(0.0);
        };
        let a = (t_ns - gap.from_ns) as f64 / 1e9;
        let b = (gap.to_ns - t_ns) as f64 / 1e9;
        let ab = a * b;
        let span_s = (a + b).max(1e-9);
        Some(
            (gap.slope_variance * ab * ab / 4.0
                + VELOCITY_RANDOM_WALK * VELOCITY_RANDOM_WALK * ab * ab / (12.0 * span_s))
                .sqrt(),
        )
    }

    /// Where the train was at `t` (the nearest step).
    pub fn at(&self, t_ns: u64) -> Option<Placed> {
        let i = t_ns.checked_sub(self.start_ns)? as f64 / TIMELINE_STEP_NS as f64;
        let k = i.floor() as usize;
        let a = (*self.places.get(k)?)?;
        match self.places.get(k + 1).copied().flatten() {
            Some(b) if b.track == a.track => {
                let f = i - k as f64;
                Some(Placed {
                    along_m: a.along_m + f * (b.along_m - a.along_m),
                    ..a
                })
            }
            _ => Some(a),
        }
    }
}

/// The place at every step between each pair of matched fixes: on the route that joins them,
/// by the distance travelled (the GNSS speed, or across a gap longer than [`LONG_GAP_S`] the
/// IMU's, `speed_change` its velocity change since `first` at every step, pinned to the GNSS
/// speeds at both ends).
fn place_between(
    network: &Network,
    motion: &Motion,
    matched: &[(u64, Place)],
    speed_change: &[f64],
    first: u64,
    steps: usize,
) -> (Vec<Option<Placed>>, Vec<Bridge>) {
    let mut out = vec![None; steps];
    let mut gaps = Vec::new();
    for w in matched.windows(2) {
        let ((t0, p0), (t1, p1)) = (w[0], w[1]);
        let legs = network.route(p0, p1);
        if legs.is_empty() {
            continue;
        }
        let total: f64 = legs.iter().map(|l| (l.2 - l.1).abs()).sum();
        let (i0, i1) = (
            ((t0 - first) / TIMELINE_STEP_NS) as usize,
            (((t1 - first) / TIMELINE_STEP_NS) as usize).min(steps - 1),
        );
        // Distance travelled at each step since t0, by the speed.
        let dt_s = TIMELINE_STEP_NS as f64 / 1e9;
        let gap_s = (t1 - t0) as f64 / 1e9;
        let imu = gap_s > LONG_GAP_S && !motion.accel.is_empty();
        // Across a long gap the IMU's velocity change, its drift a straight line in time
        // fitted to the GNSS speeds either side.
        let drift = imu.then(|| imu_drift(motion, speed_change, first, t0, t1));
        if let Some(d) = drift {
            gaps.push(Bridge {
                from_ns: t0,
                to_ns: t1,
                slope_variance: d.slope_variance,
            });
        }
        let mut travelled = Vec::with_capacity(i1 - i0 + 1);
        let mut c = 0.0;
        for i in i0..=i1 {
            travelled.push(c);
            let t = first + i as u64 * TIMELINE_STEP_NS;
            let v = match drift {
                Some(d) => {
                    let since_s = (i - i0) as f64 * dt_s;
                    speed_change.get(i).copied().unwrap_or(0.0)
                        + d.at_t0_mps
                        + d.slope_mps2 * since_s
                }
                None => motion.speed_at(t).unwrap_or(0.0),
            };
            c += v.max(0.0) * dt_s;
        }
        let end = travelled.last().copied().unwrap_or(0.0);
        for (k, i) in (i0..=i1).enumerate() {
            let f = if end > 1e-6 {
                travelled[k] / end
            } else {
                (i - i0) as f64 / (i1 - i0).max(1) as f64
            };
            out[i] = Some(walk(&legs, f * total));
        }
    }
    (out, gaps)
}

/// The IMU's drift across a gap: the speed is `speed_change(t) + at_t0_mps + slope_mps2 (t −
/// t₀)`.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Drift {
    at_t0_mps: f64,
    slope_mps2: f64,
    /// Variance of `slope_mps2`, (m/s²)².
    slope_variance: f64,
}

/// The line that turns the IMU's velocity change since `first` (`speed_change`, every
/// [`TIMELINE_STEP_NS`]) into the speed across the gap from `t0` to `t1`: the least-squares
/// fit of `GNSS speed − speed_change` over [`SPEED_FIT_S`] before `t0` and after `t1` (the
/// accelerometer's bias is the slope), each side weighing the same. Pinned to one speed at
/// each end instead, the receiver's noise there (0.02 m/s for a survey receiver) and the car
/// body's vibration in the integrated force (a few cm/s at 1-2 Hz) tilted the whole gap's
/// speed: in a tunnel of 5 km at 15 m/s, survey runs lay 1.4-3.7 m off in the middle. The
/// slope's variance comes from the fit's residuals. With no speed on one side the line is
/// pinned at the speeds at `t0` and `t1`, its slope as uncertain as
/// [`PINNED_SPEED_SIGMA_MPS`] at each end makes it.
fn imu_drift(motion: &Motion, speed_change: &[f64], first: u64, t0: u64, t1: u64) -> Drift {
    let window_ns = (SPEED_FIT_S * 1e9) as u64;
    let change_at = |t: u64| -> Option<f64> {
        let k = ((t.checked_sub(first)?) as f64 / TIMELINE_STEP_NS as f64).round() as usize;
        speed_change.get(k).copied()
    };
    // (t − t0 in s, GNSS speed − IMU change) on either side of the gap.
    let side = |from: u64, to: u64| -> Vec<(f64, f64)> {
        let lo = motion.speeds.partition_point(|(t, _)| *t < from);
        let hi = motion.speeds.partition_point(|(t, _)| *t <= to);
        motion.speeds[lo..hi]
            .iter()
            .filter_map(|&(t, v)| {
                let c = change_at(t)?;
                Some(((t as f64 - t0 as f64) / 1e9, v - c))
            })
            .collect()
    };
    let before = side(t0.saturating_sub(window_ns), t0);
    let after = side(t1, t1.saturating_add(window_ns));
    let gap_s = ((t1 - t0) as f64 / 1e9).max(1e-9);
    let pinned = || {
        let y0 = motion.speed_at(t0).unwrap_or(0.0) - change_at(t0).unwrap_or(0.0);
        let y1 = motion.speed_at(t1).unwrap_or(0.0) - change_at(t1).unwrap_or(0.0);
        Drift {
            at_t0_mps: y0,
            slope_mps2: (y1 - y0) / gap_s,
            slope_variance: 2.0 * (PINNED_SPEED_SIGMA_MPS / gap_s).powi(2),
        }
    };
    if before.len() < 2 || after.len() < 2 {
        return pinned();
    }
    // Weighted least squares, y = a + b x, w = 1/n on each side.
    let weighted = || {
        let w = [1.0 / before.len() as f64, 1.0 / after.len() as f64];
        [&before, &after]
            .into_iter()
            .zip(w)
            .flat_map(|(points, w)| points.iter().map(move |&(x, y)| (w, x, y)))
    };
    let (mut sw, mut sx, mut sy, mut sxx, mut sxy) = (0.0, 0.0, 0.0, 0.0, 0.0);
    for (w, x, y) in weighted() {
        sw += w;
        sx += w * x;
        sy += w * y;
        sxx += w * x * x;
        sxy += w * x * y;
    }
    let det = sw * sxx - sx * sx;
    if det.abs() < 1e-9 {
        return pinned();
    }
    let slope = (sw * sxy - sx * sy) / det;
    let at_t0 = (sy - slope * sx) / sw;
    // The slope's variance, σ² Σ w² (x − x̄)² / (Σ w (x − x̄)²)², σ² from the residuals.
    let mean_x = sx / sw;
    let n = (before.len() + after.len()) as f64;
    let (mut r2, mut num, mut den) = (0.0, 0.0, 0.0);
    for (w, x, y) in weighted() {
        let r = y - at_t0 - slope * x;
        r2 += r * r;
        num += w * w * (x - mean_x).powi(2);
        den += w * (x - mean_x).powi(2);
    }
    let residual_variance = r2 / (n - 2.0).max(1.0);
    Drift {
        at_t0_mps: at_t0,
        slope_mps2: slope,
        slope_variance: residual_variance * num / (den * den).max(1e-300),
    }
}

/// The place `d` metres along a route of legs.
fn walk(legs: &[(usize, f64, f64)], d: f64) -> Placed {
    let mut rest = d;
    for (i, &(track, from, to)) in legs.iter().enumerate() {
        let len = (to - from).abs();
        let dir = if to >= from { 1.0 } else { -1.0 };
        if rest <= len || i + 1 == legs.len() {
            return Placed {
                track,
                along_m: from + dir * rest.min(len),
                dir,
            };
        }
        rest -= len;
    }
    Placed {
        track: 0,
        along_m: 0.0,
        dir: 1.0,
    }
}

/// The integral of the forward specific force at `steps` steps from `first`, m/s.
fn integrate_accel(accel: &[(u64, f64)], first: u64, steps: usize) -> Vec<f64> {
    let mut out = vec![0.0; steps];
    let mut k = accel.partition_point(|(t, _)| *t < first);
    let mut v = 0.0;
    let mut last_t = first;
    for (i, slot) in out.iter_mut().enumerate() {
        let t = first + i as u64 * TIMELINE_STEP_NS;
        while k < accel.len() && accel[k].0 <= t {
            v += accel[k].1 * (accel[k].0.saturating_sub(last_t)) as f64 / 1e9;
            last_t = accel[k].0;
            k += 1;
        }
        *slot = v;
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_fix_dated_years_away_does_not_stretch_the_timeline() {
        let minute = 60_000_000_000u64;
        let mut fixes: Vec<(u64, u8)> = (0..10).map(|k| (1_000 * minute + k * minute, 0)).collect();
        // A week rollover: 1024 weeks earlier.
        fixes.insert(0, (5, 1));
        fixes.push((1_000 * minute + 200 * minute, 2));
        let kept = longest_run(fixes);
        assert_eq!(kept.len(), 10);
        assert!(kept.iter().all(|(_, tag)| *tag == 0));
    }
    use crate::network::tests::two_tracks;

    #[test]
    fn a_run_over_the_crossover_is_matched_to_a_then_x_then_b() {
        let n = two_tracks();
        // 10 m/s: A up to 100 m, the crossover, B; fixes 1.8 m off toward the other track
        // near the switch, where a nearest-track rule would jump.
        let mut fixes = Vec::new();
        for k in 0..25 {
            let e = 10.0 * k as f64;
            let north = if e < 100.0 {
                0.0
            } else if e < 140.0 {
                -(e - 100.0) / 10.0
            } else {
                -4.0
            };
            let bias = if (60.0..100.0).contains(&e) {
                -1.8
            } else {
                0.0
            };
            fixes.push((k as u64 * 1_000_000_000, [e, north + bias]));
        }
        let m = match_fixes(&n, &fixes, 1.0);
        for (k, place) in m.iter().enumerate() {
            let e = 10.0 * k as f64;
            let track = place.map(|p| p.0);
            match e {
                e if e < 100.0 => assert_eq!(track, Some(0), "fix {k}: {m:?}"),
                // The ends of X lie on two tracks at once.
                100.0 | 140.0 => assert!(track.is_some(), "fix {k}: {m:?}"),
                e if e < 140.0 => assert_eq!(track, Some(2), "fix {k}: {m:?}"),
                _ => assert_eq!(track, Some(1), "fix {k}: {m:?}"),
            }
        }
    }

    #[test]
    fn a_tunnel_between_fixes_is_bridged_on_the_route_by_the_imu() {
        let n = two_tracks();
        // 10 m/s on A from 0 to 80 m (fixes), then 12 s without GNSS, then B from 200 m.
        let mut motion = Motion::default();
        for k in 0..=8u64 {
            let t = k * 1_000_000_000;
            motion.fixes.push((t, n.to_geodetic((0, 10.0 * k as f64))));
            motion.speeds.push((t, 10.0));
        }
        for k in 20..=25u64 {
            let t = k * 1_000_000_000;
            let along = 80.0 + 10.0 * (k - 8) as f64 - n.tracks[2].length_m() + 40.0;
            motion.fixes.push((t, n.to_geodetic((1, along))));
            motion.speeds.push((t, 10.0));
        }
        // The IMU reads 0.05 m/s² too much: its drift is taken out.
        for k in 0..=25_00u64 {
            motion.accel.push((k * 10_000_000, 0.05));
        }
        let timeline = Timeline::new(&n, &motion, 1.0);
        let mid = timeline.at(12_000_000_000).unwrap();
        // 40 m after 80 m on A at 12 s: 20 m past the switch at 100 m, on X.
        assert_eq!(mid.track, 2, "{mid:?}");
        assert!((mid.along_m - 20.0).abs() < 0.5, "{mid:?}");
        let later = timeline.at(18_000_000_000).unwrap();
        assert_eq!(later.track, 1);
        assert_eq!(later.dir, 1.0);
        // 4 s after the fix at 8 s and 8 s before the one at 20 s, with exact speeds either
        // side: only the accelerometer's noise, q·4·8/√(12·12); at a fix, none; outside the
        // fixes, nothing to say.
        let sigma = timeline.imu_sigma_m(12_000_000_000).unwrap();
        let expected = VELOCITY_RANDOM_WALK * 32.0 / 144f64.sqrt();
        assert!(
            (sigma - expected).abs() < 1e-6,
            "{sigma} against {expected}"
        );
        assert_eq!(timeline.imu_sigma_m(5_000_000_000), Some(0.0));
        assert_eq!(timeline.imu_sigma_m(26_000_000_000), None);
    }

    /// A straight track of 7 km with a train at 15 m/s: fixes for 60 s, a tunnel of 340 s,
    /// fixes again; the receiver's speeds alternate ±0.03 m/s around the truth and the one
    /// just before the tunnel is high, the one just after low; the IMU reads 0.03 m/s² too
    /// much.
    fn noisy_portals() -> (Network, Motion) {
        let points = (0..=700).map(|k| [10.0 * f64::from(k), 0.0]).collect();
        let network = Network::from_tracks(
            [48.0, 11.0],
            vec![super::super::TrackLine::new("A".into(), points)],
        );
        let mut motion = Motion::default();
        for k in (0..=60u64).chain(400..=460) {
            let t = k * 1_000_000_000;
            motion
                .fixes
                .push((t, network.to_geodetic((0, 15.0 * k as f64))));
            let noise = if k % 2 == 0 { 0.03 } else { -0.03 };
            motion.speeds.push((t, 15.0 + noise));
        }
        for k in 0..=46_000u64 {
            motion.accel.push((k * 10_000_000, 0.03));
        }
        (network, motion)
    }

    #[test]
    fn noisy_speeds_at_the_portals_do_not_tilt_a_long_tunnel() {
        let (network, motion) = noisy_portals();
        let timeline = Timeline::new(&network, &motion, 1.0);
        // Pinned to the one speed at each end, the 0.06 m/s between them would tilt the
        // speed and put the middle 0.06·340/8 = 2.6 m off.
        let mid = timeline.at(230_000_000_000).unwrap();
        let error = mid.along_m - 15.0 * 230.0;
        assert!(error.abs() < 0.2, "{error} m off in the middle");
        // The σ says what the fit leaves: the alternating speeds' scatter over 30 s on each
        // side, and the accelerometer's noise.
        let sigma = timeline.imu_sigma_m(230_000_000_000).unwrap();
        let noise_only = VELOCITY_RANDOM_WALK * 170.0 * 170.0 / (12.0f64 * 340.0).sqrt();
        assert!(sigma > noise_only && sigma < 2.0, "σ {sigma} m");
        assert!(error.abs() < 2.0 * sigma, "{error} m off, σ {sigma} m");
    }

    /// One straight 3 km track over a summit: level to 1 000 m, +10 ‰ to 1 500 m, −10 ‰ to
    /// 2 000 m, level after; its heights given or not.
    fn summit(heights: bool) -> Network {
        let grade = |x: f64| match x {
            x if (1000.0..1500.0).contains(&x) => 0.01,
            x if (1500.0..2000.0).contains(&x) => -0.01,
            _ => 0.0,
        };
        let mut h = 0.0;
        let mut points = Vec::new();
        let mut height = Vec::new();
        for k in 0..=300 {
            let x = 10.0 * f64::from(k);
            points.push([x, 0.0]);
            height.push(h);
            h += 10.0 * grade(x + 5.0);
        }
        let a =
            super::super::TrackLine::with_heights("A".into(), points, heights.then_some(height));
        Network::from_tracks([48.0, 11.0], vec![a])
    }

    #[test]
    fn a_gradient_that_changes_in_a_tunnel_is_taken_out_of_the_imu_where_the_heights_are_known() {
        // 15 m/s throughout; fixes to 600 m and from 2 400 m; between them, 120 s in a tunnel
        // with only the IMU, which feels g·sin θ over the summit.
        let speed = 15.0;
        let along_at = |t_s: f64| speed * t_s;
        let motion = |network: &Network| {
            let mut motion = Motion::default();
            for k in 0..=200u64 {
                let along = along_at(k as f64);
                if along <= 600.0 || along >= 2400.0 {
                    let t = k * 1_000_000_000;
                    motion.fixes.push((t, network.to_geodetic((0, along))));
                    motion.speeds.push((t, speed));
                }
            }
            for k in 0..=20_000u64 {
                let t_s = k as f64 / 100.0;
                let along = along_at(t_s);
                let force = STANDARD_GRAVITY_MPS2 * summit(true).tracks[0].grade(along);
                motion.accel.push((k * 10_000_000, force));
            }
            motion
        };
        let worst = |network: &Network| {
            let timeline = Timeline::new(network, &motion(network), 1.0);
            (40..160)
                .map(|k| {
                    let t = k as u64 * 1_000_000_000;
                    (timeline.at(t).unwrap().along_m - along_at(k as f64)).abs()
                })
                .fold(0.0, f64::max)
        };
        let known = worst(&summit(true));
        let unknown = worst(&summit(false));
        // The summit's 0.1 m/s² over 33 s each way would misplace the run by tens of metres;
        // with the heights the IMU's force is the train's acceleration again.
        assert!(known < 0.3, "{known} m off with the heights");
        assert!(unknown > 10.0, "{unknown} m off without them");
    }
}
