//! Welch's power spectral density, on a whole signal and on a stream.

use crate::C;

/// Welch's power spectral density, like `scipy.signal.welch(x, fs, nperseg=nperseg)`:
/// periodic Hann window, half-overlapping segments, each with its mean removed, one-sided
/// density (units² per Hz). Returns the frequencies (Hz) and the densities.
pub fn welch(x: &[f64], fs_hz: f64, nperseg: usize) -> (Vec<f64>, Vec<f64>) {
    let nperseg = nperseg.min(x.len()).max(1);
    let step = (nperseg - nperseg / 2).max(1);
    let window = hann(nperseg);
    let scale = 1.0 / (fs_hz * window.iter().map(|w| w * w).sum::<f64>());
    let bins = nperseg / 2 + 1;
    let mut planner = rustfft::FftPlanner::new();
    let fft = planner.plan_fft_forward(nperseg);
    let mut sum = vec![0.0; bins];
    let mut segments = 0usize;
    let mut buffer = vec![C::new(0.0, 0.0); nperseg];
    let mut start = 0;
    while start + nperseg <= x.len() {
        let seg = &x[start..start + nperseg];
        let mean = seg.iter().sum::<f64>() / nperseg as f64;
        for ((b, v), w) in buffer.iter_mut().zip(seg).zip(&window) {
            *b = C::new((v - mean) * w, 0.0);
        }
        fft.process(&mut buffer);
        for (s, b) in sum.iter_mut().zip(&buffer) {
            *s += b.norm_sqr() * scale;
        }
        segments += 1;
        start += step;
    }
    one_sided(&sum, segments, nperseg, fs_hz)
}

/// Frequencies and one-sided densities from the sum of `segments` periodograms.
fn one_sided(sum: &[f64], segments: usize, nperseg: usize, fs_hz: f64) -> (Vec<f64>, Vec<f64>) {
    let bins = nperseg / 2 + 1;
    let n = segments.max(1) as f64;
    let psd = sum
        .iter()
        .enumerate()
        .map(|(k, v)| {
            // One-sided: double everything but DC and (for even lengths) Nyquist.
            let double = k != 0 && !(nperseg.is_multiple_of(2) && k == bins - 1);
            v / n * if double { 2.0 } else { 1.0 }
        })
        .collect();
    let freqs = (0..bins)
        .map(|k| k as f64 * fs_hz / nperseg as f64)
        .collect();
    (freqs, psd)
}

/// [`welch`] on a signal fed a piece at a time, holding one segment: the same segments, the
/// same result, whatever the signal's length.
pub struct StreamingWelch {
    fs_hz: f64,
    nperseg: usize,
    step: usize,
    /// The last `nperseg` samples, oldest first once full.
    ring: Vec<f64>,
    seen: usize,
    sum: Vec<f64>,
    segments: usize,
    fft: std::sync::Arc<dyn rustfft::Fft<f64>>,
    buffer: Vec<C>,
    window: Vec<f64>,
}

impl std::fmt::Debug for StreamingWelch {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("StreamingWelch")
            .field("nperseg", &self.nperseg)
            .field("segments", &self.segments)
            .finish_non_exhaustive()
    }
}

fn hann(n: usize) -> Vec<f64> {
    (0..n)
        .map(|i| 0.5 - 0.5 * (std::f64::consts::TAU * i as f64 / n as f64).cos())
        .collect()
}

impl StreamingWelch {
    /// Welch's estimate at `fs_hz` with segments of `nperseg` samples.
    pub fn new(fs_hz: f64, nperseg: usize) -> Self {
        let nperseg = nperseg.max(1);
        let mut planner = rustfft::FftPlanner::new();
        StreamingWelch {
            fs_hz,
            nperseg,
            step: (nperseg - nperseg / 2).max(1),
            ring: Vec::with_capacity(nperseg),
            seen: 0,
            sum: vec![0.0; nperseg / 2 + 1],
            segments: 0,
            fft: planner.plan_fft_forward(nperseg),
            buffer: vec![C::new(0.0, 0.0); nperseg],
            window: hann(nperseg),
        }
    }

    /// Feeds samples.
    pub fn push(&mut self, x: &[f64]) {
        for &v in x {
            if self.ring.len() < self.nperseg {
                self.ring.push(v);
            } else {
                self.ring[self.seen % self.nperseg] = v;
            }
            self.seen += 1;
            if self.seen >= self.nperseg && (self.seen - self.nperseg).is_multiple_of(self.step) {
                self.segment();
            }
        }
    }

    fn segment(&mut self) {
        let n = self.nperseg;
        // The segment is the last n samples: from the oldest in the ring on.
        let oldest = if self.seen > n { self.seen % n } else { 0 };
        // Summed in the segment's order, as welch sums it.
        let mean = (0..n).map(|k| self.ring[(oldest + k) % n]).sum::<f64>() / n as f64;
        let scale = 1.0 / (self.fs_hz * self.window.iter().map(|w| w * w).sum::<f64>());
        for (k, b) in self.buffer.iter_mut().enumerate() {
            *b = C::new((self.ring[(oldest + k) % n] - mean) * self.window[k], 0.0);
        }
        self.fft.process(&mut self.buffer);
        for (s, b) in self.sum.iter_mut().zip(&self.buffer) {
            *s += b.norm_sqr() * scale;
        }
        self.segments += 1;
    }

    /// The frequencies (Hz) and densities, as [`welch`] gives them for everything pushed (a
    /// signal shorter than a segment is one segment of its length).
    pub fn finish(self) -> (Vec<f64>, Vec<f64>) {
        if self.seen < self.nperseg {
            return welch(&self.ring, self.fs_hz, self.nperseg);
        }
        one_sided(&self.sum, self.segments, self.nperseg, self.fs_hz)
    }
}
