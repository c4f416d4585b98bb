//! The transit detector both neighbouring-train analyses use: on a platform over time
//! (`neighbor-train`) and in motion over distance (`localize --exclude-disturbed`).
//!
//! Each sensor's disturbance is given as a ratio to its own floor on a common grid (the
//! filtered field's moving RMS on a platform, the residual against the route's map in
//! motion). A stretch begins where some sensor's ratio exceeds [`Thresholds::enter`], extends
//! while the largest stays above [`Thresholds::leave`], and merges with one closer than
//! [`Thresholds::merge`]. A train's pattern is synchronised across the array while the
//! currents' residual and sensor noise are not, so a stretch only counts when the sensors'
//! signals correlate with the most disturbed one's ([`coherence`]); the side is that sensor's.

use super::kinds::Side;
use super::stats::{correlation, median};

/// The thresholds of the detector; the same on a platform and in motion (thesis §5.2).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Thresholds {
    /// A stretch begins where some sensor's ratio exceeds this.
    pub enter: f64,
    /// A quieter piece within the merge distance of a stretch joins it where its ratio
    /// exceeds this (a train that stops in front of the array is silent in the band while it
    /// stands, and leaves more weakly than it came).
    pub join: f64,
    /// …and lasts while the largest ratio stays above this.
    pub leave: f64,
    /// Median |correlation| with the most disturbed sensor, at least.
    pub min_coherence: f64,
}

/// The thresholds both analyses use.
pub const THRESHOLDS: Thresholds = Thresholds {
    enter: 8.0,
    join: 4.0,
    leave: 2.0,
    min_coherence: 0.5,
};

/// Per grid point, the largest of the sensors' ratios.
pub fn largest(ratio: &[Vec<f64>]) -> Vec<f64> {
    let n = ratio.iter().map(Vec::len).min().unwrap_or(0);
    (0..n)
        .map(|i| ratio.iter().map(|r| r[i]).fold(0.0, f64::max))
        .collect()
}

/// The stretches (first and last grid point, inclusive) where `largest` rises above
/// `t.enter`, each extended while above `t.leave` (across dips below it of at most `bridge`
/// points: a passing train's field has zero crossings and beats, which noise can push under
/// the threshold) but not into the first or last `guard` points, merged when at most `merge`
/// points apart.
pub fn stretches(
    largest: &[f64],
    t: &Thresholds,
    merge: usize,
    guard: usize,
    bridge: usize,
) -> Vec<(usize, usize)> {
    let n = largest.len();
    let end = n.saturating_sub(guard);
    // The first (last) point of the run above `leave` around `a` (`b`), across dips of at
    // most `bridge` points.
    let back = |mut a: usize| loop {
        let reach = a.saturating_sub(bridge + 1).max(guard);
        match (reach..a).rev().find(|&k| largest[k] > t.leave) {
            Some(k) => a = k,
            None => return a,
        }
    };
    let forth = |mut b: usize| loop {
        let reach = (b + bridge + 2).min(end);
        match (b + 1..reach).find(|&k| largest[k] > t.leave) {
            Some(k) => b = k,
            None => return b,
        }
    };
    let mut out: Vec<(usize, usize)> = Vec::new();
    let mut i = guard;
    while i < end {
        if largest[i] <= t.enter {
            i += 1;
            continue;
        }
        let (mut a, mut b) = (back(i), forth(i));
        // Quieter pieces within `merge` join, before and after.
        while let Some(k) = (a.saturating_sub(merge).max(guard)..a).find(|&k| largest[k] > t.join) {
            a = back(k);
        }
        while let Some(k) = (b + 1..(b + merge + 1).min(end))
            .rev()
            .find(|&k| largest[k] > t.join)
        {
            b = forth(k);
        }
        match out.last_mut() {
            Some(last) if a <= last.1 + merge => last.1 = last.1.max(b),
            _ => out.push((a, b)),
        }
        i = b + 1;
    }
    out
}

/// Per sensor, its largest ratio in `from..=to`.
pub fn peaks(ratio: &[Vec<f64>], from: usize, to: usize) -> Vec<f64> {
    ratio
        .iter()
        .map(|r| r[from..=to].iter().copied().fold(0.0, f64::max))
        .collect()
}

/// The index of the largest value (the first on ties); 0 when empty.
pub fn nearest(peaks: &[f64]) -> usize {
    (0..peaks.len()).fold(0, |m, k| if peaks[k] > peaks[m] { k } else { m })
}

/// Median |correlation| of every sensor's signal with sensor `nearest`'s over `from..to`;
/// 1 when `nearest` is the only sensor.
pub fn coherence(signals: &[&[f64]], nearest: usize, from: usize, to: usize) -> f64 {
    let reference = &signals[nearest][from..to];
    let values: Vec<f64> = (0..signals.len())
        .filter(|&k| k != nearest)
        .map(|k| correlation(&signals[k][from..to], reference).abs())
        .collect();
    median(&values).unwrap_or(1.0)
}

/// The side of the array sensor `nearest` of `count` is on.
pub fn side(nearest: usize, count: usize) -> Side {
    Side::of(nearest, count)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_stretch_spans_from_where_it_rises_above_leave_to_where_it_falls_back() {
        //            0    1    2    3    4     5    6    7    8    9   10   11
        let ratio = [1.0, 1.0, 3.0, 5.0, 20.0, 9.0, 3.0, 1.0, 1.0, 9.5, 1.0, 1.0];
        assert_eq!(
            stretches(&ratio, &THRESHOLDS, 0, 0, 0),
            vec![(2, 6), (9, 9)]
        );
        // Closer than the merge distance: one stretch.
        assert_eq!(stretches(&ratio, &THRESHOLDS, 3, 0, 0), vec![(2, 9)]);
        // Inside the guard: nothing.
        assert_eq!(stretches(&ratio, &THRESHOLDS, 0, 3, 0), vec![(3, 6)]);
        assert!(stretches(&[7.9; 20], &THRESHOLDS, 0, 0, 0).is_empty());
        // A dip of one point under `leave` ends the stretch, unless bridged.
        let dipped = [1.0, 3.0, 1.5, 3.0, 20.0, 3.0, 1.9, 1.9, 3.0, 1.0];
        assert_eq!(stretches(&dipped, &THRESHOLDS, 0, 0, 0), vec![(3, 5)]);
        assert_eq!(stretches(&dipped, &THRESHOLDS, 0, 0, 1), vec![(1, 5)]);
        assert_eq!(stretches(&dipped, &THRESHOLDS, 0, 0, 2), vec![(1, 8)]);
        // A quieter piece (above `join`, never `enter`) within the merge distance joins.
        let stop = [
            1.0, 5.0, 3.0, 1.0, 1.0, 20.0, 3.0, 1.0, 1.0, 1.0, 4.5, 1.0, 1.0,
        ];
        assert_eq!(stretches(&stop, &THRESHOLDS, 0, 0, 0), vec![(5, 6)]);
        assert_eq!(stretches(&stop, &THRESHOLDS, 4, 0, 0), vec![(1, 10)]);
        // Noise that never reaches `join` does not.
        let noise = [1.0, 3.5, 1.0, 20.0, 1.0, 3.9, 1.0];
        assert_eq!(stretches(&noise, &THRESHOLDS, 3, 0, 0), vec![(3, 3)]);
    }

    #[test]
    fn coherent_signals_correlate_and_the_side_is_the_nearest_sensors() {
        let base: Vec<f64> = (0..200).map(|i| (i as f64 / 7.0).sin()).collect();
        let scaled: Vec<Vec<f64>> = (1..=5)
            .map(|k| base.iter().map(|v| v * k as f64).collect())
            .collect();
        let refs: Vec<&[f64]> = scaled.iter().map(Vec::as_slice).collect();
        assert!((coherence(&refs, 4, 0, 200) - 1.0).abs() < 1e-12);
        let noise: Vec<Vec<f64>> = (0..5)
            .map(|k| {
                (0..200)
                    .map(|i| (((i * 7919 + k * 104_729) % 211) as f64 / 211.0) - 0.5)
                    .collect()
            })
            .collect();
        let refs: Vec<&[f64]> = noise.iter().map(Vec::as_slice).collect();
        assert!(coherence(&refs, 0, 0, 200) < THRESHOLDS.min_coherence);
        assert_eq!(nearest(&[1.0, 3.0, 2.0]), 1);
        assert_eq!(side(4, 5), Side::Right);
        assert_eq!(side(0, 5), Side::Left);
    }
}
