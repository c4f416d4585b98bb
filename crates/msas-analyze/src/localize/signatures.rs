//! Magnetic signatures: a sensor's field as a function of the distance along a run, resampled
//! every 0.1 m and band-passed in the spatial domain (thesis §2.3.3, §4.2.1).

use msas_mcap::Recording;
use rustfft::{num_complex::Complex, FftPlanner};

use super::runs::{Run, Track};
use super::{Component, LocalizeOptions, RESAMPLE_STEP_M};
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

/// Half-width of each band edge's raised-cosine transition, as a share of the edge's spatial
/// frequency.
pub const EDGE_SHARE: f64 = 0.1;

/// The spatial band-pass of the signatures: keeps the periods between `short_m` and `long_m`.
///
/// A zero-phase FFT filter: the linear trend through the ends' means removed, the signal
/// mirrored at both ends (by the longest period the filter passes), and the spectrum weighted
/// by [`BandPass::response`]: 1 inside the band, 0 outside, with raised-cosine transitions of
/// ±[`EDGE_SHARE`] of each edge's frequency centred on the edge, so that a period of exactly
/// `short_m` or `long_m` keeps half its amplitude (the −6 dB convention of windowed FIR
/// designs such as scipy's `firwin`). For 5–25 m: all of 5.6–22.7 m, none of < 4.5 m or
/// > 27.8 m. The planner is kept, so filtering many stretches of a run plans each size once.
pub struct BandPass {
    step_m: f64,
    short_m: f64,
    long_m: f64,
    planner: FftPlanner<f64>,
}

impl std::fmt::Debug for BandPass {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("BandPass")
            .field("step_m", &self.step_m)
            .field("short_m", &self.short_m)
            .field("long_m", &self.long_m)
            .finish_non_exhaustive()
    }
}

impl BandPass {
    /// A band-pass of signals sampled every `step_m`, keeping periods `short_m` to `long_m`.
    pub fn new(step_m: f64, (short_m, long_m): (f64, f64)) -> Self {
        BandPass {
            step_m,
            short_m,
            long_m,
            planner: FftPlanner::new(),
        }
    }

    /// The longest period of the band, m.
    pub fn long_m(&self) -> f64 {
        self.long_m
    }

    /// The gain at a spatial period, m.
    pub fn response(&self, period_m: f64) -> f64 {
        let f = 1.0 / period_m;
        let (lo, hi) = (1.0 / self.long_m, 1.0 / self.short_m);
        let ramp = |x: f64| 0.5 - 0.5 * (std::f64::consts::PI * x.clamp(0.0, 1.0)).cos();
        let rise = ramp((f - lo * (1.0 - EDGE_SHARE)) / (2.0 * EDGE_SHARE * lo));
        let fall = ramp((hi * (1.0 + EDGE_SHARE) - f) / (2.0 * EDGE_SHARE * hi));
        rise.min(fall)
    }

    /// The filtered signal, as long as `signal`.
    pub fn apply(&mut self, signal: &[f64]) -> Vec<f64> {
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
        let longest_passed_m = self.long_m / (1.0 - EDGE_SHARE);
        let pad = ((longest_passed_m / self.step_m).ceil() as usize).min(n - 1);
        let mut data: Vec<Complex<f64>> = Vec::with_capacity(n + 2 * pad);
        let real = detrended[1..=pad]
            .iter()
            .rev()
            .chain(&detrended)
            .chain(detrended[n - 1 - pad..n - 1].iter().rev());
        data.extend(real.map(|&v| Complex::new(v, 0.0)));
        let m = data.len();
        self.planner.plan_fft_forward(m).process(&mut data);
        for (i, c) in data.iter_mut().enumerate() {
            let cycles_per_m = i.min(m - i) as f64 / (m as f64 * self.step_m);
            *c *= if cycles_per_m > 0.0 {
                self.response(1.0 / cycles_per_m)
            } else {
                0.0
            };
        }
        self.planner.plan_fft_inverse(m).process(&mut data);
        data[pad..pad + n].iter().map(|c| c.re / m as f64).collect()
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
    fn the_band_edges_are_the_periods_asked_for() {
        let step = 0.1;
        let n = 12_000;
        let wave = |period: f64| -> Vec<f64> {
            (0..n)
                .map(|i| (std::f64::consts::TAU * i as f64 * step / period).sin())
                .collect()
        };
        // Amplitude kept, measured on a sine 300 m away from the ends of a 1.2 km signal (the
        // ends' mirror joins have a kink whose ringing reaches about 1/(transition width)).
        let kept = |period: f64| {
            let out = BandPass::new(step, (5.0, 25.0)).apply(&wave(period));
            let rms =
                (out[3000..n - 3000].iter().map(|x| x * x).sum::<f64>() / (n - 6000) as f64).sqrt();
            rms / 0.5f64.sqrt()
        };
        for (period, gain) in [
            (10.0, 1.0),
            (5.6, 1.0),
            (22.6, 1.0),
            (5.0, 0.5),
            (25.0, 0.5),
            (4.0, 0.0),
            (33.0, 0.0),
            (1.0, 0.0),
            (100.0, 0.0),
        ] {
            let got = kept(period);
            assert!(
                (got - gain).abs() < 0.03,
                "{period} m: gain {got}, want {gain}"
            );
        }
        let filter = BandPass::new(step, (5.0, 25.0));
        assert!((filter.response(5.0) - 0.5).abs() < 1e-12);
        assert!((filter.response(25.0) - 0.5).abs() < 1e-12);
        // The transitions end 10 % of the edge frequency beyond each edge.
        for (period, gain) in [(4.54, 0.0), (5.56, 1.0), (22.7, 1.0), (27.8, 0.0)] {
            assert!((filter.response(period) - gain).abs() < 1e-3, "{period}");
        }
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
    /// Step of the matching grid, m.
    pub step_m: f64,
    /// Per run, per sensor (same order as `sensors`); empty when the sensor sent nothing.
    pub per_run: Vec<Vec<Vec<f64>>>,
    /// With `--causal`: per run, per sensor, the resampled field before the band-pass, every
    /// [`RESAMPLE_STEP_M`], from which each position filters the data it has seen.
    pub unfiltered: Option<Vec<Vec<Vec<f64>>>>,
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

/// Resampled points per matching-grid point (the grid step is a whole number of 0.1 m).
pub fn decimation(match_step_m: f64) -> usize {
    ((match_step_m / RESAMPLE_STEP_M).round() as usize).max(1)
}

/// What a live system has seen of sensor `i` in run `r` when it reaches grid point `end`:
/// the band-pass of the resampled field up to that point only (the last `span_m` of it, a
/// few of the longest periods more than the longest signature, beyond which the filter
/// forgets), on the matching grid, its last value at `end`.
pub fn causal_query(
    sig: &Signatures,
    filter: &mut BandPass,
    r: usize,
    i: usize,
    end: usize,
    span_m: f64,
) -> Vec<f64> {
    let Some(raw) = sig.unfiltered.as_ref().map(|u| &u[r][i]) else {
        return Vec::new();
    };
    let decimate = decimation(sig.step_m);
    let last = end * decimate;
    if last >= raw.len() {
        return Vec::new();
    }
    let span = (span_m / RESAMPLE_STEP_M).round() as usize;
    let seen = &raw[(last + 1).saturating_sub(span)..=last];
    let filtered = filter.apply(seen);
    let mut query: Vec<f64> = filtered.iter().rev().step_by(decimate).copied().collect();
    query.reverse();
    query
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
    let mut unfiltered = Vec::new();
    let mut coverage = Vec::new();
    let mut filter = BandPass::new(RESAMPLE_STEP_M, options.band_m);
    let decimate = decimation(options.match_step_m);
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
        let resampled: Vec<Vec<f64>> = bins
            .into_iter()
            .map(|b| b.finish().unwrap_or_default())
            .collect();
        let signatures = resampled
            .iter()
            .map(|r| {
                if r.is_empty() {
                    Vec::new()
                } else {
                    filter.apply(r).into_iter().step_by(decimate).collect()
                }
            })
            .collect();
        per_run.push(signatures);
        if options.causal {
            unfiltered.push(resampled);
        }
        coverage.push((0..sensors.len()).map(|i| seen.share(i)).collect());
    }
    progress(read);
    Ok(Signatures {
        step_m: decimate as f64 * RESAMPLE_STEP_M,
        per_run,
        unfiltered: options.causal.then_some(unfiltered),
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
    if let (Some(first), Some(second)) = (&mut a.unfiltered, b.unfiltered) {
        first.extend(second);
    }
    Ok(a)
}
