//! Signature matching (thesis §4.2.2): where along the reference does the last stretch of a
//! run fit best? L1 difference (eq. 4.3), cross-correlation by FFT (eq. 4.2), zero-normalised
//! cross-correlation, and the fusion of several sensors' answers (eq. 4.4–4.9).
//!
//! Scores are indexed by the *end* of the reference window: `scores[j]` compares the query
//! with `reference[j + 1 - len ..= j]`; entries with `j + 1 < len` are unused (NaN).

use rustfft::{num_complex::Complex, Fft, FftPlanner};
use std::sync::Arc;

use crate::core::stats::median;

/// L1 differences of windows of a run against every window of a reference, from the sums of
/// |x[i] − y[j]| along the diagonals, any window length up to `max_len` in O(reference).
///
/// When the whole table of run × reference fits [`FULL_TABLE_CELLS`] it is kept, and any
/// window is answered from it. Otherwise only the last `max_len + 1` rows of the diagonal
/// sums are kept, so the memory is the window being matched times the reference, whatever
/// the length of the route: the run is walked forward, and a window that ends before the
/// rows held starts the walk again from the run's start.
#[derive(Debug, Clone)]
pub struct L1Rows<'a> {
    x: &'a [f64],
    y: &'a [f64],
    /// Ring of rows: row `i` of the diagonal sums at `(i % rows) * cols`.
    ring: Vec<f64>,
    rows: usize,
    /// Rows computed so far (the next one to compute).
    next: usize,
}

/// Tables up to this many cells (8 bytes each) are kept whole.
pub const FULL_TABLE_CELLS: usize = 1 << 20;

impl<'a> L1Rows<'a> {
    /// The rows of run `x` against reference `y`, for windows of at most `max_len` points.
    pub fn new(x: &'a [f64], y: &'a [f64], max_len: usize) -> Self {
        let rows = if x.len().saturating_mul(y.len()) <= FULL_TABLE_CELLS {
            x.len().max(max_len) + 1
        } else {
            max_len + 1
        };
        L1Rows {
            x,
            y,
            ring: vec![0.0; rows * y.len()],
            rows,
            next: 0,
        }
    }

    fn advance_to(&mut self, i: usize) {
        let cols = self.y.len();
        while self.next <= i {
            let r = self.next;
            let (cur, prev) = (r % self.rows, (r + self.rows - 1) % self.rows);
            let xv = self.x[r];
            for j in (0..cols).rev() {
                let before = if r > 0 && j > 0 {
                    self.ring[prev * cols + j - 1]
                } else {
                    0.0
                };
                self.ring[cur * cols + j] = before + (xv - self.y[j]).abs();
            }
            self.next += 1;
        }
    }

    /// L1 of the run window of `len` points ending at `i` against every reference window
    /// (NaN where the reference window would start before 0); `len` at most `max_len`.
    /// Windows taken in order of their ends cost one row each.
    pub fn scores(&mut self, i: usize, len: usize, out: &mut Vec<f64>) {
        let cols = self.y.len();
        out.clear();
        out.resize(cols, f64::NAN);
        if len == 0 || len >= self.rows || i + 1 < len || i >= self.x.len() {
            return;
        }
        let first_needed = i.saturating_sub(len);
        if first_needed < self.next.saturating_sub(self.rows) {
            // Behind the rows held: walk again from the start.
            self.next = 0;
        }
        self.advance_to(i);
        let row = (i % self.rows) * cols;
        let before_row = (i >= len).then(|| ((i - len) % self.rows) * cols);
        for (j, o) in out.iter_mut().enumerate().skip(len - 1) {
            let end = self.ring[row + j];
            let before = match before_row {
                Some(b) if j >= len => self.ring[b + j - len],
                _ => 0.0,
            };
            *o = end - before;
        }
    }
}

/// L1 by its definition, for testing the fast path.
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

/// Cross-correlation of queries against one reference by FFT, and its zero-normalised form.
pub struct Correlator {
    size: usize,
    forward: Arc<dyn Fft<f64>>,
    inverse: Arc<dyn Fft<f64>>,
    reference_spectrum: Vec<Complex<f64>>,
    prefix: Vec<f64>,
    prefix_sq: Vec<f64>,
    n: usize,
    buffer: Vec<Complex<f64>>,
    scratch: Vec<Complex<f64>>,
    /// Window length of `window_stats`, and per window start its mean and n·σ.
    stats_len: usize,
    window_stats: Vec<(f64, f64)>,
}

impl std::fmt::Debug for Correlator {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Correlator")
            .field("size", &self.size)
            .finish_non_exhaustive()
    }
}

impl Correlator {
    /// Prepares the reference `y`.
    pub fn new(y: &[f64], planner: &mut FftPlanner<f64>) -> Self {
        let size = y.len().next_power_of_two().max(2);
        let forward = planner.plan_fft_forward(size);
        let inverse = planner.plan_fft_inverse(size);
        let mut spectrum: Vec<Complex<f64>> = y.iter().map(|&v| Complex::new(v, 0.0)).collect();
        spectrum.resize(size, Complex::new(0.0, 0.0));
        let scratch_len = forward
            .get_inplace_scratch_len()
            .max(inverse.get_inplace_scratch_len());
        let mut scratch = vec![Complex::new(0.0, 0.0); scratch_len];
        forward.process_with_scratch(&mut spectrum, &mut scratch);
        let mut prefix = vec![0.0; y.len() + 1];
        let mut prefix_sq = vec![0.0; y.len() + 1];
        for (i, v) in y.iter().enumerate() {
            prefix[i + 1] = prefix[i] + v;
            prefix_sq[i + 1] = prefix_sq[i] + v * v;
        }
        Correlator {
            size,
            forward,
            inverse,
            reference_spectrum: spectrum,
            prefix,
            prefix_sq,
            n: y.len(),
            buffer: vec![Complex::new(0.0, 0.0); size],
            scratch,
            stats_len: 0,
            window_stats: Vec::new(),
        }
    }

    /// Mean and n·σ of every reference window of `len` points, computed once per length.
    fn prepare_stats(&mut self, len: usize) {
        if self.stats_len == len {
            return;
        }
        let nq = len as f64;
        self.window_stats = (0..=(self.n - len))
            .map(|start| {
                let sum = self.prefix[start + len] - self.prefix[start];
                let sum_sq = self.prefix_sq[start + len] - self.prefix_sq[start];
                let mean = sum / nq;
                let var = (sum_sq / nq - mean * mean).max(0.0);
                (mean, nq * var.sqrt())
            })
            .collect();
        self.stats_len = len;
    }

    /// Σ q[k]·y[j + 1 − len + k] for every window end j (eq. 4.1), and the zero-normalised
    /// correlation of the same windows.
    pub fn scores(&mut self, query: &[f64], xcorr: &mut Vec<f64>, zncc: &mut Vec<f64>) {
        let (mut x2, mut z2) = (Vec::new(), Vec::new());
        self.scores_pair(query, &[], xcorr, zncc, &mut x2, &mut z2);
    }

    /// [`Correlator::scores`] for two queries of the same length at the cost of one: the
    /// second rides in the imaginary part (both correlations are real, so the inverse
    /// transform returns the first as its real part and the second, negated, as its
    /// imaginary part). An empty `second` is allowed.
    pub fn scores_pair(
        &mut self,
        first: &[f64],
        second: &[f64],
        xcorr: &mut Vec<f64>,
        zncc: &mut Vec<f64>,
        xcorr2: &mut Vec<f64>,
        zncc2: &mut Vec<f64>,
    ) {
        let len = first.len();
        for v in [&mut *xcorr, &mut *zncc, &mut *xcorr2, &mut *zncc2] {
            v.clear();
            v.resize(self.n, f64::NAN);
        }
        if len == 0 || len > self.n || !(second.is_empty() || second.len() == len) {
            return;
        }
        for (i, b) in self.buffer.iter_mut().enumerate() {
            let re = first.get(i).copied().unwrap_or(0.0);
            let im = second.get(i).copied().unwrap_or(0.0);
            *b = Complex::new(re, im);
        }
        self.forward
            .process_with_scratch(&mut self.buffer, &mut self.scratch);
        for (b, r) in self.buffer.iter_mut().zip(&self.reference_spectrum) {
            *b = b.conj() * r;
        }
        self.inverse
            .process_with_scratch(&mut self.buffer, &mut self.scratch);
        self.prepare_stats(len);
        self.finish(first, |c| c.re, xcorr, zncc);
        if !second.is_empty() {
            self.finish(second, |c| -c.im, xcorr2, zncc2);
        }
    }

    fn finish(
        &self,
        query: &[f64],
        part: impl Fn(&Complex<f64>) -> f64,
        xcorr: &mut [f64],
        zncc: &mut [f64],
    ) {
        let len = query.len();
        let scale = 1.0 / self.size as f64;
        let nq = len as f64;
        let q_mean = query.iter().sum::<f64>() / nq;
        let q_var = (query.iter().map(|v| v * v).sum::<f64>() / nq - q_mean * q_mean).max(0.0);
        let q_std = q_var.sqrt();
        for (start, &(y_mean, y_n_std)) in self.window_stats.iter().enumerate() {
            let end = start + len - 1;
            let c = part(&self.buffer[start]) * scale;
            xcorr[end] = c;
            let denominator = q_std * y_n_std;
            zncc[end] = if denominator > 0.0 {
                (c - nq * q_mean * y_mean) / denominator
            } else {
                0.0
            };
        }
    }
}

/// Cross-correlation by its definition, for testing the FFT path.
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

/// Index of the smallest finite score (the first on ties).
pub fn argmin(scores: &[f64]) -> Option<usize> {
    scores
        .iter()
        .enumerate()
        .filter(|(_, v)| v.is_finite())
        .fold(None, |best: Option<(usize, f64)>, (i, &v)| match best {
            Some((_, b)) if b <= v => best,
            _ => Some((i, v)),
        })
        .map(|(i, _)| i)
}

/// Index of the largest finite score (the first on ties).
pub fn argmax(scores: &[f64]) -> Option<usize> {
    scores
        .iter()
        .enumerate()
        .filter(|(_, v)| v.is_finite())
        .fold(None, |best: Option<(usize, f64)>, (i, &v)| match best {
            Some((_, b)) if b >= v => best,
            _ => Some((i, v)),
        })
        .map(|(i, _)| i)
}

/// How far the best score stands out from the best one at least `exclusion` indices away:
/// 0 (a tie) to 1 (nothing else comes close). `lower_is_better` for L1.
pub fn confidence(scores: &[f64], best: usize, exclusion: usize, lower_is_better: bool) -> f64 {
    let b = scores[best];
    let second = scores
        .iter()
        .enumerate()
        .filter(|(i, v)| v.is_finite() && i.abs_diff(best) > exclusion)
        .map(|(_, &v)| v)
        .fold(None, |acc: Option<f64>, v| {
            Some(match acc {
                None => v,
                Some(a) if lower_is_better => a.min(v),
                Some(a) => a.max(v),
            })
        });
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

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt as _, SeedableRng};

    fn random(n: usize, seed: u64) -> Vec<f64> {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        (0..n).map(|_| rng.random_range(-3.0..3.0)).collect()
    }

    #[test]
    fn the_diagonal_l1_equals_the_definition_and_finds_the_same_argmin() {
        let (x, y) = (random(150, 1), random(200, 2));
        let mut fast = Vec::new();
        let (long_x, long_y) = (random(3000, 4), random(2000, 5));
        let mut rows = L1Rows::new(&long_x, &long_y, 100);
        // A table too large to keep: only the window's rows, whatever the run's length.
        assert_eq!(rows.ring.len(), 101 * 2000);
        // In order, and back to an earlier window (which walks again from the start).
        for (i, len) in [(2999, 100), (1500, 30), (2000, 100), (99, 100)] {
            rows.scores(i, len, &mut fast);
            let brute = l1_brute(&long_x, &long_y, i, len);
            assert_eq!(fast.len(), brute.len());
            for (a, b) in fast.iter().zip(&brute) {
                assert!(
                    (a.is_nan() && b.is_nan()) || (a - b).abs() < 1e-9,
                    "{a} {b}"
                );
            }
        }
        let mut rows = L1Rows::new(&x, &y, 100);
        // A small table is kept whole.
        assert_eq!(rows.ring.len(), 151 * 200);
        for (i, len) in [
            (30, 1),
            (60, 61),
            (60, 20),
            (100, 100),
            (149, 50),
            (10, 5),
            (149, 100),
        ] {
            rows.scores(i, len, &mut fast);
            let brute = l1_brute(&x, &y, i, len);
            assert_eq!(fast.len(), brute.len());
            for (a, b) in fast.iter().zip(&brute) {
                assert!(
                    (a.is_nan() && b.is_nan()) || (a - b).abs() < 1e-9,
                    "{a} {b}"
                );
            }
            assert_eq!(argmin(&fast), argmin(&brute));
        }
    }

    #[test]
    fn the_fft_correlation_equals_the_definition_and_finds_the_same_argmax() {
        let y = random(300, 3);
        let mut planner = FftPlanner::new();
        let mut c = Correlator::new(&y, &mut planner);
        let (mut xc, mut zn) = (Vec::new(), Vec::new());
        for (seed, len) in [(4, 40), (5, 1), (6, 300), (7, 77)] {
            let q = random(len, seed);
            c.scores(&q, &mut xc, &mut zn);
            let brute = xcorr_brute(&q, &y);
            for (a, b) in xc.iter().zip(&brute) {
                assert!(
                    (a.is_nan() && b.is_nan()) || (a - b).abs() < 1e-9,
                    "{a} {b}"
                );
            }
            assert_eq!(argmax(&xc), argmax(&brute));
        }
        // Two queries in one transform give what each gives alone.
        let (q1, q2) = (random(50, 8), random(50, 9));
        let (mut a, mut b, mut c2, mut d) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
        c.scores_pair(&q1, &q2, &mut a, &mut b, &mut c2, &mut d);
        for (q, got) in [(&q1, &a), (&q2, &c2)] {
            let brute = xcorr_brute(q, &y);
            for (g, w) in got.iter().zip(&brute) {
                assert!((g.is_nan() && w.is_nan()) || (g - w).abs() < 1e-9);
            }
        }
        // A copy of a reference window correlates perfectly (ZNCC 1) where it came from.
        let q: Vec<f64> = y[100..160].iter().map(|v| 2.0 * v + 5.0).collect();
        c.scores(&q, &mut xc, &mut zn);
        assert_eq!(argmax(&zn), Some(159));
        assert!((zn[159] - 1.0).abs() < 1e-9);
    }

    #[test]
    fn fusion_rules() {
        assert_eq!(mode(&[10.0, 10.4, 50.0, 9.8, 70.0], 1.0), Some((10.0, 0.6)));
        // Two groups of two: the one nearer the start, at its median (numpy's: 10.2).
        let (at, share) = mode(&[10.0, 10.4, 50.0, 50.2, 70.0], 1.0).unwrap();
        assert!((at - 10.2).abs() < 1e-12 && share == 0.4, "{at} {share}");
        // All different: the one closest to the start.
        assert_eq!(mode(&[30.0, 20.0, 40.0], 1.0), Some((20.0, 1.0 / 3.0)));
        let scores = [5.0, 1.0, 4.0, 4.0, 2.0];
        assert_eq!(argmin(&scores), Some(1));
        assert!((confidence(&scores, 1, 1, true) - 0.5).abs() < 1e-12);
    }
}
