//! Magnetic signatures: a sensor's field as a function of the distance along a run, resampled
//! every 0.1 m and band-passed in the spatial domain (thesis §2.3.3, §4.2.1).

use msas_mcap::Recording;
use rustfft::{num_complex::Complex, FftPlanner};

use super::runs::{Run, Track};
use super::{Component, LocalizeOptions, MATCH_STEP_M, RESAMPLE_STEP_M};
use crate::core::calfile::CalibrationFile;
use crate::core::kinds::SensorId;
use crate::core::samples::{for_each_sample, in_two_threads, Pass};
use crate::error::Result;

/// Averages samples into bins of `step_m` along a run of `length_m`.
#[derive(Debug, Clone, PartialEq)]
pub struct Binner {
    step_m: f64,
    sum: Vec<f64>,
    count: Vec<u32>,
}

impl Binner {
    /// Bins covering 0..=length_m.
    pub fn new(length_m: f64, step_m: f64) -> Self {
        let n = (length_m / step_m).floor().max(0.0) as usize + 1;
        Binner {
            step_m,
            sum: vec![0.0; n],
            count: vec![0; n],
        }
    }

    /// Adds a sample at distance `s_m`.
    pub fn add(&mut self, s_m: f64, value: f64) {
        let i = (s_m / self.step_m).round();
        if i >= 0.0 && (i as usize) < self.sum.len() {
            self.sum[i as usize] += value;
            self.count[i as usize] += 1;
        }
    }

    /// Bin means, empty bins filled by linear interpolation (held at the ends); `None` when
    /// no bin has a sample.
    pub fn finish(self) -> Option<Vec<f64>> {
        let known: Vec<usize> = (0..self.sum.len()).filter(|&i| self.count[i] > 0).collect();
        let (&first, &last) = (known.first()?, known.last()?);
        let mean = |i: usize| self.sum[i] / f64::from(self.count[i]);
        let mut out = vec![0.0; self.sum.len()];
        for v in out.iter_mut().take(first + 1) {
            *v = mean(first);
        }
        for w in known.windows(2) {
            let (a, b) = (w[0], w[1]);
            let (va, vb) = (mean(a), mean(b));
            for (i, v) in out.iter_mut().enumerate().take(b + 1).skip(a) {
                *v = va + (vb - va) * (i - a) as f64 / (b - a) as f64;
            }
        }
        for v in out.iter_mut().skip(last) {
            *v = mean(last);
        }
        Some(out)
    }
}

/// Keeps spatial periods between `short_m` and `long_m`: linear trend removed, mirrored at
/// both ends by `long_m`, zero-phase FFT filter with raised-cosine edges (20 % of each band
/// edge), cropped back.
pub fn band_pass(signal: &[f64], step_m: f64, short_m: f64, long_m: f64) -> Vec<f64> {
    let n = signal.len();
    if n < 4 {
        return vec![0.0; n];
    }
    // Remove the straight line through the ends' means, so the mirror joins smoothly.
    let k = (n / 10).max(1);
    let head = signal[..k].iter().sum::<f64>() / k as f64;
    let tail = signal[n - k..].iter().sum::<f64>() / k as f64;
    let slope = (tail - head) / (n - k) as f64;
    let detrended: Vec<f64> = signal
        .iter()
        .enumerate()
        .map(|(i, v)| v - head - slope * (i as f64 - (k as f64 - 1.0) / 2.0))
        .collect();
    let pad = ((long_m / step_m) as usize).min(n - 1);
    let mut padded: Vec<f64> = Vec::with_capacity(n + 2 * pad);
    padded.extend(detrended[1..=pad].iter().rev());
    padded.extend(&detrended);
    padded.extend(detrended[n - 1 - pad..n - 1].iter().rev());
    let m = padded.len();
    let mut data: Vec<Complex<f64>> = padded.iter().map(|&v| Complex::new(v, 0.0)).collect();
    let mut planner = FftPlanner::new();
    planner.plan_fft_forward(m).process(&mut data);
    let (f_lo, f_hi) = (1.0 / long_m, 1.0 / short_m);
    for (i, c) in data.iter_mut().enumerate() {
        let f = i.min(m - i) as f64 / (m as f64 * step_m);
        *c *= band_weight(f, f_lo, f_hi);
    }
    planner.plan_fft_inverse(m).process(&mut data);
    data[pad..pad + n].iter().map(|c| c.re / m as f64).collect()
}

fn band_weight(f: f64, lo: f64, hi: f64) -> f64 {
    let raised = |x: f64| 0.5 - 0.5 * (std::f64::consts::PI * x.clamp(0.0, 1.0)).cos();
    if f < lo * 0.8 || f > hi * 1.2 {
        0.0
    } else if f < lo {
        raised((f - lo * 0.8) / (lo * 0.2))
    } else if f > hi {
        raised((hi * 1.2 - f) / (hi * 0.2))
    } else {
        1.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bins_average_and_gaps_interpolate() {
        let mut b = Binner::new(1.0, 0.1);
        b.add(0.0, 1.0);
        b.add(0.01, 3.0);
        b.add(0.5, 4.0);
        b.add(1.0, 0.0);
        let v = b.finish().unwrap();
        assert_eq!(v.len(), 11);
        assert_eq!(v[0], 2.0);
        assert!((v[3] - 3.2).abs() < 1e-12);
        assert_eq!(v[10], 0.0);
        assert!(Binner::new(1.0, 0.1).finish().is_none());
    }

    #[test]
    fn the_band_pass_keeps_10_m_waves_and_removes_1_m_and_100_m_ones() {
        let step = 0.1;
        let n = 3600;
        let wave = |period: f64| -> Vec<f64> {
            (0..n)
                .map(|i| (std::f64::consts::TAU * i as f64 * step / period).sin())
                .collect()
        };
        let rms = |v: &[f64]| {
            (v[400..n - 400].iter().map(|x| x * x).sum::<f64>() / (n - 800) as f64).sqrt()
        };
        let keep = band_pass(&wave(10.0), step, 5.0, 25.0);
        assert!((rms(&keep) - 0.5f64.sqrt()).abs() < 0.02, "{}", rms(&keep));
        assert!(rms(&band_pass(&wave(1.0), step, 5.0, 25.0)) < 0.01);
        assert!(rms(&band_pass(&wave(100.0), step, 5.0, 25.0)) < 0.05);
    }
}

/// A sensor's signature in a run is used only when it delivered this share of the run's
/// samples; below, the gaps would be interpolated over most of the run.
pub const MIN_COVERAGE: f64 = 0.5;

/// A sensor that delivered less than this share of a run's samples gets a warning.
pub const WARN_COVERAGE: f64 = 0.99;

/// The band-passed signatures of every run and sensor on the matching grid.
#[derive(Debug, Clone)]
pub struct Signatures {
    /// Per run, per sensor (same order as `sensors`); empty when the sensor sent nothing.
    pub per_run: Vec<Vec<Vec<f64>>>,
    /// Per run, per sensor: the share of the run's samples it delivered.
    pub coverage: Vec<Vec<f64>>,
    /// The sensors.
    pub sensors: Vec<SensorId>,
}

impl Signatures {
    /// Whether sensor `i`'s signature in run `r` is there and covers the run.
    pub fn usable(&self, r: usize, i: usize) -> bool {
        !self.per_run[r][i].is_empty() && self.coverage[r][i] >= MIN_COVERAGE
    }

    /// A warning for every sensor that missed samples in a run (`runs` give the numbers),
    /// saying whether it was left out.
    pub fn warnings(&self, runs: &[Run], reference: usize) -> Vec<String> {
        let mut out = Vec::new();
        for (r, run) in runs.iter().enumerate() {
            for (i, sensor) in self.sensors.iter().enumerate() {
                let share = self.coverage[r][i];
                if share >= WARN_COVERAGE {
                    continue;
                }
                let what = if self.usable(r, i) {
                    "gaps interpolated"
                } else if r == reference {
                    "left out of every run's estimates (it is missing from the reference run)"
                } else {
                    "left out of this run's estimates"
                };
                out.push(format!(
                    "{}: {:.0} % of its samples in run {}: {what}",
                    sensor.key(),
                    100.0 * share,
                    run.number
                ));
            }
        }
        out
    }
}

/// Reads the samples of every run and turns them into signatures: time to distance by the
/// GNSS speed, 0.1 m bins, band-pass, matching grid.
pub fn signatures(
    recording: &mut Recording,
    track: &Track,
    runs: &[Run],
    sensors: &[SensorId],
    calibration: Option<&CalibrationFile>,
    options: &LocalizeOptions,
    progress: &mut dyn FnMut(u64),
) -> Result<Signatures> {
    let period_ns = recording
        .array_config()?
        .unwrap_or_default()
        .sample_period_ns();
    let recording = &*recording;
    let mut per_run = Vec::new();
    let mut coverage = Vec::new();
    let mut read = 0u64;
    for run in runs {
        let d0 = track.distance_at(run.start_ns);
        let mut bins: Vec<Binner> = sensors
            .iter()
            .map(|_| Binner::new(run.length_m, RESAMPLE_STEP_M))
            .collect();
        let pass = Pass {
            sensors,
            window_ns: Some((run.start_ns, run.end_ns + 1)),
            calibration,
            period_ns,
        };
        let before = read;
        let seen = for_each_sample(
            recording,
            &pass,
            &mut |n| {
                read = before + n;
                progress(read);
            },
            &mut |i, t, b| {
                let value = match options.component {
                    Component::Norm => (b[0] * b[0] + b[1] * b[1] + b[2] * b[2]).sqrt(),
                    Component::Axis(a) => b[a.index()],
                };
                bins[i].add(track.distance_at(t) - d0, value);
            },
        )?;
        let decimate = (MATCH_STEP_M / RESAMPLE_STEP_M).round() as usize;
        let signatures = bins
            .into_iter()
            .map(|b| match b.finish() {
                Some(resampled) => {
                    let filtered = band_pass(
                        &resampled,
                        RESAMPLE_STEP_M,
                        options.band_m.0,
                        options.band_m.1,
                    );
                    filtered.iter().step_by(decimate).copied().collect()
                }
                None => Vec::new(),
            })
            .collect();
        per_run.push(signatures);
        coverage.push((0..sensors.len()).map(|i| seen.share(i)).collect());
    }
    progress(read);
    Ok(Signatures {
        per_run,
        coverage,
        sensors: sensors.to_vec(),
    })
}

/// [`signatures`] with the runs shared between two threads, each with its own file handle.
pub fn parallel_signatures(
    track: &Track,
    runs: &[Run],
    sensors: &[SensorId],
    calibration: Option<&CalibrationFile>,
    options: &LocalizeOptions,
    progress: &mut dyn FnMut(u64),
) -> Result<Signatures> {
    let (mut a, b) = in_two_threads(
        &options.recording,
        runs,
        |recording, part, report| {
            signatures(
                recording,
                track,
                part,
                sensors,
                calibration,
                options,
                report,
            )
        },
        progress,
    )?;
    a.per_run.extend(b.per_run);
    a.coverage.extend(b.coverage);
    Ok(a)
}
