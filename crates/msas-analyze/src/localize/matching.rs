//! Signature matching (thesis §4.2.2): where along the reference does the last stretch of a
//! run fit best? L1 difference (eq. 4.3), cross-correlation (eq. 4.2), zero-normalised
//! cross-correlation, and the fusion of several sensors' answers (eq. 4.4–4.9).
//!
//! Scores are indexed by the *end* of the reference window: `scores[j]` compares the query
//! with `reference[j + 1 - len ..= j]`; entries with `j + 1 < len` are unused (NaN).

use super::kernels;
use crate::core::stats::median;

/// The scores of one run window against every reference window of the same length, in
/// single precision (good to 1e-5 of a score, far below what tells two windows apart).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct WindowScores {
    /// Σ |q − y| (eq. 4.3).
    pub l1: Vec<f32>,
    /// Σ q·y (eq. 4.1).
    pub dot: Vec<f32>,
}

impl WindowScores {
    fn invalidate(&mut self) {
        self.l1.fill(f32::NAN);
        self.dot.fill(f32::NAN);
    }
}

/// Reference windows scored against run windows of several lengths that end at one point.
///
/// Two ways to the same numbers, chosen by what they cost:
/// * *diagonal sums* of the whole run against the reference (Σ along each diagonal of the
///   |x[i] − y[j]| and x[i]·y[j] tables), from which any window is the difference of two rows;
///   walking them costs the run times the reference once, whatever the number of positions.
///   The walk keeps only its last row and the rows a planned window starts at, and lets
///   those go once no later window needs them, so the memory is a few dozen rows;
/// * *suffix sums* of one query, shortest window first, each longer window adding its extra
///   points: the longest window times the reference per position, and a query of its own at
///   every position (what `--causal` needs, where each position filters its own data).
///
/// [`Scorer::for_run`] takes the diagonal sums when they are cheaper;
/// [`Scorer::for_queries`] always the suffix sums.
#[derive(Debug, Clone)]
pub struct Scorer<'a> {
    y: &'a [f64],
    /// Window lengths, points, in the caller's order.
    lens: Vec<usize>,
    walk: Walk,
}

#[derive(Debug, Clone)]
enum Walk {
    Table(Table),
    Suffix { l1: Vec<f64>, dot: Vec<f64> },
}

/// One row of the diagonal sums, both tables.
#[derive(Debug, Clone, Default)]
struct Row {
    l1: Vec<f32>,
    dot: Vec<f32>,
}

/// The walk over the diagonal sums. Single precision: twice the numbers per vector
/// instruction and half the memory; a window's sum is the difference of two sums of at most
/// the run's length, good to about 1e-5 of it, far below what tells two windows apart.
#[derive(Debug, Clone)]
struct Table {
    x: Vec<f32>,
    y: Vec<f32>,
    /// Rows some window starts after (its row `end − len`), ascending.
    keep: Vec<usize>,
    /// The kept rows computed so far and still needed, ascending.
    stored: Vec<(usize, Row)>,
    /// Buffers of rows let go.
    pool: Vec<Row>,
    /// The last row computed (`next − 1`) when it is not kept (else the last of `stored`),
    /// and a scratch row.
    last: Row,
    last_stored: bool,
    scratch: Row,
    /// Rows computed so far (the next one to compute).
    next: usize,
}

impl<'a> Scorer<'a> {
    /// A scorer of windows of run `x` against reference `y`, for windows of `lens` points
    /// ending at the points `ends` of the run (asked for in that order; others cost a walk
    /// from the run's start).
    pub fn for_run(x: &'a [f64], y: &'a [f64], lens: &[usize], ends: &[usize]) -> Self {
        let longest = lens.iter().copied().max().unwrap_or(0);
        if x.len() <= ends.len().saturating_mul(longest) {
            let mut keep: Vec<usize> = ends
                .iter()
                .flat_map(|&e| lens.iter().filter(move |&&l| e >= l).map(move |&l| e - l))
                .collect();
            keep.sort_unstable();
            keep.dedup();
            Scorer {
                y,
                lens: lens.to_vec(),
                walk: Walk::Table(Table {
                    x: x.iter().map(|&v| v as f32).collect(),
                    y: y.iter().map(|&v| v as f32).collect(),
                    keep,
                    stored: Vec::new(),
                    pool: Vec::new(),
                    last: Row::default(),
                    last_stored: false,
                    scratch: Row::default(),
                    next: 0,
                }),
            }
        } else {
            Self::for_queries(y, lens)
        }
    }

    /// A scorer of queries of their own (each position's) against reference `y`.
    pub fn for_queries(y: &'a [f64], lens: &[usize]) -> Self {
        Scorer {
            y,
            lens: lens.to_vec(),
            walk: Walk::Suffix {
                l1: Vec::new(),
                dot: Vec::new(),
            },
        }
    }

    /// Whether the scorer walks the diagonal sums of the run.
    pub fn uses_table(&self) -> bool {
        matches!(self.walk, Walk::Table(_))
    }

    /// The scores of the windows of every length ending at point `end` of the run, into
    /// `out[k]` for `lens[k]`. `query` is the run's signal as seen at that point, its last
    /// value at `end` (a scorer made [`for_run`](Scorer::for_run) reads the run itself).
    /// A window that does not fit the run or the query gets NaN scores.
    pub fn scores(&mut self, end: usize, query: &[f64], out: &mut [WindowScores]) {
        let cols = self.y.len();
        for (o, &len) in out.iter_mut().zip(&self.lens) {
            for v in [&mut o.l1, &mut o.dot] {
                // Only the ends no window of this length has stay NaN; the rest is written.
                let head = (len.max(1) - 1).min(cols);
                v.resize(cols, f32::NAN);
                v[..head].fill(f32::NAN);
            }
        }
        match &mut self.walk {
            Walk::Table(table) => {
                if end >= table.x.len() || cols == 0 {
                    out.iter_mut().for_each(WindowScores::invalidate);
                    return;
                }
                table.advance_to(end, &self.lens);
                for (o, &len) in out.iter_mut().zip(&self.lens) {
                    table.window(end, len, o);
                }
                table.release_before(end, &self.lens);
            }
            Walk::Suffix { l1, dot } => {
                suffix_scores(query, self.y, &self.lens, l1, dot, out);
            }
        }
    }
}

impl Table {
    /// Walks to row `i`, keeping the rows its windows start after.
    fn advance_to(&mut self, i: usize, lens: &[usize]) {
        let needed = lens.iter().filter(|&&l| i >= l).map(|&l| i - l);
        let missing: Vec<usize> = needed
            .filter(|r| {
                self.stored
                    .binary_search_by_key(r, |(row, _)| *row)
                    .is_err()
            })
            .collect();
        if self.next > i || missing.iter().any(|&r| r < self.next) {
            // Not planned: walk again from the start, keeping what this window needs too.
            self.keep.extend(&missing);
            self.keep.sort_unstable();
            self.keep.dedup();
            self.pool.extend(self.stored.drain(..).map(|(_, row)| row));
            self.last_stored = false;
            self.next = 0;
        } else if !missing.is_empty() {
            self.keep.extend(&missing);
            self.keep.sort_unstable();
            self.keep.dedup();
        }
        let cols = self.y.len();
        while self.next <= i {
            let r = self.next;
            let xv = self.x[r];
            let c = &mut self.scratch;
            c.l1.resize(cols, 0.0);
            c.dot.resize(cols, 0.0);
            if r == 0 {
                kernels::first_row(xv, &self.y, &mut c.l1, &mut c.dot);
            } else {
                let p = match self.stored.last() {
                    Some((_, row)) if self.last_stored => row,
                    _ => &self.last,
                };
                kernels::next_row(xv, &self.y, &p.l1, &p.dot, &mut c.l1, &mut c.dot);
            }
            if self.keep.binary_search(&r).is_ok() {
                let fresh = self.pool.pop().unwrap_or_default();
                let row = std::mem::replace(&mut self.scratch, fresh);
                self.stored.push((r, row));
                self.last_stored = true;
            } else {
                std::mem::swap(&mut self.last, &mut self.scratch);
                self.last_stored = false;
            }
            self.next += 1;
        }
    }

    /// The row last walked.
    fn current(&self) -> &Row {
        match self.stored.last() {
            Some((_, row)) if self.last_stored => row,
            _ => &self.last,
        }
    }

    /// Lets go of the rows no window ending at `end` or later starts after.
    fn release_before(&mut self, end: usize, lens: &[usize]) {
        let longest = lens.iter().copied().max().unwrap_or(0);
        let first_needed = end.saturating_sub(longest);
        let gone = self.stored.partition_point(|(row, _)| *row < first_needed);
        self.pool
            .extend(self.stored.drain(..gone).map(|(_, row)| row));
    }

    /// The window of `len` points ending at row `i` (the last row walked): that row minus
    /// the row `len` before it, one column back.
    fn window(&self, i: usize, len: usize, out: &mut WindowScores) {
        let cols = self.y.len();
        if len == 0 || i + 1 < len || cols < len {
            out.invalidate();
            return;
        }
        let before = if i >= len {
            match self
                .stored
                .binary_search_by_key(&(i - len), |(row, _)| *row)
            {
                Ok(k) => Some(&self.stored[k].1),
                Err(_) => {
                    out.invalidate();
                    return;
                }
            }
        } else {
            None
        };
        let current = self.current();
        for (end, start, o) in [
            (&current.l1, before.map(|b| &b.l1), &mut out.l1),
            (&current.dot, before.map(|b| &b.dot), &mut out.dot),
        ] {
            o[len - 1] = end[len - 1];
            match start {
                Some(s) => kernels::difference(&end[len..], s, &mut o[len..]),
                None => o[len..].copy_from_slice(&end[len..]),
            }
        }
    }
}

/// The suffix sums of `query` against `y`: the windows of its last `lens[k]` points into
/// `out[k]` (NaN when the query is shorter).
fn suffix_scores(
    query: &[f64],
    y: &[f64],
    lens: &[usize],
    l1: &mut Vec<f64>,
    dot: &mut Vec<f64>,
    out: &mut [WindowScores],
) {
    let cols = y.len();
    let fits = |len: usize| len > 0 && len <= query.len() && len <= cols;
    for (o, &len) in out.iter_mut().zip(lens) {
        if !fits(len) {
            o.invalidate();
        }
    }
    let mut order: Vec<usize> = (0..lens.len()).filter(|&k| fits(lens[k])).collect();
    order.sort_by_key(|&k| lens[k]);
    l1.clear();
    l1.resize(cols, 0.0);
    dot.clear();
    dot.resize(cols, 0.0);
    let mut t = 0;
    for k in order {
        let len = lens[k];
        while t < len {
            // Point t back from the query's end meets y[j − t] in the window ending at j.
            let xv = query[query.len() - 1 - t];
            kernels::suffix_step(xv, y, &mut l1[t..], &mut dot[t..]);
            t += 1;
        }
        for (sums, o) in [(&*l1, &mut out[k].l1), (&*dot, &mut out[k].dot)] {
            for (o, &v) in o[len - 1..].iter_mut().zip(&sums[len - 1..]) {
                *o = v as f32;
            }
        }
    }
}

/// Mean and 1/(n·σ) of every window of `len` points of `y`, indexed by the window's end
/// (NaN before `len − 1`; 0 for a flat window): what the zero-normalised correlation needs.
pub fn window_stats(y: &[f64], len: usize) -> Vec<(f32, f32)> {
    let mut out = vec![(f32::NAN, f32::NAN); y.len()];
    if len == 0 || len > y.len() {
        return out;
    }
    let n = len as f64;
    let (mut sum, mut sum_sq) = (0.0, 0.0);
    let mut prefix = Vec::with_capacity(y.len() + 1);
    prefix.push((0.0, 0.0));
    for v in y {
        sum += v;
        sum_sq += v * v;
        prefix.push((sum, sum_sq));
    }
    for (end, o) in out.iter_mut().enumerate().skip(len - 1) {
        let (s, s2) = (
            prefix[end + 1].0 - prefix[end + 1 - len].0,
            prefix[end + 1].1 - prefix[end + 1 - len].1,
        );
        let mean = s / n;
        let n_std = n * (s2 / n - mean * mean).max(0.0).sqrt();
        let inverse = if n_std > 0.0 { 1.0 / n_std } else { 0.0 };
        *o = (mean as f32, inverse as f32);
    }
    out
}

/// Mean and standard deviation of the last `len` points of a query.
pub fn query_stats(query: &[f64], len: usize) -> (f64, f64) {
    let q = &query[query.len().saturating_sub(len)..];
    let n = q.len().max(1) as f64;
    let mean = q.iter().sum::<f64>() / n;
    let var = (q.iter().map(|v| v * v).sum::<f64>() / n - mean * mean).max(0.0);
    (mean, var.sqrt())
}

/// The zero-normalised correlation of one score from its raw correlation `dot`, the query's
/// mean and σ over the window's `n` points, and the reference window's mean and 1/(n·σ)
/// ([`window_stats`]): 0 where either window is flat.
pub fn zncc_of(dot: f32, n: f64, (q_mean, q_std): (f64, f64), (y_mean, y_inv): (f32, f32)) -> f32 {
    if q_std > 0.0 {
        ((f64::from(dot) - n * q_mean * f64::from(y_mean)) * f64::from(y_inv) / q_std) as f32
    } else {
        0.0
    }
}

/// [`zncc_of`] for every reference window of `len` points (the query's last `len`).
pub fn zncc(query: &[f64], dot: &[f32], stats: &[(f32, f32)], len: usize, out: &mut Vec<f32>) {
    out.clear();
    out.resize(dot.len(), f32::NAN);
    if len == 0 || query.len() < len {
        return;
    }
    let q = query_stats(query, len);
    for ((o, &c), &y) in out.iter_mut().zip(dot).zip(stats).skip(len - 1) {
        *o = zncc_of(c, len as f64, q, y);
    }
}

/// L1 by its definition, for testing the fast paths.
pub fn l1_brute(x: &[f64], y: &[f64], i: usize, len: usize) -> Vec<f64> {
    (0..y.len())
        .map(|j| {
            if j + 1 < len || i + 1 < len {
                return f64::NAN;
            }
            (0..len).map(|k| (x[i - k] - y[j - k]).abs()).sum()
        })
        .collect()
}

/// Cross-correlation by its definition, for testing the fast paths.
pub fn xcorr_brute(query: &[f64], y: &[f64]) -> Vec<f64> {
    let len = query.len();
    (0..y.len())
        .map(|j| {
            if j + 1 < len {
                return f64::NAN;
            }
            (0..len).map(|k| query[k] * y[j + 1 - len + k]).sum()
        })
        .collect()
}

pub use super::kernels::{argmax, argmin};

/// How far the best score stands out from the best one at least `exclusion` indices away:
/// 0 (a tie) to 1 (nothing else comes close). `lower_is_better` for L1.
pub fn confidence(scores: &[f32], best: usize, exclusion: usize, lower_is_better: bool) -> f64 {
    let b = f64::from(scores[best]);
    let (lo, hi) = (
        best.saturating_sub(exclusion),
        (best + exclusion + 1).min(scores.len()),
    );
    let outer = |slice: &[f32]| {
        let best = if lower_is_better {
            argmin(slice)
        } else {
            argmax(slice)
        };
        best.map(|j| f64::from(slice[j]))
    };
    let second = match (outer(&scores[..lo]), outer(&scores[hi..])) {
        (Some(a), Some(b)) if lower_is_better => Some(a.min(b)),
        (Some(a), Some(b)) => Some(a.max(b)),
        (a, b) => a.or(b),
    };
    let Some(s) = second else { return 1.0 };
    let c = if lower_is_better {
        if s > 0.0 {
            (s - b) / s
        } else {
            0.0
        }
    } else if b.abs() > 0.0 {
        (b - s) / b.abs()
    } else {
        0.0
    };
    c.clamp(0.0, 1.0)
}

/// The mode of estimates: the value most sensors agree on (the estimate with the most others
/// within `tolerance`, on a tie the one closest to the start, thesis §4.2.2), returned as the
/// median of that agreeing group, with the share of estimates in it.
pub fn mode(estimates: &[f64], tolerance: f64) -> Option<(f64, f64)> {
    let v: Vec<f64> = estimates
        .iter()
        .copied()
        .filter(|x| x.is_finite())
        .collect();
    let mut best: Option<(usize, f64)> = None;
    for &e in &v {
        let count = v.iter().filter(|&&o| (o - e).abs() <= tolerance).count();
        best = match best {
            Some((c, b)) if c > count || (c == count && b <= e) => Some((c, b)),
            _ => Some((count, e)),
        };
    }
    let (count, centre) = best?;
    let group: Vec<f64> = v
        .iter()
        .copied()
        .filter(|o| (o - centre).abs() <= tolerance)
        .collect();
    Some((median(&group)?, count as f64 / v.len() as f64))
}

/// The exact mode of estimates on a grid of `step`: the grid value most estimates fall on,
/// on a tie the one closest to the start (as [`mode`]), with the share of estimates on it.
/// Unlike [`mode`], estimates one step apart do not agree.
pub fn exact_mode(estimates: &[f64], step: f64) -> Option<(f64, f64)> {
    let mut cells: Vec<i64> = estimates
        .iter()
        .filter(|x| x.is_finite())
        .map(|x| (x / step).round() as i64)
        .collect();
    cells.sort_unstable();
    let total = cells.len();
    let mut best: Option<(usize, i64)> = None;
    for group in cells.chunk_by(|a, b| a == b) {
        if best.is_none_or(|(count, _)| group.len() > count) {
            best = Some((group.len(), group[0]));
        }
    }
    best.map(|(count, cell)| (cell as f64 * step, count as f64 / total as f64))
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt as _, SeedableRng};

    fn random(n: usize, seed: u64) -> Vec<f64> {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        (0..n).map(|_| rng.random_range(-3.0..3.0)).collect()
    }

    fn assert_same(fast: &[f32], brute: &[f64]) {
        assert_eq!(fast.len(), brute.len());
        // Single precision: good to 1e-5 of the run's sums.
        for (&a, b) in fast.iter().zip(brute) {
            let a = f64::from(a);
            assert!(
                (a.is_nan() && b.is_nan()) || (a - b).abs() < 1e-3,
                "{a} {b}"
            );
        }
    }

    fn narrow(v: &[f64]) -> Vec<f32> {
        v.iter().map(|&x| x as f32).collect()
    }

    /// Both ways of scoring give the definitions' numbers, for every length at once.
    fn check(scorer: &mut Scorer<'_>, x: &[f64], y: &[f64], lens: &[usize], ends: &[usize]) {
        let mut out = vec![WindowScores::default(); lens.len()];
        for &end in ends {
            scorer.scores(end, &x[..=end], &mut out);
            for (o, &len) in out.iter().zip(lens) {
                assert_same(&o.l1, &l1_brute(x, y, end, len));
                let dot = if end + 1 >= len {
                    xcorr_brute(&x[end + 1 - len..=end], y)
                } else {
                    vec![f64::NAN; y.len()]
                };
                assert_same(&o.dot, &dot);
                assert_eq!(argmin(&o.l1), argmin(&narrow(&l1_brute(x, y, end, len))));
            }
        }
    }

    #[test]
    fn diagonal_and_suffix_sums_equal_the_definitions() {
        let (x, y) = (random(400, 1), random(300, 2));
        let lens = [50, 1, 20, 100];
        // Many positions: the diagonal sums of the run, walked forward and back again.
        let ends: Vec<usize> = (0..100).map(|p| 99 + 3 * p).collect();
        let mut table = Scorer::for_run(&x, &y, &lens, &ends);
        assert!(table.uses_table());
        check(&mut table, &x, &y, &lens, &ends);
        // Ends not planned, and back again: still the definitions' numbers.
        check(&mut table, &x, &y, &lens, &[99, 150, 399, 120, 10, 0, 398]);
        // Few positions on a long run: each query's own sums.
        let mut suffix = Scorer::for_run(&x, &y, &lens, &[399, 99]);
        assert!(!suffix.uses_table());
        check(&mut suffix, &x, &y, &lens, &[399, 99, 30]);
    }

    #[test]
    fn a_query_of_its_own_is_scored_by_its_last_points() {
        let y = random(300, 3);
        let lens = [40, 10];
        let mut scorer = Scorer::for_queries(&y, &lens);
        // A query whose last 40 points are a copy of y[100..140]: L1 0 and ZNCC 1 there.
        let mut q = random(60, 4);
        q.extend_from_slice(&y[100..140]);
        let mut out = vec![WindowScores::default(); 2];
        scorer.scores(9999, &q, &mut out);
        assert_eq!(argmin(&out[0].l1), Some(139));
        assert!(out[0].l1[139].abs() < 1e-5);
        assert_same(&out[1].dot, &xcorr_brute(&q[90..], &y));
        let mut z = Vec::new();
        zncc(&q, &out[0].dot, &window_stats(&y, 40), 40, &mut z);
        assert_eq!(argmax(&z), Some(139));
        assert!((z[139] - 1.0).abs() < 1e-5);
        // A scaled, shifted copy correlates perfectly too.
        let q2: Vec<f64> = q.iter().map(|v| 2.0 * v + 5.0).collect();
        scorer.scores(0, &q2, &mut out);
        zncc(&q2, &out[0].dot, &window_stats(&y, 40), 40, &mut z);
        assert!((z[139] - 1.0).abs() < 1e-5);
        // Shorter than a window: NaN, no panic.
        scorer.scores(0, &q[..20], &mut out);
        assert!(out[0].l1.iter().all(|v| v.is_nan()));
        assert!(out[1].l1[9].is_finite());
    }

    #[test]
    fn fusion_rules() {
        assert_eq!(mode(&[10.0, 10.4, 50.0, 9.8, 70.0], 1.0), Some((10.0, 0.6)));
        // Two groups of two: the one nearer the start, at its median (numpy's: 10.2).
        let (at, share) = mode(&[10.0, 10.4, 50.0, 50.2, 70.0], 1.0).unwrap();
        assert!((at - 10.2).abs() < 1e-12 && share == 0.4, "{at} {share}");
        // All different: the one closest to the start.
        assert_eq!(mode(&[30.0, 20.0, 40.0], 1.0), Some((20.0, 1.0 / 3.0)));
        // The exact mode counts equal grid values only: 10.1 and 10.2 do not agree.
        let near = [10.1, 10.2, 10.3, 50.0, 50.0];
        assert_eq!(mode(&near, 1.0).map(|m| m.1), Some(0.6));
        assert_eq!(exact_mode(&near, 0.1), Some((50.0, 0.4)));
        assert_eq!(
            exact_mode(&[30.0, 20.0, 40.0], 0.1),
            Some((20.0, 1.0 / 3.0))
        );
        assert_eq!(exact_mode(&[], 0.1), None);
        let scores = [5.0f32, 1.0, 4.0, 4.0, 2.0];
        assert_eq!(argmin(&scores), Some(1));
        assert!((confidence(&scores, 1, 1, true) - 0.5).abs() < 1e-12);
    }
}
