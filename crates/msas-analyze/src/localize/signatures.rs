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

/// Order of the Butterworth band-pass (per band edge; forwards and backwards it is twice).
pub const BUTTERWORTH_ORDER: usize = 2;

/// The shape of the signatures' band-pass.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum FilterShape {
    /// A 2nd-order Butterworth band-pass with its −3 dB points at the band's edges, applied
    /// forwards and backwards (zero phase, −6 dB at the edges; `scipy.signal.butter` +
    /// `sosfiltfilt`, MATLAB's `butter` + `filtfilt`): the gentle skirts keep some of the
    /// periods just outside the band, and its impulse response is a few metres long, so a
    /// short window is less dominated by ringing at the band's edges.
    Butterworth,
    /// A zero-phase FFT filter with raised-cosine transitions of ±[`EDGE_SHARE`] of each
    /// edge's frequency: nearly nothing outside the band (the interference and the
    /// run-to-run differences outside it stay out). The default: more accurate than the
    /// Butterworth on the walked routes and on the drives alike (docs/analysis.md).
    #[default]
    RaisedCosine,
}

impl FilterShape {
    /// `butterworth` or `raised-cosine`.
    pub fn name(self) -> &'static str {
        match self {
            FilterShape::Butterworth => "butterworth",
            FilterShape::RaisedCosine => "raised-cosine",
        }
    }

    /// The shape of a name.
    pub fn parse(name: &str) -> Option<FilterShape> {
        [FilterShape::Butterworth, FilterShape::RaisedCosine]
            .into_iter()
            .find(|f| f.name() == name)
    }
}

/// The spatial band-pass of the signatures: keeps the periods between `short_m` and `long_m`.
///
/// [`FilterShape::RaisedCosine`] (the default) is a zero-phase FFT filter: the linear trend
/// through the ends' means removed, the signal mirrored at both ends (by the longest period
/// the filter passes), and the spectrum weighted by [`BandPass::response`]: 1 inside the
/// band, 0 outside, with raised-cosine transitions of ±[`EDGE_SHARE`] of each edge's
/// frequency centred on the edge, so that a period of exactly `short_m` or `long_m` keeps half
/// its amplitude (the −6 dB convention of windowed FIR designs such as scipy's `firwin`). For
/// 5–25 m: all of 5.6–22.7 m, none of under 4.5 m or over 27.8 m. The planner is kept, so
/// filtering many stretches of a run plans each size once.
///
/// [`FilterShape::Butterworth`] is `msas_dsp`'s Butterworth design applied by its
/// `sosfiltfilt`, both equal to scipy's.
pub struct BandPass {
    step_m: f64,
    short_m: f64,
    long_m: f64,
    shape: FilterShape,
    sections: Vec<msas_dsp::Section>,
    planner: FftPlanner<f64>,
}

impl std::fmt::Debug for BandPass {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("BandPass")
            .field("step_m", &self.step_m)
            .field("short_m", &self.short_m)
            .field("long_m", &self.long_m)
            .field("shape", &self.shape)
            .finish_non_exhaustive()
    }
}

impl BandPass {
    /// A band-pass of signals sampled every `step_m`, keeping periods `short_m` to `long_m`,
    /// of the default shape.
    pub fn new(step_m: f64, band: (f64, f64)) -> Self {
        Self::with_shape(step_m, band, FilterShape::default())
    }

    /// [`BandPass::new`] of a shape. A band the Butterworth design refuses (an edge at or
    /// beyond the grid's Nyquist period; the callers check the band first) falls back to the
    /// raised cosine.
    pub fn with_shape(step_m: f64, (short_m, long_m): (f64, f64), shape: FilterShape) -> Self {
        let sections = match shape {
            FilterShape::Butterworth => msas_dsp::butter(
                BUTTERWORTH_ORDER,
                msas_dsp::Band::BandPass(1.0 / long_m, 1.0 / short_m),
                1.0 / step_m,
            )
            .unwrap_or_default(),
            FilterShape::RaisedCosine => Vec::new(),
        };
        let shape = if sections.is_empty() {
            FilterShape::RaisedCosine
        } else {
            shape
        };
        BandPass {
            step_m,
            short_m,
            long_m,
            shape,
            sections,
            planner: FftPlanner::new(),
        }
    }

    /// The longest period of the band, m.
    pub fn long_m(&self) -> f64 {
        self.long_m
    }

    /// The gain at a spatial period, m.
    pub fn response(&self, period_m: f64) -> f64 {
        match self.shape {
            FilterShape::Butterworth => {
                // |H|² of the sections at the spatial frequency, forwards and backwards.
                let w = std::f64::consts::TAU * self.step_m / period_m;
                let z = Complex::from_polar(1.0, -w);
                let z2 = z * z;
                self.sections
                    .iter()
                    .map(|s| {
                        let h = (s[0] + s[1] * z + s[2] * z2) / (s[3] + s[4] * z + s[5] * z2);
                        h.norm_sqr()
                    })
                    .product()
            }
            FilterShape::RaisedCosine => {
                let f = 1.0 / period_m;
                let (lo, hi) = (1.0 / self.long_m, 1.0 / self.short_m);
                let ramp = |x: f64| 0.5 - 0.5 * (std::f64::consts::PI * x.clamp(0.0, 1.0)).cos();
                let rise = ramp((f - lo * (1.0 - EDGE_SHARE)) / (2.0 * EDGE_SHARE * lo));
                let fall = ramp((hi * (1.0 + EDGE_SHARE) - f) / (2.0 * EDGE_SHARE * hi));
                rise.min(fall)
            }
        }
    }

    /// The filtered signal, as long as `signal`.
    pub fn apply(&mut self, signal: &[f64]) -> Vec<f64> {
        let n = signal.len();
        if n < 4 {
            return vec![0.0; n];
        }
        if self.shape == FilterShape::Butterworth {
            // Too short for the odd extension: nothing of the band fits in it anyway.
            return msas_dsp::sosfiltfilt(&self.sections, signal).unwrap_or_else(|_| vec![0.0; n]);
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
    fn the_butterworth_band_pass_is_scipys_forwards_and_backwards() {
        let step = 0.1;
        let mut filter = BandPass::with_shape(step, (5.0, 25.0), FilterShape::Butterworth);
        // −3 dB at each edge per pass, so half the amplitude forwards and backwards.
        for (period, gain) in [(5.0, 0.5), (25.0, 0.5), (11.18, 1.0)] {
            let got = filter.response(period);
            assert!((got - gain).abs() < 1e-3, "{period} m: {got}");
        }
        // The skirts (scipy's sosfreqz, squared): 3 % of the power at twice the longest
        // period and at half the shortest.
        for period in [50.0, 2.5] {
            assert!((filter.response(period) - 0.030).abs() < 0.001, "{period}");
        }
        let signal: Vec<f64> = (0..500).map(|i| ((i * 7919) % 101) as f64 / 10.0).collect();
        let sections = msas_dsp::butter(2, msas_dsp::Band::BandPass(0.04, 0.2), 10.0).unwrap();
        let want = msas_dsp::sosfiltfilt(&sections, &signal).unwrap();
        assert_eq!(filter.apply(&signal), want);
        // Shorter than its odd extension: nothing.
        assert_eq!(filter.apply(&signal[..10]), vec![0.0; 10]);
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
            let out = BandPass::with_shape(step, (5.0, 25.0), FilterShape::RaisedCosine)
                .apply(&wave(period));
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
        let filter = BandPass::with_shape(step, (5.0, 25.0), FilterShape::RaisedCosine);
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

/// The factor each run's GNSS distance is multiplied by so that it ends at the reference
/// run's length: every run goes from the same start point to the same end point, so a run
/// that integrates to a different length carries the receiver's speed error (a scale error
/// and a random walk of its noise; at walking pace 0.05 m/s is 7 % of the speed), and spread
/// evenly over the run it is the best guess of where each sample was. `None` without
/// scaling (`--no-scale`, or `--causal`: a live system does not know where the run ends).
pub fn scale_to_reference(runs: &[Run], options: &LocalizeOptions) -> Option<Vec<f64>> {
    let reference = runs.get(options.reference_run.checked_sub(1)?)?;
    (options.scale_to_reference && !options.causal).then(|| {
        runs.iter()
            .map(|r| reference.length_m / r.length_m.max(1e-9))
            .collect()
    })
}

/// Reads the samples of every run and turns them into signatures: time to distance by the
/// GNSS speed (times the run's `scales`, when given, one per run), 0.1 m bins, band-pass,
/// matching grid.
#[allow(clippy::too_many_arguments)]
pub fn signatures(
    recording: &mut Recording,
    track: &Track,
    runs: &[Run],
    scales: Option<&[f64]>,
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
    let mut filter = BandPass::with_shape(RESAMPLE_STEP_M, options.band_m, options.filter);
    let decimate = decimation(options.match_step_m);
    let mut read = 0u64;
    for (r, run) in runs.iter().enumerate() {
        let d0 = track.distance_at(run.start_ns);
        let scale = scales.map_or(1.0, |s| s[r]);
        let mut bins: Vec<Binner> = sensors
            .iter()
            .map(|_| Binner::new(run.length_m * scale, RESAMPLE_STEP_M))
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
                // At standstill the distance does not advance: its samples would pile into
                // one bin, with whatever the vehicle did there (turning round).
                if track.stands_at(t) {
                    return;
                }
                let value = match options.component {
                    Component::Norm => (b[0] * b[0] + b[1] * b[1] + b[2] * b[2]).sqrt(),
                    Component::Axis(a) => b[a.index()],
                };
                bins[i].add((track.distance_at(t) - d0) * scale, value);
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
    let scales = scale_to_reference(runs, options);
    let (mut a, b) = in_two_threads(
        &options.recording,
        runs,
        |recording, part, report| {
            // The part's own scales: the runs are split in two in order.
            let offset = (part.first())
                .and_then(|p| runs.iter().position(|r| r.number == p.number))
                .unwrap_or(0);
            let part_scales = scales.as_ref().map(|s| &s[offset..offset + part.len()]);
            signatures(
                recording,
                track,
                part,
                part_scales,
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
