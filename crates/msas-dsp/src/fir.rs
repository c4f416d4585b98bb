//! Linear-phase FIR low-pass filters by the window method, equal to `scipy.signal.firwin`
//! (Hamming window, unit gain at DC), and a streaming filter that decimates 3-vectors.
//!
//! A linear-phase filter of odd length `N` delays every frequency by exactly `(N − 1) / 2`
//! samples, so a stream filtered by it keeps its timing when each output is dated by the
//! input sample at its centre: what a tracker needs, where a delay of 50 ms at 20 m/s is a
//! metre.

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
    /// The taps, last first: the oldest input of the window meets the last tap.
    reversed: Vec<f64>,
    factor: usize,
    /// Per axis, the window twice over (each input written at `next` and `next + taps`), so
    /// that the last `taps` inputs are always one contiguous slice.
    ring: [Vec<f64>; 3],
    next: usize,
    filled: usize,
    since_output: usize,
}

impl FirDecimator {
    /// A filter with these taps (odd in number, symmetric) giving one output per `factor`
    /// inputs (at least 1).
    pub fn new(taps: Vec<f64>, factor: usize) -> Self {
        let len = taps.len();
        let mut reversed = taps;
        reversed.reverse();
        FirDecimator {
            reversed,
            factor: factor.max(1),
            ring: std::array::from_fn(|_| vec![0.0; 2 * len]),
            next: 0,
            filled: 0,
            since_output: 0,
        }
    }

    /// How many samples behind the newest input an output lies.
    pub fn delay(&self) -> usize {
        self.reversed.len() / 2
    }

    /// Forgets the inputs so far (after a gap in the stream).
    pub fn reset(&mut self) {
        self.filled = 0;
        self.since_output = 0;
    }

    /// Takes one input; gives the filtered value at [`delay`](Self::delay) samples back when
    /// the window is full and this is an output sample.
    pub fn push(&mut self, x: [f64; 3]) -> Option<[f64; 3]> {
        let len = self.reversed.len();
        if len == 0 {
            return None;
        }
        for (ring, v) in self.ring.iter_mut().zip(x) {
            ring[self.next] = v;
            ring[self.next + len] = v;
        }
        self.next = (self.next + 1) % len;
        self.filled = (self.filled + 1).min(len);
        if self.filled < len {
            return None;
        }
        self.since_output += 1;
        if self.since_output < self.factor {
            return None;
        }
        self.since_output = 0;
        // y[n] = Σ h[k] x[n − k], over the window oldest first.
        let window = self.next..self.next + len;
        Some(std::array::from_fn(|axis| {
            dot(&self.reversed, &self.ring[axis][window.clone()])
        }))
    }
}

/// Σ a[i] b[i] in four interleaved sums, which the processor adds side by side (one running
/// sum waits for each addition before the next) and the compiler can put in vector lanes.
fn dot(a: &[f64], b: &[f64]) -> f64 {
    let mut sums = [0.0; 4];
    let (a4, b4) = (a.chunks_exact(4), b.chunks_exact(4));
    let (a_rest, b_rest) = (a4.remainder(), b4.remainder());
    for (x, y) in a4.zip(b4) {
        for i in 0..4 {
            sums[i] += x[i] * y[i];
        }
    }
    let rest: f64 = a_rest.iter().zip(b_rest).map(|(x, y)| x * y).sum();
    (sums[0] + sums[1]) + (sums[2] + sums[3]) + rest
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
    fn the_stream_gives_the_direct_convolution_after_a_reset_too() {
        // Taps of any length and shape, also those the four sums do not divide.
        for numtaps in [1usize, 3, 5, 8, 101] {
            let taps: Vec<f64> = (0..numtaps)
                .map(|k| ((k * 7 + 3) % 11) as f64 - 4.5)
                .collect();
            let x: Vec<f64> = (0..400).map(|n| (n as f64 * 0.37).sin() * 50.0).collect();
            let direct = lfilter_fir(&taps, &x);
            let mut f = FirDecimator::new(taps.clone(), 1);
            // A first stretch, forgotten at the reset.
            for v in &x[..numtaps + 10] {
                f.push([*v * 3.0, 1.0, 2.0]);
            }
            f.reset();
            for (n, v) in x.iter().enumerate() {
                let out = f.push([*v, -*v, 0.0]);
                if n + 1 < numtaps {
                    assert_eq!(out, None);
                    continue;
                }
                let out = out.unwrap();
                assert!(
                    (out[0] - direct[n]).abs() < 1e-9 * (1.0 + direct[n].abs()),
                    "{n}"
                );
                assert_eq!(out[1], -out[0]);
                assert_eq!(out[2], 0.0);
            }
        }
    }

    #[test]
    fn bad_designs_are_refused() {
        assert!(firwin_lowpass(100, 7.0, 200.0).is_err());
        assert!(firwin_lowpass(101, 100.0, 200.0).is_err());
        assert!(firwin_lowpass(101, 7.0, 0.0).is_err());
    }
}
