//! Small statistics shared by the analyses: the one median, moving RMS, correlation.

/// RMS of `y` over windows of ±`half` samples, every `step` samples.
pub fn moving_rms(y: &[f64], half: usize, step: usize) -> Vec<f64> {
    let mut prefix = vec![0.0; y.len() + 1];
    for (i, v) in y.iter().enumerate() {
        prefix[i + 1] = prefix[i] + v * v;
    }
    (0..y.len())
        .step_by(step)
        .map(|i| {
            let (a, b) = (i.saturating_sub(half), (i + half + 1).min(y.len()));
            ((prefix[b] - prefix[a]) / (b - a) as f64).sqrt()
        })
        .collect()
}

/// [`moving_rms`] on a signal fed a piece at a time: the same values, holding the prefix sums
/// of one window.
#[derive(Debug, Clone)]
pub struct MovingRms {
    half: usize,
    step: usize,
    /// Prefix sums of squares P[base], P[base + 1], …, P[count].
    prefix: std::collections::VecDeque<f64>,
    base: usize,
    total: f64,
    count: usize,
    next: usize,
}

impl MovingRms {
    /// RMS over ±`half` samples, every `step` samples.
    pub fn new(half: usize, step: usize) -> Self {
        MovingRms {
            half,
            step: step.max(1),
            prefix: std::collections::VecDeque::from([0.0]),
            base: 0,
            total: 0.0,
            count: 0,
            next: 0,
        }
    }

    fn emit(&self, i: usize, b: usize) -> f64 {
        let a = i.saturating_sub(self.half);
        let p = |k: usize| self.prefix[k - self.base];
        ((p(b) - p(a)) / (b - a) as f64).sqrt()
    }

    /// Feeds samples; the values whose window is complete go to `out`.
    pub fn push(&mut self, y: &[f64], out: &mut Vec<f64>) {
        for v in y {
            self.total += v * v;
            self.count += 1;
            self.prefix.push_back(self.total);
            while self.next + self.half < self.count {
                out.push(self.emit(self.next, self.next + self.half + 1));
                self.next += self.step;
            }
            while self.base < self.next.saturating_sub(self.half).min(self.count) {
                self.prefix.pop_front();
                self.base += 1;
            }
        }
    }

    /// Ends the signal: the last values, whose windows the end cuts, go to `out`.
    pub fn finish(mut self, out: &mut Vec<f64>) {
        while self.next < self.count {
            out.push(self.emit(self.next, self.count));
            self.next += self.step;
        }
    }
}

/// The median of the finite values: the middle one, or the mean of the two middle ones for
/// an even count (as numpy's); `None` when there is none.
pub fn median(values: &[f64]) -> Option<f64> {
    let mut v: Vec<f64> = values.iter().copied().filter(|x| x.is_finite()).collect();
    let n = v.len();
    if n == 0 {
        return None;
    }
    let (_, &mut upper, _) = v.select_nth_unstable_by(n / 2, f64::total_cmp);
    if n % 2 == 1 {
        return Some(upper);
    }
    let lower = v[..n / 2].iter().copied().fold(f64::NEG_INFINITY, f64::max);
    Some((lower + upper) / 2.0)
}

/// Pearson correlation of two series over their common length (0 when one is constant or
/// empty).
pub fn correlation(a: &[f64], b: &[f64]) -> f64 {
    let len = a.len().min(b.len());
    if len == 0 {
        return 0.0;
    }
    let (a, b) = (&a[..len], &b[..len]);
    let n = len as f64;
    let (ma, mb) = (a.iter().sum::<f64>() / n, b.iter().sum::<f64>() / n);
    let (mut c, mut va, mut vb) = (0.0, 0.0, 0.0);
    for (x, y) in a.iter().zip(b) {
        c += (x - ma) * (y - mb);
        va += (x - ma).powi(2);
        vb += (y - mb).powi(2);
    }
    if va > 0.0 && vb > 0.0 {
        c / (va * vb).sqrt()
    } else {
        0.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn correlation_of_series_of_unequal_length_is_that_of_their_common_part() {
        // numpy.corrcoef([1, 2, 3], [2, 4, 7])[0, 1]
        let expected = 0.993_399_267_798_783_2;
        let r = correlation(&[1.0, 2.0, 3.0, 100.0, -50.0], &[2.0, 4.0, 7.0]);
        assert!((r - expected).abs() < 1e-12, "{r}");
        assert_eq!(correlation(&[], &[1.0]), 0.0);
    }

    #[test]
    fn the_median_is_the_middle_value_or_the_mean_of_the_middle_two() {
        // numpy.median of the same lists.
        assert_eq!(median(&[5.0, 1.0, 3.0]), Some(3.0));
        assert_eq!(median(&[5.0, 1.0, 3.0, 100.0]), Some(4.0));
        assert_eq!(median(&[2.0, 2.0]), Some(2.0));
        assert_eq!(median(&[7.0]), Some(7.0));
        assert_eq!(median(&[f64::NAN, 1.0, 9.0, f64::INFINITY]), Some(5.0));
        assert_eq!(median(&[]), None);
        assert_eq!(median(&[f64::NAN]), None);
    }

    #[test]
    fn streaming_moving_rms_equals_moving_rms() {
        let y: Vec<f64> = (0..5_003)
            .map(|i| (i as f64 * 0.01).sin() * (1.0 + (i % 7) as f64))
            .collect();
        for (half, step, piece) in [(50, 20, 333), (0, 1, 10), (7, 3, 1), (3000, 500, 4000)] {
            let whole = moving_rms(&y, half, step);
            let mut m = MovingRms::new(half, step);
            let mut streamed = Vec::new();
            for chunk in y.chunks(piece) {
                m.push(chunk, &mut streamed);
            }
            m.finish(&mut streamed);
            assert_eq!(whole.len(), streamed.len(), "{half} {step}");
            for (a, b) in whole.iter().zip(&streamed) {
                assert!((a - b).abs() < 1e-9, "{half} {step}: {a} {b}");
            }
        }
    }

    #[test]
    fn moving_rms_of_a_constant_is_the_constant_and_correlation_sees_a_sign() {
        assert!(moving_rms(&[3.0; 50], 4, 5)
            .iter()
            .all(|v| (v - 3.0).abs() < 1e-12));
        let a: Vec<f64> = (0..100).map(|i| (i as f64 / 5.0).sin()).collect();
        let b: Vec<f64> = a.iter().map(|v| -2.0 * v + 1.0).collect();
        assert!((correlation(&a, &b) + 1.0).abs() < 1e-12);
        assert_eq!(correlation(&a, &[1.0; 100]), 0.0);
    }
}
