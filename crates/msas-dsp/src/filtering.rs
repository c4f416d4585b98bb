//! Applying second-order sections: forward, from a steady state, zero-phase, and zero-phase in
//! bounded memory.

use crate::{FilterError, Section};

/// Filters `x` through the sections (direct form II transposed), from the state `zi`
/// (per section, two values), returning the output; `zi` ends as the final state.
pub fn sosfilt(sos: &[Section], x: &[f64], zi: &mut [[f64; 2]]) -> Vec<f64> {
    x.iter()
        .map(|&sample| sosfilt_sample(sos, zi, sample))
        .collect()
}

/// One sample of [`sosfilt`]: `x` through the sections from the state `zi`, which moves on.
pub fn sosfilt_sample(sos: &[Section], zi: &mut [[f64; 2]], x: f64) -> f64 {
    let mut v = x;
    for (s, z) in sos.iter().zip(zi.iter_mut()) {
        let out = s[0] * v + z[0];
        z[0] = s[1] * v - s[4] * out + z[1];
        z[1] = s[2] * v - s[5] * out;
        v = out;
    }
    v
}

/// The initial state for a step response at steady state (scipy's `sosfilt_zi`).
pub fn sosfilt_zi(sos: &[Section]) -> Vec<[f64; 2]> {
    let mut scale = 1.0;
    sos.iter()
        .map(|s| {
            let (b0, b1, b2, a1, a2) = (s[0], s[1], s[2], s[4], s[5]);
            // Solve (I − companion(a)ᵀ)·zi = b[1:] − a[1:]·b0 for one section.
            let (r0, r1) = (b1 - a1 * b0, b2 - a2 * b0);
            let zi0 = (r0 + r1) / (1.0 + a1 + a2);
            let zi1 = r1 - a2 * zi0;
            let z = [scale * zi0, scale * zi1];
            scale *= (b0 + b1 + b2) / (1.0 + a1 + a2);
            z
        })
        .collect()
}

/// Zero-phase filtering: forward, then backward, with odd extension of `3 × (2·sections + 1)`
/// samples (less one for every section that is first order) at both ends, like
/// `scipy.signal.sosfiltfilt(sos, x)`.
pub fn sosfiltfilt(sos: &[Section], x: &[f64]) -> Result<Vec<f64>, FilterError> {
    let first_order = sos
        .iter()
        .filter(|s| s[2] == 0.0)
        .count()
        .min(sos.iter().filter(|s| s[5] == 0.0).count());
    let ntaps = 2 * sos.len() + 1 - first_order;
    let padlen = 3 * ntaps;
    let n = x.len();
    if n <= padlen {
        return Err(FilterError::TooShort { len: n, padlen });
    }
    let mut ext = Vec::with_capacity(n + 2 * padlen);
    ext.extend((1..=padlen).rev().map(|i| 2.0 * x[0] - x[i]));
    ext.extend_from_slice(x);
    ext.extend((1..=padlen).map(|i| 2.0 * x[n - 1] - x[n - 1 - i]));
    let zi = sosfilt_zi(sos);
    let mut state: Vec<[f64; 2]> = zi.iter().map(|z| [z[0] * ext[0], z[1] * ext[0]]).collect();
    let mut y = sosfilt(sos, &ext, &mut state);
    y.reverse();
    let y0 = y[0];
    let mut state: Vec<[f64; 2]> = zi.iter().map(|z| [z[0] * y0, z[1] * y0]).collect();
    let mut y = sosfilt(sos, &y, &mut state);
    y.reverse();
    Ok(y[padlen..padlen + n].to_vec())
}

/// How many samples the sections' impulse response takes to fall below `tolerance` times its
/// peak (and stay there for as long again): the margin that makes [`StreamingFiltFilt`]
/// equal to [`sosfiltfilt`] to that tolerance. At most ten million.
pub fn settling_samples(sos: &[Section], tolerance: f64) -> usize {
    let mut state = vec![[0.0; 2]; sos.len()];
    let mut peak = 0.0f64;
    let mut last_above = 0;
    let mut input = [1.0];
    for i in 0..10_000_000 {
        let y = sosfilt(sos, &input, &mut state)[0].abs();
        input[0] = 0.0;
        peak = peak.max(y);
        if y > tolerance * peak {
            last_above = i;
        } else if i > 2 * last_above + 64 {
            break;
        }
    }
    last_above + 1
}

/// Zero-phase filtering of a signal too long to hold in memory, in overlapping blocks: each
/// block is filtered with [`sosfiltfilt`] together with `margin` samples either side, and
/// only its middle is kept. With a margin of [`settling_samples`] the result equals filtering
/// the whole signal at once to that tolerance (the ends, where the whole signal's odd
/// extension applies, are handled exactly as [`sosfiltfilt`] does). It holds at most
/// `block + 2·margin` samples.
#[derive(Debug, Clone)]
pub struct StreamingFiltFilt {
    sos: Vec<Section>,
    block: usize,
    margin: usize,
    /// Samples from absolute index `buffer_start` on.
    pub(crate) buffer: Vec<f64>,
    buffer_start: usize,
    /// Absolute index of the next output sample.
    emitted: usize,
}

impl StreamingFiltFilt {
    /// A filter emitting `block` samples at a time, with `margin` samples of overlap.
    pub fn new(sos: &[Section], block: usize, margin: usize) -> Self {
        StreamingFiltFilt {
            sos: sos.to_vec(),
            block: block.max(1),
            margin,
            buffer: Vec::with_capacity(block + 2 * margin),
            buffer_start: 0,
            emitted: 0,
        }
    }

    /// The most samples it ever holds.
    pub fn capacity_bound(&self) -> usize {
        self.block + 2 * self.margin
    }

    /// Feeds samples; `out` receives the filtered signal in order, a block at a time.
    pub fn push(&mut self, mut x: &[f64], out: &mut dyn FnMut(&[f64])) -> Result<(), FilterError> {
        while !x.is_empty() {
            let wanted = (self.emitted - self.buffer_start) + self.block + self.margin;
            let take = (wanted - self.buffer.len()).min(x.len());
            self.buffer.extend_from_slice(&x[..take]);
            x = &x[take..];
            if self.buffer.len() == wanted {
                let y = sosfiltfilt(&self.sos, &self.buffer)?;
                let from = self.emitted - self.buffer_start;
                out(&y[from..from + self.block]);
                self.emitted += self.block;
                let keep_from = self.emitted.saturating_sub(self.margin);
                self.buffer.drain(..keep_from - self.buffer_start);
                self.buffer_start = keep_from;
            }
        }
        Ok(())
    }

    /// Ends the signal: `out` receives the rest.
    pub fn finish(mut self, out: &mut dyn FnMut(&[f64])) -> Result<(), FilterError> {
        if self.buffer.len() > self.emitted - self.buffer_start {
            let y = sosfiltfilt(&self.sos, &self.buffer)?;
            out(&y[self.emitted - self.buffer_start..]);
        }
        self.buffer.clear();
        Ok(())
    }
}
