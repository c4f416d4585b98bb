//! The field as the map and the tracker see it: each sensor's calibrated vector low-passed
//! per axis, then its norm, dated by the input sample at the filter's centre.
//!
//! The low-pass is a linear-phase FIR filter ([`ANTIALIAS_HZ`], [`ANTIALIAS_S`] long). It
//! does two jobs the 50 ms boxcar bins alone did not:
//!
//! * **It removes the traction current.** An AC traction field (16.7 Hz, 25 Hz, 50 Hz or
//!   60 Hz; up to tens of µT at the array under a loaded catenary) lies in the filter's stop
//!   band, ≥ 53 dB down. The boxcar of 50 ms passed 16.7 Hz at about 19 % and folded it to
//!   3.3 Hz, inside the signature's band. Filtering each axis before the norm matters: the
//!   norm of a static field plus an alternating one carries, besides the alternating part, a
//!   steady term |A⊥|²/(4|B|) that follows the load (2 µT for 20 µT on 50 µT) and that no
//!   filter of the norm can take out. A configuration whose traction frequency lies below the
//!   stop band also gets a notch there.
//! * **It is the anti-alias filter** before the tracker's 20 Hz bins (Nyquist 10 Hz).
//!
//! Being linear-phase, it delays every frequency by the same half-length, and each output is
//! dated by the sample at its centre: no speed-dependent shift of the place. A gap in a
//! sensor's stream (a lost sample or more) restarts that sensor's filter.

use std::collections::VecDeque;

use msas_mcap::ArrayConfig;

use crate::error::{Error, Result};
use msas_dsp::{firwin_lowpass, notch, sosfilt_sample, FirDecimator, Section};

/// The low-pass's −6 dB edge, Hz. At the 12-40 m/s of the tracker's worlds this keeps
/// wavelengths from 1.7-5.7 m, the scale the 50 ms bins kept before (their −3 dB point was
/// 8.9 Hz); its stop band starts near 14 Hz, below every traction frequency in use.
pub const ANTIALIAS_HZ: f64 = 7.0;

/// The filter's length, s: 101 taps at 200 Hz, a transition of about 6.5 Hz (Hamming:
/// 3.3 · fs / taps), so 16.7 Hz is in the stop band.
pub const ANTIALIAS_S: f64 = 0.5;

/// The lower edge of the stop band, Hz: a traction frequency below it gets its own notch.
const STOP_BAND_HZ: f64 = 14.0;

/// The notch's quality factor for such a configuration (a band 2-3 Hz wide).
const NOTCH_Q: f64 = 5.0;

/// Samples missing before a sensor's filter restarts: more than this many periods between two
/// samples is a gap.
const GAP_PERIODS: u64 = 3;

/// How much of a sensor's white sample noise reaches one of the tracker's bins: σ_bin /
/// σ_sample for the low-pass of an `fs_hz` array followed by the mean of `per_bin` outputs
/// `decimation` samples apart, √Σ c² of the combined filter's coefficients `c` (0.25 at
/// 200 Hz, 5, 2: the 7 Hz low-pass keeps 7 % of the noise's power, and the two outputs of
/// a bin, 25 ms apart, are strongly correlated).
pub fn bin_noise_gain(fs_hz: f64, decimation: usize, per_bin: usize) -> Result<f64> {
    let numtaps = ((ANTIALIAS_S * fs_hz).round() as usize) | 1;
    let taps = firwin_lowpass(numtaps, ANTIALIAS_HZ, fs_hz)
        .map_err(|e| Error::Input(format!("the tracker's low-pass: {e}")))?;
    let per_bin = per_bin.max(1);
    let mut c = vec![0.0; taps.len() + decimation * (per_bin - 1)];
    for j in 0..per_bin {
        for (i, h) in taps.iter().enumerate() {
            c[i + j * decimation] += h / per_bin as f64;
        }
    }
    Ok(c.iter().map(|x| x * x).sum::<f64>().sqrt())
}

/// One sensor's filter state.
#[derive(Debug, Clone)]
struct SensorFilter {
    fir: FirDecimator,
    /// The times of the inputs still ahead of and at the filter's centre, oldest first.
    times: VecDeque<u64>,
    last_ns: Option<u64>,
    notch: Option<[[f64; 2]; 3]>,
}

/// The filters of every sensor of one recording.
#[derive(Debug, Clone)]
pub struct FieldFilter {
    sensors: Vec<SensorFilter>,
    notch: Option<Section>,
    period_ns: u64,
    delay: usize,
}

impl FieldFilter {
    /// Filters for `sensors` sensors of an array of this configuration (its SYNC rate, its
    /// traction frequency), giving one output per `decimation` samples of a sensor.
    pub fn new(sensors: usize, config: &ArrayConfig, decimation: usize) -> Result<Self> {
        let fs_hz = f64::from(config.sync_hz);
        let numtaps = ((ANTIALIAS_S * fs_hz).round() as usize) | 1;
        if fs_hz < 4.0 * ANTIALIAS_HZ {
            return Err(Error::Input(format!(
                "a {fs_hz} Hz array is too slow for the tracker's {ANTIALIAS_HZ} Hz low-pass (it needs at least {} Hz)",
                4.0 * ANTIALIAS_HZ
            )));
        }
        let taps = firwin_lowpass(numtaps, ANTIALIAS_HZ, fs_hz)
            .map_err(|e| Error::Input(format!("the tracker's low-pass: {e}")))?;
        let traction = config.traction_hz;
        let notch = if traction < STOP_BAND_HZ && traction < fs_hz / 2.0 {
            Some(
                notch(traction, NOTCH_Q, fs_hz)
                    .map_err(|e| Error::Input(format!("a notch at {traction} Hz: {e}")))?,
            )
        } else {
            None
        };
        let fir = FirDecimator::new(taps, decimation);
        let delay = fir.delay();
        Ok(FieldFilter {
            sensors: vec![
                SensorFilter {
                    fir,
                    times: VecDeque::with_capacity(delay + 1),
                    last_ns: None,
                    notch: notch.map(|_| [[0.0; 2]; 3]),
                };
                sensors
            ],
            notch,
            period_ns: config.sample_period_ns(),
            delay,
        })
    }

    /// How far behind its newest input a sensor's output lies, ns.
    pub fn delay_ns(&self) -> u64 {
        self.delay as u64 * self.period_ns
    }

    /// Takes sensor `sensor`'s calibrated field `b` (µT) at `t_ns`; gives, when one is due,
    /// the filtered norm (µT) and the time of the input at the filter's centre.
    pub fn push(&mut self, sensor: usize, t_ns: u64, b: [f64; 3]) -> Option<(u64, f64)> {
        let gap_ns = GAP_PERIODS * self.period_ns;
        let s = self.sensors.get_mut(sensor)?;
        if s.last_ns
            .is_some_and(|last| t_ns <= last || t_ns - last > gap_ns)
        {
            s.fir.reset();
            s.times.clear();
            if let Some(z) = &mut s.notch {
                *z = [[0.0; 2]; 3];
            }
        }
        s.last_ns = Some(t_ns);
        let mut b = b;
        if let (Some(section), Some(z)) = (&self.notch, &mut s.notch) {
            for (x, zi) in b.iter_mut().zip(z.iter_mut()) {
                *x = sosfilt_sample(std::slice::from_ref(section), std::slice::from_mut(zi), *x);
            }
        }
        s.times.push_back(t_ns);
        if s.times.len() > self.delay + 1 {
            s.times.pop_front();
        }
        let out = s.fir.push(b)?;
        let centre = *s.times.front()?;
        Some((
            centre,
            (out[0] * out[0] + out[1] * out[1] + out[2] * out[2]).sqrt(),
        ))
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    fn field(t_s: f64) -> [f64; 3] {
        // A slow signature on a 48 µT field.
        let s = 1.5 * (std::f64::consts::TAU * 0.8 * t_s).sin();
        [20.0 + s, 5.0, -43.0]
    }

    fn norm(b: [f64; 3]) -> f64 {
        (b[0] * b[0] + b[1] * b[1] + b[2] * b[2]).sqrt()
    }

    #[test]
    fn bin_noise_matches_white_noise_through_the_filter_and_the_bins() {
        // Independent truth: white noise through the same chain, its spread measured.
        let config = ArrayConfig::default();
        let mut filter = FieldFilter::new(1, &config, 5).unwrap();
        let mut rng = 12345u64;
        let mut uniform = || {
            rng = rng
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((rng >> 11) as f64 + 0.5) / (1u64 << 53) as f64
        };
        let period = config.sample_period_ns();
        let mut outs = Vec::new();
        for i in 0..200_000u64 {
            // Box-Muller, one axis noisy on a strong steady field: the norm's noise is the
            // noisy axis's.
            let z = (-2.0 * uniform().ln()).sqrt() * (std::f64::consts::TAU * uniform()).cos();
            if let Some((_, norm)) = filter.push(0, i * period, [50.0 + 0.1 * z, 0.0, 0.0]) {
                outs.push(norm - 50.0);
            }
        }
        let bins: Vec<f64> = outs.chunks_exact(2).map(|c| (c[0] + c[1]) / 2.0).collect();
        let sd = (bins.iter().map(|x| x * x).sum::<f64>() / bins.len() as f64).sqrt() / 0.1;
        let gain = bin_noise_gain(f64::from(config.sync_hz), 5, 2).unwrap();
        assert!(
            (sd / gain - 1.0).abs() < 0.03,
            "measured {sd}, computed {gain}"
        );
        assert!((0.2..0.3).contains(&gain), "{gain}");
    }

    #[test]
    fn a_traction_field_of_20_ut_leaves_the_norm_within_0_05_ut_and_on_time() {
        let config = ArrayConfig::default();
        let mut filter = FieldFilter::new(1, &config, 5).unwrap();
        assert_eq!(filter.delay_ns(), 250_000_000);
        let mut worst = 0.0f64;
        let mut boxcar_worst = 0.0f64;
        let mut bin = Vec::new();
        for k in 0..4000u64 {
            let t_ns = 1_000_000_000 + k * 5_000_000;
            let t_s = t_ns as f64 / 1e9;
            let ac = 20.0 * (std::f64::consts::TAU * 16.7 * t_s).sin();
            let mut b = field(t_s);
            b[0] += 0.6 * ac;
            b[2] += 0.8 * ac;
            if let Some((centre, n)) = filter.push(0, t_ns, b) {
                worst = worst.max((n - norm(field(centre as f64 / 1e9))).abs());
            }
            // What the 50 ms bins of raw norms made of it.
            bin.push((t_s, norm(b)));
            if bin.len() == 10 {
                let mid = (bin[4].0 + bin[5].0) / 2.0;
                let mean = bin.iter().map(|x| x.1).sum::<f64>() / 10.0;
                boxcar_worst = boxcar_worst.max((mean - norm(field(mid))).abs());
                bin.clear();
            }
        }
        assert!(worst < 0.05, "filtered: {worst} µT off");
        assert!(
            boxcar_worst > 1.0,
            "the boxcar of raw norms: {boxcar_worst} µT off"
        );
    }

    #[test]
    fn a_gap_restarts_the_sensor_and_the_others_go_on() {
        let config = ArrayConfig::default();
        let mut filter = FieldFilter::new(2, &config, 1).unwrap();
        let mut out = [0usize; 2];
        for k in 0..300u64 {
            // Sensor 0 loses samples 150-159.
            for (s, count) in out.iter_mut().enumerate() {
                if s == 0 && (150..160).contains(&k) {
                    continue;
                }
                let t_ns = k * 5_000_000;
                if filter.push(s, t_ns, field(t_ns as f64 / 1e9)).is_some() {
                    *count += 1;
                }
            }
        }
        assert_eq!(out[1], 300 - 100);
        assert_eq!(out[0], (150 - 100) + (140 - 100));
    }

    #[test]
    fn a_traction_frequency_below_the_stop_band_gets_a_notch() {
        let config = ArrayConfig {
            traction_hz: 8.0,
            ..ArrayConfig::default()
        };
        let mut filter = FieldFilter::new(1, &config, 1).unwrap();
        let mut worst = 0.0f64;
        for k in 0..6000u64 {
            let t_ns = k * 5_000_000;
            let t_s = t_ns as f64 / 1e9;
            let mut b = field(t_s);
            b[2] += 5.0 * (std::f64::consts::TAU * 8.0 * t_s).sin();
            if let Some((centre, n)) = filter.push(0, t_ns, b) {
                if k > 2000 {
                    worst = worst.max((n - norm(field(centre as f64 / 1e9))).abs());
                }
            }
        }
        assert!(worst < 0.3, "{worst} µT off");
    }
}
