//! Filter design and filtering for the MSAS toolkit: linear-phase FIR low-pass filters
//! ([`fir`]) and IIR Butterworth and Chebyshev type II (low-pass, high-pass,
//! band-pass, band-stop) as second-order sections, notch filters, and forward or zero-phase
//! filtering, equal to `scipy.signal` (`firwin`, `lfilter`, `butter`, `cheby2`, `iirnotch` with `output='sos'`,
//! `sosfilt`, `sosfiltfilt` with odd padding) to rounding.
//!
//! The design follows the textbook route scipy takes, step for step, so that the sections
//! come out paired and ordered the same way: analog prototype (zeros, poles, gain), frequency
//! transformation with pre-warped edges, bilinear transform, and scipy's "nearest" pairing
//! of poles and zeros into sections, the poles nearest the unit circle last.

#![deny(missing_docs)]

use rustfft::num_complex::Complex;

mod design;
mod filtering;
pub mod fir;
mod spectral;

pub use design::{butter, cheb2ord, cheby2, neighbor_train_chain, notch, Edges};
pub use filtering::{
    settling_samples, sosfilt, sosfilt_sample, sosfilt_zi, sosfiltfilt, StreamingFiltFilt,
};
pub use fir::{firwin_lowpass, lfilter_fir, FirDecimator};
pub use spectral::{welch, StreamingWelch};

type C = Complex<f64>;

/// One second-order section: b0, b1, b2, a0 (= 1), a1, a2.
pub type Section = [f64; 6];

/// Filter band.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Band {
    /// Pass below the edge.
    LowPass(f64),
    /// Pass above the edge.
    HighPass(f64),
    /// Pass between the edges.
    BandPass(f64, f64),
    /// Stop between the edges.
    BandStop(f64, f64),
}

/// Why a filter cannot be designed or applied.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FilterError {
    /// An edge is not strictly between 0 and the Nyquist frequency, or the edges are not in order.
    #[error("filter edge frequencies must lie strictly between 0 and the Nyquist frequency ({nyquist_hz} Hz), in increasing order")]
    BadEdges {
        /// Half the sampling rate.
        nyquist_hz: f64,
    },
    /// The order is zero.
    #[error("the filter order must be at least 1")]
    BadOrder,
    /// The stop-band attenuation is not positive.
    #[error("the stop-band attenuation must be positive (dB)")]
    BadAttenuation,
    /// The signal is too short for the padding of zero-phase filtering.
    #[error("the signal has {len} samples; zero-phase filtering with these sections needs more than {padlen}")]
    TooShort {
        /// Samples given.
        len: usize,
        /// Padding needed.
        padlen: usize,
    },
    /// A FIR design that cannot be made (its length or cutoff).
    #[error("{0}")]
    Invalid(String),
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_butterworth_low_pass_has_unit_dc_gain_and_minus_3_db_at_the_edge() {
        let sos = butter(4, Band::LowPass(10.0), 200.0).unwrap();
        assert_eq!(sos.len(), 2);
        let gain = |f: f64| {
            let w = 2.0 * std::f64::consts::PI * f / 200.0;
            let e1 = C::new(0.0, -w).exp();
            let e2 = e1 * e1;
            sos.iter().fold(1.0, |g, s| {
                let num = C::new(s[0], 0.0) + e1 * s[1] + e2 * s[2];
                let den = C::new(s[3], 0.0) + e1 * s[4] + e2 * s[5];
                g * (num / den).norm()
            })
        };
        assert!((gain(0.0) - 1.0).abs() < 1e-12);
        assert!((gain(10.0) - 0.5f64.sqrt()).abs() < 1e-9);
    }

    #[test]
    fn zero_phase_filtering_keeps_a_passband_sine_in_place() {
        let sos = cheby2(4, 40.0, Band::BandPass(1.0, 5.0), 200.0).unwrap();
        let x: Vec<f64> = (0..4000)
            .map(|i| (2.0 * std::f64::consts::PI * 2.5 * i as f64 / 200.0).sin())
            .collect();
        let y = sosfiltfilt(&sos, &x).unwrap();
        let err = x[1000..3000]
            .iter()
            .zip(&y[1000..3000])
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        assert!(err < 0.05, "{err}");
        assert!(matches!(
            sosfiltfilt(&sos, &x[..10]),
            Err(FilterError::TooShort { .. })
        ));
    }

    #[test]
    fn streaming_zero_phase_filtering_equals_filtering_the_whole_signal_in_bounded_memory() {
        let sos = neighbor_train_chain(200.0, 16.7).unwrap();
        // 20 minutes at 200 Hz: a traction current, a slow drift, a few-hertz pattern.
        let x: Vec<f64> = (0..240_000)
            .map(|i| {
                let t = i as f64 / 200.0;
                let tau = std::f64::consts::TAU;
                30.0 * (tau * 16.7 * t).sin()
                    + 5.0 * (tau * t / 300.0).sin()
                    + (tau * 2.3 * t).sin() * (-((t - 400.0) / 20.0).powi(2)).exp()
                    + 0.01 * ((i * 7919 % 1000) as f64 / 1000.0 - 0.5)
            })
            .collect();
        let whole = sosfiltfilt(&sos, &x).unwrap();
        let margin = settling_samples(&sos, 1e-13);
        assert!(margin > 200 && margin < 20_000, "{margin}");
        let mut streamed = Vec::new();
        let mut filter = StreamingFiltFilt::new(&sos, 12_000, margin);
        let bound = filter.capacity_bound();
        for chunk in x.chunks(7_777) {
            filter
                .push(chunk, &mut |y| streamed.extend_from_slice(y))
                .unwrap();
            assert!(filter.buffer.len() <= bound);
        }
        filter
            .finish(&mut |y| streamed.extend_from_slice(y))
            .unwrap();
        assert_eq!(streamed.len(), x.len());
        let scale = whole.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        let worst = whole
            .iter()
            .zip(&streamed)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        assert!(worst <= 1e-9 * scale, "{worst} of {scale}");
    }

    #[test]
    fn streaming_welch_equals_welch_on_the_whole_signal() {
        let x: Vec<f64> = (0..10_007)
            .map(|i| {
                (i as f64 * 0.37).sin() + 0.3 * (i as f64 * 1.9).cos() + (i % 13) as f64 * 0.01
            })
            .collect();
        for (nperseg, piece) in [(2048, 1000), (256, 7), (255, 300)] {
            let (f, whole) = welch(&x, 200.0, nperseg);
            let mut w = StreamingWelch::new(200.0, nperseg);
            for chunk in x.chunks(piece) {
                w.push(chunk);
            }
            let (g, streamed) = w.finish();
            assert_eq!(f, g);
            assert_eq!(whole.len(), streamed.len());
            for (a, b) in whole.iter().zip(&streamed) {
                assert!(
                    (a - b).abs() <= 1e-12 * a.abs().max(1e-12),
                    "{nperseg}: {a} {b}"
                );
            }
        }
        // Shorter than a segment: one segment of its length, as welch does.
        let mut w = StreamingWelch::new(200.0, 2048);
        w.push(&x[..500]);
        assert_eq!(w.finish(), welch(&x[..500], 200.0, 2048));
    }
}
