//! An index of the map's signatures, so that a global search on a large network looks at a
//! few places instead of every metre of every track.
//!
//! The signature is the mean of the PNI sensors' norms along the track: the array is
//! symmetric, so the mean is the same whichever way the train faces. Its turning points with
//! a swing of at least [`SignatureIndex::swing_ut`] (a zigzag: alternately a maximum and a
//! minimum, each that far from the last) are the same sequence whether the field is read along
//! the track in metres or, by a train, in seconds: a change of speed moves them, it does not
//! make or remove one. Five turning points in a row make a descriptor: the four distances
//! between them, each on a logarithmic scale of [`STEP_RATIO`] (and the kind of the first).
//! The map's descriptors are stored for both directions of travel, each under its own
//! quantisation and the nearest neighbouring one of every distance, so that a measured
//! distance near the edge of a step still finds it.
//!
//! A query takes the measured turning points in time, places them in metres for each speed
//! the train may have (the IMU's velocity changes give the shape of the speed over the
//! window, the speed now scales it), and looks the descriptors up. Every hit says where the
//! train is now, which way it moves and how fast; hits that agree (same track, within
//! [`VOTE_CELL_M`], same direction and speed band) from different descriptors are votes for
//! one place. The best-voted places go to the search's residual, which decides.

use std::collections::HashMap;

/// The descriptors' distances are quantised on this ratio (a step of 25 %).
const STEP_RATIO: f64 = 1.25;
/// Turning points per descriptor.
const POINTS: usize = 5;
/// Distances below this are not a descriptor's (a turning point read twice), m.
const MIN_GAP_M: f64 = 0.75;
/// Hits within this along the track vote for one place, m.
const VOTE_CELL_M: f64 = 10.0;
/// Map cells averaged into the signature's samples (1 m at the map's 0.25 m).
pub(crate) const SMOOTH_CELLS: usize = 4;
/// The signature is smoothed over this many of its 1 m samples, the measured one alike (in
/// metres, for each speed tried): the field's finest structure (objects a metre deep) turns
/// every 3-4 m, where a turning point found a metre off, as a train's 50 ms bins at 20-30 m/s
/// and the survey's low-pass place them, changes a distance by a third.
const SMOOTH_M: usize = 6;
/// The turning points' mean distance the swing is chosen for, m.
const POINT_SPACING_M: f64 = 12.0;
/// The measured path a query looks back over, m.
const QUERY_M: f64 = 600.0;

/// One descriptor of the map, under a key.
#[derive(Debug, Clone, Copy)]
struct Entry {
    track: u32,
    /// The descriptor's last turning point in the order of travel, m along the track.
    along_m: f32,
    /// The direction of travel along the track, +1 or −1.
    motion: i8,
}

/// A place the index proposes: where the train is now, which way it moves along the track
/// and how fast, and how many descriptors voted for it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Proposal {
    pub track: usize,
    pub along_m: f64,
    pub motion: f64,
    pub speed_mps: f64,
    pub votes: usize,
}

/// The index of a map's signatures.
#[derive(Debug, Default)]
pub(crate) struct SignatureIndex {
    /// The least swing of a turning point, µT.
    pub swing_ut: f32,
    entries: HashMap<u64, Vec<Entry>>,
    /// Descriptors indexed (before the neighbouring keys).
    pub descriptors: usize,
}

/// The turning points of a signature (a zigzag of swing `h`): (place, value), alternately
/// maxima and minima. A NaN breaks the sequence: the points before it are kept, and a new
/// sequence starts after it (returned as separate runs).
pub(crate) fn zigzag(samples: &[(f64, f32)], h: f32) -> Vec<Vec<(f64, f32)>> {
    let mut runs = Vec::new();
    let mut out: Vec<(f64, f32)> = Vec::new();
    // Looking for: 0 either, 1 a maximum, −1 a minimum.
    let mut looking = 0i8;
    let mut hi = (0.0, f32::NEG_INFINITY);
    let mut lo = (0.0, f32::INFINITY);
    for &(x, v) in samples {
        if !v.is_finite() {
            if out.len() >= POINTS {
                runs.push(std::mem::take(&mut out));
            }
            out.clear();
            looking = 0;
            hi = (0.0, f32::NEG_INFINITY);
            lo = (0.0, f32::INFINITY);
            continue;
        }
        match looking {
            1 => {
                if v > hi.1 {
                    hi = (x, v);
                } else if hi.1 - v >= h {
                    out.push(hi);
                    looking = -1;
                    lo = (x, v);
                }
            }
            -1 => {
                if v < lo.1 {
                    lo = (x, v);
                } else if v - lo.1 >= h {
                    out.push(lo);
                    looking = 1;
                    hi = (x, v);
                }
            }
            _ => {
                if v > hi.1 {
                    hi = (x, v);
                }
                if v < lo.1 {
                    lo = (x, v);
                }
                if v - lo.1 >= h && lo.0 < x {
                    out.push(lo);
                    looking = 1;
                    hi = (x, v);
                } else if hi.1 - v >= h && hi.0 < x {
                    out.push(hi);
                    looking = -1;
                    lo = (x, v);
                }
            }
        }
    }
    if out.len() >= POINTS {
        runs.push(out);
    }
    runs
}

/// The running mean of `values` over `width` samples (NaN where any is NaN).
fn smooth(values: &[f32], width: usize) -> Vec<f32> {
    let half = width / 2;
    let n = values.len();
    let mut sum = vec![0.0f64; n + 1];
    let mut bad = vec![0u32; n + 1];
    for (i, v) in values.iter().enumerate() {
        sum[i + 1] = sum[i] + if v.is_finite() { f64::from(*v) } else { 0.0 };
        bad[i + 1] = bad[i] + u32::from(!v.is_finite());
    }
    (0..n)
        .map(|i| {
            let (lo, hi) = (i.saturating_sub(half), (i + width - half).min(n));
            if bad[hi] > bad[lo] || hi <= lo {
                f32::NAN
            } else {
                ((sum[hi] - sum[lo]) / (hi - lo) as f64) as f32
            }
        })
        .collect()
}

/// A distance on the descriptors' scale (fractional step).
fn scale(d_m: f64) -> f64 {
    d_m.ln() / STEP_RATIO.ln()
}

/// The dimensions of a descriptor: four distances, then four swings.
const DIMS: usize = 2 * (POINTS - 1);

/// A swing on the descriptors' scale: half-octaves of the least swing.
fn swing_scale(swing_ut: f64, least_ut: f64) -> f64 {
    2.0 * (swing_ut / least_ut).log2()
}

/// A descriptor's fractional coordinates: the distances between its points (on
/// [`STEP_RATIO`]) and the sizes of its swings (half-octaves of the least swing).
fn coordinates(points: &[(f64, f32)], least_ut: f32) -> Option<[f64; DIMS]> {
    let mut out = [0.0; DIMS];
    for i in 0..POINTS - 1 {
        let d = (points[i + 1].0 - points[i].0).abs();
        if d < MIN_GAP_M {
            return None;
        }
        out[i] = scale(d);
        let a = f64::from((points[i + 1].1 - points[i].1).abs());
        out[POINTS - 1 + i] = swing_scale(a, f64::from(least_ut));
    }
    Some(out)
}

/// The key of a descriptor's quantised coordinates and the first point's kind (a minimum
/// first: 1): 5 bits per distance, 3 per swing.
fn key(steps: &[i32; DIMS], min_first: bool) -> Option<u64> {
    let mut k = u64::from(min_first);
    for (i, &s) in steps.iter().enumerate() {
        let (bits, lo) = if i < POINTS - 1 { (5, -2) } else { (3, 0) };
        // Distances of 0.75 m to 800 m: steps −2 to 29; swings up to 16 times the least.
        let s = u64::try_from(s - lo).ok().filter(|&s| s < (1 << bits) - 1)?;
        k = (k << bits) | s;
    }
    Some(k)
}

impl SignatureIndex {
    /// Indexes per track the signature `signature[track]` (one value every `spacing_m`, NaN
    /// where the map has none).
    pub fn new(signature: &[Vec<f32>], spacing_m: f64) -> Self {
        let smoothed: Vec<Vec<f32>> = signature.iter().map(|s| smooth(s, SMOOTH_M)).collect();
        // The swing: the least of a geometric ladder whose turning points lie
        // POINT_SPACING_M apart on average over (up to) the first 50 km of the network.
        let mut sample: Vec<(f64, f32)> = Vec::new();
        'fill: for s in &smoothed {
            for (i, v) in s.iter().enumerate() {
                if sample.len() as f64 * spacing_m >= 50_000.0 {
                    break 'fill;
                }
                sample.push((i as f64 * spacing_m, *v));
            }
            sample.push((0.0, f32::NAN));
        }
        let finite = sample.iter().filter(|p| p.1.is_finite()).count() as f64 * spacing_m;
        let mut swing_ut = 0.05f32;
        while swing_ut < 20.0 {
            let points: usize = zigzag(&sample, swing_ut).iter().map(Vec::len).sum();
            if points == 0 || finite / points as f64 >= POINT_SPACING_M {
                break;
            }
            swing_ut *= 1.1;
        }
        let mut index = SignatureIndex {
            swing_ut,
            entries: HashMap::new(),
            descriptors: 0,
        };
        for (track, s) in smoothed.iter().enumerate() {
            let samples: Vec<(f64, f32)> = (s.iter().enumerate())
                .map(|(i, v)| (i as f64 * spacing_m, *v))
                .collect();
            for run in zigzag(&samples, swing_ut) {
                for motion in [1i8, -1] {
                    let ordered: Vec<(f64, f32)> = if motion > 0 {
                        run.clone()
                    } else {
                        run.iter().rev().copied().collect()
                    };
                    for w in ordered.windows(POINTS) {
                        index.add(track, motion, w);
                    }
                }
            }
        }
        index
    }

    fn add(&mut self, track: usize, motion: i8, points: &[(f64, f32)]) {
        let Some(c) = coordinates(points, self.swing_ut) else {
            return;
        };
        let steps: [i32; DIMS] = std::array::from_fn(|i| c[i].floor() as i32);
        let Some(k) = key(&steps, points[1].1 > points[0].1) else {
            return;
        };
        self.descriptors += 1;
        self.entries.entry(k).or_default().push(Entry {
            track: track as u32,
            along_m: points[POINTS - 1].0 as f32,
            motion,
        });
    }

    /// The places the measured signature proposes. `times_s` and `values` are the bins'
    /// times and the signature then; `u_mps` the IMU's velocity change at each (the speed at
    /// bin b is `v_now − (u_now − u_b)`), `speeds_mps` the speeds now to try. The best
    /// `count` places with votes from at least `min_votes` descriptors.
    pub fn propose(
        &self,
        times_s: &[f64],
        values: &[f32],
        u_mps: &[f64],
        speeds_mps: &[f64],
        count: usize,
        min_votes: usize,
    ) -> Vec<Proposal> {
        let n = times_s.len();
        if n < 2 || values.len() != n || u_mps.len() != n {
            return Vec::new();
        }
        let u_now = u_mps[n - 1];
        // Per vote cell: the descriptors that voted (a bit each, and how many), the hits and
        // the sum of their places and speeds.
        type Cell = (u32, i64, i8, i32);
        let mut votes: HashMap<Cell, (u64, usize, usize, f64, f64)> = HashMap::new();
        let mut path = vec![0.0f64; n];
        for (band, &v_now) in speeds_mps.iter().enumerate() {
            // The path back from the newest bin, for this speed now; a speed that the IMU
            // says was negative in the window is not this window's.
            let mut ok = true;
            let mut first = 0;
            for i in (0..n - 1).rev() {
                let v = v_now - (u_now - u_mps[i + 1]);
                if v < -0.5 {
                    ok = false;
                    break;
                }
                path[i] = path[i + 1] - v.max(0.0) * (times_s[i + 1] - times_s[i]);
                first = i;
                if path[i] < -QUERY_M {
                    break;
                }
            }
            if !ok {
                continue;
            }
            path[n - 1] = 0.0;
            // The signature in metres along the path, every metre up to now, smoothed as the
            // map's.
            let start = path[first];
            let metres = (-start).floor() as usize;
            let mut grid = Vec::with_capacity(metres + 1);
            let mut j = first;
            for m in 0..=metres {
                let x = start + m as f64;
                while j + 1 < n - 1 && path[j + 1] < x {
                    j += 1;
                }
                let (x0, x1) = (path[j], path[(j + 1).min(n - 1)]);
                let f = if x1 > x0 {
                    ((x - x0) / (x1 - x0)).clamp(0.0, 1.0)
                } else {
                    0.0
                };
                let (a, b) = (values[j], values[(j + 1).min(n - 1)]);
                grid.push((x, a + (b - a) * f as f32));
            }
            let smoothed = smooth(&grid.iter().map(|g| g.1).collect::<Vec<_>>(), SMOOTH_M);
            let samples: Vec<(f64, f32)> =
                grid.iter().zip(&smoothed).map(|(g, v)| (g.0, *v)).collect();
            let Some(points) = zigzag(&samples, self.swing_ut).pop() else {
                continue;
            };
            let points = &points[points.len().saturating_sub(12)..];
            for (d, w) in points.windows(POINTS).enumerate() {
                let Some(c) = coordinates(w, self.swing_ut) else {
                    continue;
                };
                // Each coordinate's step and the nearer neighbouring one: a map descriptor
                // within half a step of this one in every coordinate is under one of these
                // keys.
                let base: [i32; DIMS] = std::array::from_fn(|i| c[i].floor() as i32);
                let near: [i32; DIMS] = std::array::from_fn(|i| {
                    if c[i] - c[i].floor() >= 0.5 {
                        base[i] + 1
                    } else {
                        base[i] - 1
                    }
                });
                let mut hits: Vec<Entry> = Vec::new();
                for combo in 0..(1u32 << DIMS) {
                    let steps: [i32; DIMS] = std::array::from_fn(|i| {
                        if combo & (1 << i) == 0 {
                            base[i]
                        } else {
                            near[i]
                        }
                    });
                    if let Some(found) =
                        key(&steps, w[1].1 > w[0].1).and_then(|k| self.entries.get(&k))
                    {
                        hits.extend_from_slice(found);
                    }
                }
                let since_m = -w[POINTS - 1].0;
                for e in &hits {
                    let along = f64::from(e.along_m) + f64::from(e.motion) * since_m;
                    // Speed bands of a factor 1.2: the hits of neighbouring speeds agree.
                    let cell = (
                        e.track,
                        (along / VOTE_CELL_M).floor() as i64,
                        e.motion,
                        (band / 4) as i32,
                    );
                    let slot = votes.entry(cell).or_insert((0, 0, 0, 0.0, 0.0));
                    let bit = 1u64 << (d % 64);
                    if slot.0 & bit == 0 {
                        slot.0 |= bit;
                        slot.1 += 1;
                    }
                    slot.2 += 1;
                    slot.3 += along;
                    slot.4 += v_now;
                }
            }
        }
        if std::env::var_os("MSAS_DEBUG_INDEX").is_some() {
            let mut near: Vec<_> = votes
                .iter()
                .filter(|(c, _)| c.0 == 0 && (4480..4530).contains(&c.1) && c.2 == 1)
                .map(|(c, v)| (v.1, c.1, c.3, v.2))
                .collect();
            near.sort();
            let dist = votes.values().filter(|v| v.1 >= 2).count();
            eprintln!("  near truth {:?} cells>=2: {dist} of {}", &near[near.len().saturating_sub(6)..], votes.len());
        }
        let mut cells: Vec<(Cell, (u64, usize, usize, f64, f64))> = votes
            .into_iter()
            .filter(|(_, v)| v.1 >= min_votes)
            .collect();
        // Most votes first; ties by place, so that the order is the same on every run.
        cells.sort_by(|a, b| b.1 .1.cmp(&a.1 .1).then(a.0.cmp(&b.0)));
        cells.truncate(count);
        cells
            .into_iter()
            .map(
                |(cell, (_, distinct, hits, along_sum, speed_sum))| Proposal {
                    track: cell.0 as usize,
                    along_m: along_sum / hits as f64,
                    motion: f64::from(cell.2),
                    speed_mps: speed_sum / hits as f64,
                    votes: distinct,
                },
            )
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt as _, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// A field along `length_m`: bumps of 0.3-3 µT, 2-8 m wide, one every 6 m on average.
    fn field(length_m: f64, seed: u64) -> impl Fn(f64) -> f64 {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let bumps: Vec<(f64, f64, f64)> = (0..(length_m / 6.0) as usize)
            .map(|_| {
                (
                    rng.random_range(0.0..length_m),
                    rng.random_range(-3.0..3.0),
                    rng.random_range(2.0..8.0),
                )
            })
            .collect();
        move |x: f64| {
            bumps
                .iter()
                .filter(|b| (b.0 - x).abs() < 4.0 * b.2)
                .map(|b| b.1 * (-((x - b.0) / b.2).powi(2)).exp())
                .sum()
        }
    }

    #[test]
    fn a_train_accelerating_over_a_stretch_of_a_long_track_is_found_there_at_its_speed() {
        let length_m = 20_000.0;
        let f = field(length_m, 7);
        let spacing_m = 1.0;
        let signature: Vec<Vec<f32>> = vec![(0..=(length_m / spacing_m) as usize)
            .map(|i| f(i as f64 * spacing_m) as f32)
            .collect()];
        let index = SignatureIndex::new(&signature, spacing_m);
        assert!(
            index.descriptors > 2000,
            "{} descriptors",
            index.descriptors
        );
        // Backwards along the track from 12 km, 14 m/s rising by 0.3 m/s² over 20 s, read
        // every 50 ms with 10 % more gain, an offset and noise.
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let (mut x, mut v) = (12_000.0, 14.0);
        let (mut times, mut values, mut u) = (Vec::new(), Vec::new(), Vec::new());
        let mut u_now = 0.0;
        for i in 0..400 {
            let t = i as f64 * 0.05;
            times.push(t);
            values.push((1.1 * f(x) + 5.0 + 0.02 * (rng.random::<f64>() - 0.5)) as f32);
            u.push(u_now);
            x -= v * 0.05;
            v += 0.3 * 0.05;
            u_now += 0.3 * 0.05;
        }
        let speeds: Vec<f64> = (0..80).map(|k| 1.0 * 1.05f64.powi(k)).collect();
        let proposals = index.propose(&times, &values, &u, &speeds, 8, 2);
        let best = proposals.first().expect("a proposal");
        let x_now = x + v * 0.05;
        assert_eq!(best.motion, -1.0);
        assert!(
            (best.along_m - x_now).abs() < 10.0,
            "{best:?} against {x_now}"
        );
        assert!(
            (best.speed_mps / (v - 0.3 * 0.05) - 1.0).abs() < 0.15,
            "{best:?} against {v}"
        );
        assert!(best.votes >= 3, "{best:?}");
    }

    #[test]
    fn the_zigzag_finds_the_same_turning_points_at_any_speed() {
        let f = field(2000.0, 3);
        let slow: Vec<(f64, f32)> = (0..20_000)
            .map(|i| (i as f64 * 0.1, f(i as f64 * 0.1) as f32))
            .collect();
        let fast: Vec<(f64, f32)> = (0..2000).map(|i| (i as f64, f(i as f64) as f32)).collect();
        let a = zigzag(&slow, 0.5).concat();
        let b = zigzag(&fast, 0.5).concat();
        assert!(a.len() > 50);
        // Sampled ten times more coarsely (a train ten times as fast), a point whose swing
        // is just the threshold may come or go; the others are the same.
        let found = (a.iter())
            .filter(|p| b.iter().any(|q| (p.0 - q.0).abs() <= 1.0))
            .count();
        assert!(
            found * 100 >= a.len() * 97,
            "{found} of {} found again",
            a.len()
        );
    }
}
