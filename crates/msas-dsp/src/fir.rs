//! Linear-phase FIR low-pass filters by the window method, equal to `scipy.signal.firwin`
//! (Hamming window, unit gain at DC), and a streaming filter that decimates 3-vectors.
//!
//! A linear-phase filter of odd length `N` delays every frequency by exactly `(N − 1) / 2`
//! samples, so a stream filtered by it keeps its timing when each output is dated by the
//! input sample at its centre: what a tracker needs, where a delay of 50 ms at 20 m/s is a
//! metre.

use std::collections::VecDeque;

use crate::FilterError;

/// The taps of a low-pass FIR filter of `numtaps` (odd) with its −6 dB edge at `cutoff_hz`,
/// as `scipy.signal.firwin(numtaps, cutoff_hz, fs=fs_hz)` gives them: the ideal low-pass's
/// impulse response under a Hamming window, scaled to unit gain at DC.
pub fn firwin_lowpass(numtaps: usize, cutoff_hz: f64, fs_hz: f64) -> Result<Vec<f64>, FilterError> {
    let nyquist = fs_hz / 2.0;
    if !(fs_hz.is_finite() && fs_hz > 0.0) {
        return Err(FilterError::Invalid(format!("sampling rate {fs_hz} Hz")));
    }
    if !(cutoff_hz > 0.0 && cutoff_hz < nyquist) {
        return Err(FilterError::Invalid(format!(
            "cutoff {cutoff_hz} Hz is not between 0 and the Nyquist frequency {nyquist} Hz"
        )));
    }
    if numtaps.is_multiple_of(2) || numtaps < 3 {
        return Err(FilterError::Invalid(format!(
            "a linear-phase FIR filter needs an odd number of taps (3 or more), not {numtaps}"
        )));
    }
    let c = cutoff_hz / nyquist;
    let alpha = 0.5 * (numtaps - 1) as f64;
    let sinc = |x: f64| {
        if x == 0.0 {
            1.0
        } else {
            (std::f64::consts::PI * x).sin() / (std::f64::consts::PI * x)
        }
    };
    let last = (numtaps - 1) as f64;
    let mut h: Vec<f64> = (0..numtaps)
        .map(|n| {
            let m = n as f64 - alpha;
            let window = 0.54 - 0.46 * (std::f64::consts::TAU * n as f64 / last).cos();
            c * sinc(c * m) * window
        })
        .collect();
    let gain: f64 = h.iter().sum();
    h.iter_mut().for_each(|x| *x /= gain);
    Ok(h)
}

/// Causal FIR filtering of `x` from rest, as `scipy.signal.lfilter(taps, 1.0, x)`.
pub fn lfilter_fir(taps: &[f64], x: &[f64]) -> Vec<f64> {
    (0..x.len())
        .map(|n| {
            taps.iter()
                .enumerate()
                .take(n + 1)
                .map(|(k, h)| h * x[n - k])
                .sum()
        })
        .collect()
}

/// A linear-phase FIR filter over a stream of 3-vectors that gives every `factor`-th output
/// once its window is full: output `k` is the filtered value at the input sample
/// [`delay`](Self::delay) samples before the newest.
#[derive(Debug, Clone)]
pub struct FirDecimator {
    taps: Vec<f64>,
    factor: usize,
    window: VecDeque<[f64; 3]>,
    since_output: usize,
}

impl FirDecimator {
    /// A filter with these taps (odd in number, symmetric) giving one output per `factor`
    /// inputs (at least 1).
    pub fn new(taps: Vec<f64>, factor: usize) -> Self {
        let len = taps.len();
        FirDecimator {
            taps,
            factor: factor.max(1),
            window: VecDeque::with_capacity(len),
            since_output: 0,
        }
    }

    /// How many samples behind the newest input an output lies.
    pub fn delay(&self) -> usize {
        self.taps.len() / 2
    }

    /// Forgets the inputs so far (after a gap in the stream).
    pub fn reset(&mut self) {
        self.window.clear();
        self.since_output = 0;
    }

    /// Takes one input; gives the filtered value at [`delay`](Self::delay) samples back when
    /// the window is full and this is an output sample.
    pub fn push(&mut self, x: [f64; 3]) -> Option<[f64; 3]> {
        if self.window.len() == self.taps.len() {
            self.window.pop_front();
        }
        self.window.push_back(x);
        if self.window.len() < self.taps.len() {
            return None;
        }
        self.since_output += 1;
        if self.since_output < self.factor {
            return None;
        }
        self.since_output = 0;
        let mut out = [0.0; 3];
        // The oldest input meets the last tap: y[n] = Σ h[k] x[n − k].
        for (h, v) in self.taps.iter().rev().zip(&self.window) {
            for i in 0..3 {
                out[i] += h * v[i];
            }
        }
        Some(out)
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn a_low_pass_keeps_a_slow_wave_on_time_and_removes_the_traction_frequency() {
        let fs = 200.0;
        let taps = firwin_lowpass(101, 7.0, fs).unwrap();
        let mut f = FirDecimator::new(taps, 5);
        let delay = f.delay();
        assert_eq!(delay, 50);
        let wave = |n: usize| (std::f64::consts::TAU * 1.5 * n as f64 / fs).sin();
        let traction = |n: usize| 20.0 * (std::f64::consts::TAU * 16.7 * n as f64 / fs).sin();
        let mut worst = 0.0f64;
        let mut outputs = 0;
        for n in 0..2000 {
            let x = wave(n) + traction(n);
            if let Some(y) = f.push([x, -x, 0.0]) {
                let centre = n - delay;
                worst = worst.max((y[0] - wave(centre)).abs());
                assert_eq!(y[1], -y[0]);
                outputs += 1;
            }
        }
        // 1.5 Hz passes at 0.99+, 16.7 Hz at 20 µT comes through below 0.05 µT.
        assert!(worst < 0.06, "worst {worst}");
        assert_eq!(outputs, (2000 - 100) / 5);
    }

    #[test]
    fn bad_designs_are_refused() {
        assert!(firwin_lowpass(100, 7.0, 200.0).is_err());
        assert!(firwin_lowpass(101, 100.0, 200.0).is_err());
        assert!(firwin_lowpass(101, 7.0, 0.0).is_err());
    }
}
