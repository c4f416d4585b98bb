//! An index of the map's signatures, so that a global search on a large network looks at a
//! few places instead of every metre of every track.
//!
//! The signature is the mean of the coarse (PNI) sensors' norms along the track: the array
//! is symmetric, so the mean is the same whichever way the train faces. It is smoothed over
//! [`SMOOTH_M`] and cut into segments of [`DIMS`] samples [`STEP_M`] apart (62 m), each with
//! its mean removed and scaled to unit spread, so that a sensor's gain and the day's offset
//! do not matter. Segments are hashed by the signs of their projections on random
//! directions (SimHash: two segments whose correlation is ρ agree in each bit with
//! probability 1 − acos(ρ)/π), [`BITS`] bits to a key, in [`TABLES`] tables of independent
//! directions. The map's segments, one ending every [`STEP_M`] of every track, are stored
//! for both directions of travel.
//!
//! A query places the measured signature in metres for each speed the train may have (the
//! IMU's velocity changes give the shape of the speed over the window, the speed now scales
//! it), cuts its own segments every [`EVERY_M`] back from now, and looks them up. Every hit
//! says where the train is now, which way it moves and how fast; a place (track, motion,
//! [`VOTE_CELL_M`]) collects one vote per query segment that found it, at whatever speed.
//! The best-voted places go to the search's residual, which decides.
//!
//! Measured on the train and the survey at the same place of the 314 km region (`msas-sim
//! region`), the smoothed signatures resampled in metres correlate at 0.97-0.98, where a
//! segment's key agrees in all 16 bits of a table with probability about 0.3, so that a
//! segment finds its place in one of eight tables nine times in ten; a chance segment, with
//! probability 2^-16 per table and entry.

use std::collections::{HashMap, HashSet};
use std::hash::{BuildHasherDefault, Hasher};

/// Samples per segment.
const DIMS: usize = 32;
/// Between a segment's samples, m (the signature's samples are 1 m apart).
const STEP_M: usize = 2;
/// Bits per key.
const BITS: usize = 24;
/// The cosine coefficients of a segment its key looks at (wavelengths down to 10 m).
const COEFFICIENTS: usize = 12;
/// Tables of independent directions.
const TABLES: usize = 16;
/// The signature is smoothed over this many of its 1 m samples, the measured one alike (in
/// metres, for each speed tried): a train's 50 ms bins at 30 m/s and the 7 Hz low-pass blur
/// the field over 4-5 m.
const SMOOTH_M: usize = 6;
/// The query's segments end this far apart, m.
const EVERY_M: usize = 64;
/// The measured path a query looks back over (to its last segment's end), m.
const QUERY_M: f64 = 400.0;
/// A segment whose spread is below this carries no signature (a flat stretch of field), µT.
const MIN_SPREAD_UT: f32 = 0.05;
/// Hits at speeds within this ratio vote for one place (four of a search's 2.5 % steps): a
/// segment read at many speeds finds a chance place at one or another, the true place at
/// the true speed.
const BAND_RATIO: f64 = 1.1;
/// The best-voted places checked on the whole measured signature.
const VERIFIED: usize = 128;
/// A check's least overlap of measured and mapped signature, m.
const MIN_OVERLAP_M: f64 = 100.0;
/// Hits within this along the track vote for one place, m.
const VOTE_CELL_M: f64 = 8.0;
/// A key that more of the map's segments share than this is not looked up: it is a common
/// shape (a slow swing of the field), which says nothing of the place, and its hits cost a
/// search more than all the others (at a wrong slow speed the measured signature is
/// stretched into such swings: on the 314 km region a search over 40 s of bins voted for
/// 120 000 places, 44 000 with this bound, and took 40 ms to vote, 18 ms with it). An even
/// spread of the region's 0.3 M segments over the 2^24 keys of a table puts 0.02 in each.
const MAX_BUCKET: usize = 16;

/// The hasher of the places a query votes for (FxHash's mixing: a rotate, an exclusive or
/// and a multiply per word). A search hashes a place some hundred thousand times, and
/// SipHash, the standard maps' default against adversarial keys, took half its time; the
/// keys here are the map's own places.
#[derive(Debug, Default, Clone, Copy)]
struct PlaceHasher(u64);

impl Hasher for PlaceHasher {
    fn finish(&self) -> u64 {
        self.0
    }

    fn write(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.write_u64(u64::from(b));
        }
    }

    fn write_u64(&mut self, word: u64) {
        self.0 = (self.0.rotate_left(5) ^ word).wrapping_mul(0x51_7c_c1_b7_27_22_0a_95);
    }

    fn write_u32(&mut self, word: u32) {
        self.write_u64(u64::from(word));
    }

    fn write_i64(&mut self, word: i64) {
        self.write_u64(word as u64);
    }

    fn write_i32(&mut self, word: i32) {
        self.write_u64(u64::from(word as u32));
    }

    fn write_i8(&mut self, word: i8) {
        self.write_u64(u64::from(word as u8));
    }
}

type PlaceMap<V> = HashMap<(u32, i64, i8, i32), V, BuildHasherDefault<PlaceHasher>>;
type PlaceSet = HashSet<(u32, i64, i8, i32), BuildHasherDefault<PlaceHasher>>;

/// One segment of the map: where a train is when it has just passed it.
#[derive(Debug, Clone, Copy)]
struct Entry {
    track: u32,
    /// The segment's end in the order of travel, m along the track.
    along_m: f32,
    /// The direction of travel along the track, +1 or −1.
    motion: i8,
}

/// A place the index proposes: where the train is now, which way it moves along the track
/// and how fast, and how many of the query's segments voted for it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Proposal {
    pub track: usize,
    pub along_m: f64,
    pub motion: f64,
    pub speed_mps: f64,
    pub votes: usize,
    /// The correlation of the whole measured signature with the map's there.
    pub correlation: f64,
}

/// A table: the entries' keys, sorted, and the entries in that order.
#[derive(Debug, Default)]
struct Table {
    keys: Vec<u32>,
    order: Vec<u32>,
    /// Per value of a key's first [`PREFIX_BITS`] bits, where its keys begin in `keys`: a
    /// lookup reads one or two cache lines instead of the twenty a binary search over the
    /// whole table misses (on the 314 km region those misses were most of a search's time).
    starts: Vec<u32>,
}

/// The bits of a key that [`Table::starts`] goes by.
const PREFIX_BITS: usize = 16;

impl Table {
    fn new(keys: Vec<u32>, order: Vec<u32>) -> Self {
        let shift = BITS - PREFIX_BITS;
        let mut starts = Vec::with_capacity((1 << PREFIX_BITS) + 1);
        let mut at = 0usize;
        for prefix in 0..=(1u32 << PREFIX_BITS) {
            while at < keys.len() && (keys[at] >> shift) < prefix {
                at += 1;
            }
            starts.push(at as u32);
        }
        Table {
            keys,
            order,
            starts,
        }
    }

    /// The entries under `key`.
    fn get(&self, key: u32) -> &[u32] {
        let prefix = (key >> (BITS - PREFIX_BITS)) as usize;
        let (Some(&from), Some(&to)) = (self.starts.get(prefix), self.starts.get(prefix + 1))
        else {
            return &[];
        };
        let (from, to) = (from as usize, to as usize);
        let keys = &self.keys[from..to];
        let a = from + keys.partition_point(|k| *k < key);
        let b = a + self.keys[a..to].partition_point(|k| *k == key);
        &self.order[a..b]
    }
}

/// The index of a map's signatures.
#[derive(Debug, Default)]
pub(crate) struct SignatureIndex {
    /// The cosine basis of a segment's coefficients.
    basis: Vec<[f32; DIMS]>,
    /// The random directions over the coefficients, `TABLES × BITS`.
    planes: Vec<[f32; COEFFICIENTS]>,
    entries: Vec<Entry>,
    tables: Vec<Table>,
    /// Per track, the smoothed signature, every metre.
    smoothed: Vec<Vec<f32>>,
}

/// The running mean of `values` over `width` samples (NaN where any is NaN or the window
/// leaves the values).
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
            if bad[hi] > bad[lo] || hi - lo < width {
                f32::NAN
            } else {
                ((sum[hi] - sum[lo]) / width as f64) as f32
            }
        })
        .collect()
}

/// A segment with its mean removed, scaled to unit spread; `None` where it has a NaN or is
/// flat.
fn normalised(segment: impl Iterator<Item = f32>) -> Option<[f32; DIMS]> {
    let mut out = [0.0f32; DIMS];
    let mut n = 0;
    for (o, v) in out.iter_mut().zip(segment) {
        if !v.is_finite() {
            return None;
        }
        *o = v;
        n += 1;
    }
    if n < DIMS {
        return None;
    }
    let mean = out.iter().sum::<f32>() / DIMS as f32;
    let spread = (out.iter().map(|v| (v - mean).powi(2)).sum::<f32>() / DIMS as f32).sqrt();
    if spread < MIN_SPREAD_UT {
        return None;
    }
    for o in &mut out {
        *o = (*o - mean) / spread;
    }
    Some(out)
}

/// The dot product of two segments.
fn dot(a: &[f32; DIMS], b: &[f32; DIMS]) -> f32 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// SplitMix64: the random directions' source, the same on every machine.
fn splitmix(state: &mut u64) -> u64 {
    *state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
    let mut z = *state;
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// A standard normal value (Box-Muller).
fn gaussian(state: &mut u64) -> f32 {
    let u1 = ((splitmix(state) >> 11) as f64 + 0.5) / (1u64 << 53) as f64;
    let u2 = (splitmix(state) >> 11) as f64 / (1u64 << 53) as f64;
    ((-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()) as f32
}

impl SignatureIndex {
    /// Indexes per track the signature `signature[track]` (one value every metre, NaN where
    /// the map has none).
    pub fn new(signature: &[Vec<f32>]) -> Self {
        let basis: Vec<[f32; DIMS]> = (1..=COEFFICIENTS)
            .map(|k| {
                std::array::from_fn(|i| {
                    (std::f64::consts::PI * k as f64 * (i as f64 + 0.5) / DIMS as f64).cos() as f32
                })
            })
            .collect();
        let mut index = SignatureIndex {
            basis,
            planes: Vec::new(),
            entries: Vec::new(),
            tables: Vec::new(),
            smoothed: signature.iter().map(|s| smooth(s, SMOOTH_M)).collect(),
        };
        let mut coefficients: Vec<[f32; COEFFICIENTS]> = Vec::new();
        for (track, smoothed) in index.smoothed.iter().enumerate() {
            let span = (DIMS - 1) * STEP_M;
            let mut start = 0;
            while start + span < smoothed.len() {
                let segment = (0..DIMS).map(|i| smoothed[start + i * STEP_M]);
                if let Some(z) = normalised(segment) {
                    // Driving along the track the segment ends at its last sample; against
                    // it, at its first, read backwards: the same coefficients, the odd
                    // ones of the other sign.
                    let c = index.coefficients(&z);
                    let reversed: [f32; COEFFICIENTS] =
                        std::array::from_fn(|k| if k % 2 == 0 { -c[k] } else { c[k] });
                    for (motion, c, end) in [(1i8, c, start + span), (-1, reversed, start)] {
                        coefficients.push(c);
                        index.entries.push(Entry {
                            track: track as u32,
                            along_m: end as f32,
                            motion,
                        });
                    }
                }
                start += STEP_M;
            }
        }
        // The directions: random in the space of the segments' cosine coefficients 1 to
        // COEFFICIENTS, each coefficient scaled by its spread over the map's segments, so
        // that every bit splits the segments about evenly (random directions over the
        // samples themselves would mostly see the segment's slowest swing, and most bits
        // would say the same).
        let spread: [f32; COEFFICIENTS] = std::array::from_fn(|k| {
            let sum: f64 = (coefficients.iter()).map(|c| f64::from(c[k]).powi(2)).sum();
            ((sum / coefficients.len().max(1) as f64).sqrt() as f32).max(1e-3)
        });
        let mut state = 0x6d61_7073_6967_6e73u64;
        index.planes = (0..TABLES * BITS)
            .map(|_| std::array::from_fn(|k| gaussian(&mut state) / spread[k]))
            .collect();
        // The keys and the tables, on two threads.
        let half = coefficients.len() / 2;
        let keys_of = |cs: &[[f32; COEFFICIENTS]]| -> Vec<[u32; TABLES]> {
            cs.iter().map(|c| index.keys_of(c)).collect()
        };
        let keys: Vec<[u32; TABLES]> = std::thread::scope(|scope| {
            let other = scope.spawn(|| keys_of(&coefficients[half..]));
            let mut keys = keys_of(&coefficients[..half]);
            match other.join() {
                Ok(rest) => keys.extend(rest),
                Err(panic) => std::panic::resume_unwind(panic),
            }
            keys
        });
        drop(coefficients);
        let table = |t: usize| {
            // Key and entry packed in one word: a plain sort of words, not of entries
            // compared through the keys.
            let mut packed: Vec<u64> = (keys.iter().enumerate())
                .map(|(e, k)| (u64::from(k[t]) << 32) | e as u64)
                .collect();
            packed.sort_unstable();
            Table::new(
                packed.iter().map(|p| (p >> 32) as u32).collect(),
                packed.iter().map(|p| *p as u32).collect(),
            )
        };
        index.tables = std::thread::scope(|scope| {
            let other = scope.spawn(|| (TABLES / 2..TABLES).map(table).collect::<Vec<_>>());
            let mut tables: Vec<Table> = (0..TABLES / 2).map(table).collect();
            match other.join() {
                Ok(rest) => tables.extend(rest),
                Err(panic) => std::panic::resume_unwind(panic),
            }
            tables
        });
        index
    }

    /// The segments indexed (both directions of travel).
    #[cfg(test)]
    pub fn len(&self) -> usize {
        self.entries.len()
    }

    /// A segment's cosine coefficients 1 to [`COEFFICIENTS`].
    fn coefficients(&self, z: &[f32; DIMS]) -> [f32; COEFFICIENTS] {
        std::array::from_fn(|k| dot(&self.basis[k], z))
    }

    /// The keys in each table of a segment's coefficients.
    fn keys_of(&self, c: &[f32; COEFFICIENTS]) -> [u32; TABLES] {
        std::array::from_fn(|t| {
            let mut key = 0u32;
            for (b, plane) in self.planes[t * BITS..(t + 1) * BITS].iter().enumerate() {
                let dot: f32 = plane.iter().zip(c).map(|(p, v)| p * v).sum();
                if dot > 0.0 {
                    key |= 1 << b;
                }
            }
            key
        })
    }

    /// A segment's key in each table.
    fn keys(&self, z: &[f32; DIMS]) -> [u32; TABLES] {
        self.keys_of(&self.coefficients(z))
    }

    /// The places the measured signature proposes. `times_s` and `values` are the bins'
    /// times and the signature then; `u_mps` the IMU's velocity change at each (the speed at
    /// bin b is `v_now − (u_now − u_b)`), `speeds_mps` the speeds now to try (steps of a
    /// few per cent: a segment 2.5 % too long misplaces its far end by 1.5 m). The best
    /// `count` places with votes from at least `min_votes` segments.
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
        // Per place: the query segments that voted (a bit each), the hits, and the sum of
        // their places and speeds.
        type Place = (u32, i64, i8, i32);
        let mut votes: PlaceMap<(u64, usize, f64, f64)> = PlaceMap::default();
        let span_m = ((DIMS - 1) * STEP_M) as f64;
        let mut path = vec![0.0f64; n];
        let mut grid: Vec<f32> = Vec::new();
        // Per speed tried, the measured signature in metres behind now, smoothed.
        let mut grids: Vec<Vec<f32>> = vec![Vec::new(); speeds_mps.len()];
        // The places one query segment voted for (one vote each).
        let mut seen = PlaceSet::default();
        for (si, &v_now) in speeds_mps.iter().enumerate() {
            let band = (v_now.max(1e-3).ln() / BAND_RATIO.ln()).floor() as i32;
            // The path back from the newest bin, for this speed now; where the IMU says the
            // speed was negative the path ends (a reversal: the field before it was read
            // the other way).
            let mut first = n - 1;
            path[n - 1] = 0.0;
            for i in (0..n - 1).rev() {
                let v = v_now - (u_now - u_mps[i + 1]);
                if v < 0.0 {
                    break;
                }
                path[i] = path[i + 1] - v * (times_s[i + 1] - times_s[i]);
                first = i;
                if path[i] < -(QUERY_M + span_m + SMOOTH_M as f64) {
                    break;
                }
            }
            let metres = (-path[first]).floor() as usize;
            if (metres as f64) < span_m + SMOOTH_M as f64 {
                continue;
            }
            // The signature in metres along the path, every metre back from now (grid[m] is
            // m metres behind), interpolated between the bins, NaN over a gap.
            grid.clear();
            let mut j = n - 1;
            for m in 0..=metres {
                let x = -(m as f64);
                while j > first && path[j - 1] >= x {
                    j -= 1;
                }
                // path[j] ≥ x > path[j − 1], or j = first.
                let value = if j == first || path[j] <= path[j - 1] {
                    values[j]
                } else {
                    let f = ((path[j] - x) / (path[j] - path[j - 1])) as f32;
                    values[j] + (values[j - 1] - values[j]) * f
                };
                grid.push(value);
            }
            grids[si] = smooth(&grid, SMOOTH_M);
            let smoothed = &grids[si];
            let speed_votes =
                |since_m: usize, seg: usize, votes: &mut PlaceMap<_>, seen: &mut PlaceSet| {
                    // The segment in the order of travel: its first sample furthest behind.
                    let samples = (0..DIMS).rev().map(|i| smoothed[since_m + i * STEP_M]);
                    let Some(z) = normalised(samples) else {
                        return;
                    };
                    let keys = self.keys(&z);
                    seen.clear();
                    for (t, key) in keys.iter().enumerate() {
                        let bucket = self.tables[t].get(*key);
                        if bucket.len() > MAX_BUCKET {
                            continue;
                        }
                        for &e in bucket {
                            let e = self.entries[e as usize];
                            let along = f64::from(e.along_m) + f64::from(e.motion) * since_m as f64;
                            let place = (
                                e.track,
                                (along / VOTE_CELL_M).floor() as i64,
                                e.motion,
                                band,
                            );
                            if !seen.insert(place) {
                                continue;
                            }
                            let slot: &mut (u64, usize, f64, f64) =
                                votes.entry(place).or_insert((0, 0, 0.0, 0.0));
                            slot.0 |= 1u64 << (seg % 64);
                            slot.1 += 1;
                            slot.2 += along;
                            slot.3 += v_now;
                        }
                    }
                };
            let mut since_m = 0;
            let mut seg = 0;
            while since_m + (DIMS - 1) * STEP_M + SMOOTH_M / 2 < smoothed.len()
                && since_m as f64 <= QUERY_M
            {
                speed_votes(since_m, seg, &mut votes, &mut seen);
                since_m += EVERY_M;
                seg += 1;
            }
        }
        // A place's votes with its neighbours' along the track and in speed: a train
        // between two cells, or two bands, is voted for in both.
        let mut places: Vec<(Place, usize, f64, f64)> = (votes.keys())
            .map(|&place| {
                let (mut bits, mut hits, mut along, mut speed) = (0u64, 0, 0.0, 0.0);
                for (dc, db) in [(0, 0), (1, 0), (0, 1), (1, 1)] {
                    if let Some(n) = votes.get(&(place.0, place.1 + dc, place.2, place.3 + db)) {
                        bits |= n.0;
                        hits += n.1;
                        along += n.2;
                        speed += n.3;
                    }
                }
                (
                    place,
                    bits.count_ones() as usize,
                    along / hits as f64,
                    speed / hits as f64,
                )
            })
            .filter(|p| p.1 >= min_votes)
            .collect();
        // Most votes first; ties by place, so that the order is the same on every run.
        places.sort_by(|a, b| b.1.cmp(&a.1).then(a.0.cmp(&b.0)));
        places.truncate(VERIFIED);
        // Each checked on the whole measured signature: its correlation with the map's
        // around the place (±VOTE_CELL_M) at the speeds tried nearest the place's.
        let mut out: Vec<Proposal> = places
            .into_iter()
            .filter_map(|(place, votes, along_m, speed_mps)| {
                let nearest = speeds_mps.partition_point(|v| *v < speed_mps);
                let lo = nearest.saturating_sub(3);
                let hi = (nearest + 3).min(speeds_mps.len());
                let mut best: Option<(f64, f64, f64)> = None;
                // Every 2 m (the signature is smoothed over 6 m), then the best ±1 m.
                let check = |best: &mut Option<(f64, f64, f64)>, si: usize, at: f64| {
                    let c = self.correlation(&grids[si], place.0 as usize, at, place.2);
                    if let Some(c) = c.filter(|c| best.is_none_or(|b| *c > b.0)) {
                        *best = Some((c, at, speeds_mps[si]));
                    }
                };
                let dx_max = VOTE_CELL_M as i64;
                for si in lo..hi {
                    for dx in (-dx_max..=dx_max).step_by(2) {
                        check(&mut best, si, along_m + dx as f64);
                    }
                }
                if let Some((_, at, v)) = best {
                    let si = speeds_mps
                        .partition_point(|s| *s < v)
                        .min(speeds_mps.len() - 1);
                    for dx in [-1.0, 1.0] {
                        check(&mut best, si, at + dx);
                    }
                }
                let (correlation, along_m, speed_mps) = best?;
                Some(Proposal {
                    track: place.0 as usize,
                    along_m,
                    motion: f64::from(place.2),
                    speed_mps,
                    votes,
                    correlation,
                })
            })
            .collect();
        out.sort_by(|a, b| {
            (b.correlation.total_cmp(&a.correlation))
                .then(a.track.cmp(&b.track))
                .then(a.along_m.total_cmp(&b.along_m))
        });
        // A place and its neighbours are one proposal.
        let mut kept: Vec<Proposal> = Vec::new();
        for p in out {
            if kept.len() >= count {
                break;
            }
            let close = kept.iter().any(|k| {
                k.track == p.track
                    && k.motion == p.motion
                    && (k.along_m - p.along_m).abs() < 2.0 * VOTE_CELL_M
            });
            if !close {
                kept.push(p);
            }
        }
        kept
    }

    /// The correlation of a measured signature (`grid[m]`: m metres behind now, smoothed)
    /// with the map's for a train now at `along_m` of `track` moving `motion`, over every
    /// other metre where both are known (at least [`MIN_OVERLAP_M`]).
    fn correlation(&self, grid: &[f32], track: usize, along_m: f64, motion: i8) -> Option<f64> {
        let map = self.smoothed.get(track)?;
        let (mut n, mut sx, mut sy, mut sxx, mut syy, mut sxy) = (0.0f64, 0.0, 0.0, 0.0, 0.0, 0.0);
        for (m, x) in grid.iter().enumerate().step_by(2) {
            let at = along_m - f64::from(motion) * m as f64;
            if at < 0.0 {
                break;
            }
            let Some(y) = map.get(at.round() as usize) else {
                break;
            };
            if x.is_finite() && y.is_finite() {
                let (x, y) = (f64::from(*x), f64::from(*y));
                n += 1.0;
                sx += x;
                sy += y;
                sxx += x * x;
                syy += y * y;
                sxy += x * y;
            }
        }
        if 2.0 * n < MIN_OVERLAP_M {
            return None;
        }
        let cov = sxy - sx * sy / n;
        let vx = sxx - sx * sx / n;
        let vy = syy - sy * sy / n;
        (vx > 0.0 && vy > 0.0).then(|| cov / (vx * vy).sqrt())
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

    /// Reads the field `f` from a train at `x_m` moving `motion` at `v_mps` and accelerating
    /// at `a_mps2`, every 50 ms for `seconds` with 10 % more gain, an offset and noise; the
    /// bins' times, values and velocity changes, and the place and speed at the end.
    fn drive(
        f: &impl Fn(f64) -> f64,
        (mut x_m, motion, mut v_mps, a_mps2): (f64, f64, f64, f64),
        seconds: f64,
    ) -> (Vec<f64>, Vec<f32>, Vec<f64>, f64, f64) {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let (mut times, mut values, mut u) = (Vec::new(), Vec::new(), Vec::new());
        let mut u_now = 0.0;
        let bins = (seconds / 0.05) as usize;
        for i in 0..bins {
            times.push(i as f64 * 0.05);
            values.push((1.1 * f(x_m) + 5.0 + 0.02 * (rng.random::<f64>() - 0.5)) as f32);
            u.push(u_now);
            if i + 1 < bins {
                x_m += motion * v_mps * 0.05;
                v_mps += a_mps2 * 0.05;
                u_now += a_mps2 * 0.05;
            }
        }
        (times, values, u, x_m, v_mps)
    }

    fn signature(f: &impl Fn(f64) -> f64, length_m: f64) -> Vec<Vec<f32>> {
        vec![(0..=length_m as usize)
            .map(|i| f(i as f64) as f32)
            .collect()]
    }

    fn speeds() -> Vec<f64> {
        (0..180).map(|k| 1.0 * 1.025f64.powi(k)).collect()
    }

    #[test]
    fn a_train_accelerating_backwards_over_a_long_track_is_found_there_at_its_speed() {
        let length_m = 20_000.0;
        let f = field(length_m, 7);
        let index = SignatureIndex::new(&signature(&f, length_m));
        // Every 2 m, both ways.
        assert!(index.len() > 19_000, "{} segments", index.len());
        // Backwards along the track from 12 km, 14 m/s rising by 0.3 m/s² over 30 s.
        let (times, values, u, x_now, v_now) = drive(&f, (12_000.0, -1.0, 14.0, 0.3), 30.0);
        let proposals = index.propose(&times, &values, &u, &speeds(), 8, 2);
        let best = proposals.first().expect("a proposal");
        assert_eq!(best.motion, -1.0);
        assert!(
            (best.along_m - x_now).abs() < VOTE_CELL_M,
            "{best:?} against {x_now}"
        );
        assert!(
            (best.speed_mps / v_now - 1.0).abs() < 0.05,
            "{best:?} against {v_now}"
        );
        // Nearly every segment of the query (one every 64 m of the 400 m) finds it, and the
        // whole signature matches there.
        assert!(best.votes >= 5, "{best:?}");
        assert!(best.correlation > 0.95, "{best:?}");
        // Chance places match far less well.
        assert!(
            proposals.get(1).is_none_or(|p| p.correlation < 0.8),
            "{proposals:?}"
        );
    }

    #[test]
    fn a_field_that_is_not_on_the_map_is_found_nowhere() {
        let length_m = 20_000.0;
        let index = SignatureIndex::new(&signature(&field(length_m, 7), length_m));
        let elsewhere = field(length_m, 8);
        let (times, values, u, _, _) = drive(&elsewhere, (5_000.0, 1.0, 20.0, 0.0), 30.0);
        let proposals = index.propose(&times, &values, &u, &speeds(), 8, 1);
        assert!(
            proposals
                .iter()
                .all(|p| p.votes <= 3 && p.correlation < 0.8),
            "{proposals:?}"
        );
    }

    #[test]
    fn a_train_too_short_a_way_from_its_start_gets_no_proposal() {
        let length_m = 2_000.0;
        let f = field(length_m, 3);
        let index = SignatureIndex::new(&signature(&f, length_m));
        // 40 m travelled: less than one segment.
        let (times, values, u, _, _) = drive(&f, (500.0, 1.0, 4.0, 0.0), 10.0);
        assert!(index.propose(&times, &values, &u, &[4.0], 8, 1).is_empty());
    }
}
