//! The two passes of the neighbouring-train analysis, in memory bounded whatever the length
//! of the recording.
//!
//! The first pass streams every sensor's axis through the filter chain in overlapping blocks
//! ([`StreamingFiltFilt`], equal to filtering the whole signal at once), and keeps only what
//! the analysis needs of it: the filtered signal's moving RMS every tenth of a second, the
//! Welch spectra of the raw and the filtered axis, and the field norm per second. Once the
//! transits are known, the second pass reads each transit's stretch again, with the filter's
//! settling margin either side, and filters it alone ([`filtered_stretch`]).

use msas_mcap::Recording;

use crate::core::calfile::CalibrationFile;
use crate::core::kinds::SensorId;
use crate::core::samples::{for_each_sample, in_two_threads, Coverage, Pass};
use crate::core::stats::MovingRms;
use crate::error::{Error, Result};
use crate::filter::{settling_samples, sosfiltfilt, Section, StreamingFiltFilt, StreamingWelch};

/// Segment length of the Welch spectra, samples.
pub const WELCH_SEGMENT: usize = 2048;

/// What the passes filter: the calibrated `axis` of each sensor through `sos`, on `grid`.
#[derive(Debug, Clone, Copy)]
pub struct Chain<'a> {
    /// Applied to every sample first.
    pub calibration: Option<&'a CalibrationFile>,
    /// 0 X, 1 Y, 2 Z.
    pub axis: usize,
    /// The filter chain.
    pub sos: &'a [Section],
    /// The sample grid.
    pub grid: Grid,
}

/// The recording's sample grid: first sample time, period and count.
#[derive(Debug, Clone, Copy)]
pub struct Grid {
    /// Log time of sample 0, ns.
    pub first_ns: u64,
    /// Sample period, ns.
    pub period_ns: u64,
    /// Samples.
    pub n: usize,
    /// Sample rate, Hz.
    pub fs: f64,
}

/// What the first pass keeps of one sensor.
#[derive(Debug)]
pub struct Kept {
    /// Moving RMS of the filtered axis over ±0.25 s, every `step` samples (for detection).
    pub rms_detect: Vec<f64>,
    /// Moving RMS of the filtered axis over ±0.5 s, every `step` samples (noise floors).
    pub rms_floor: Vec<f64>,
    /// Welch spectrum of the raw axis: frequencies, densities.
    pub raw_spectrum: (Vec<f64>, Vec<f64>),
    /// Welch spectrum of the filtered axis.
    pub filtered_spectrum: (Vec<f64>, Vec<f64>),
    /// Per second: sum of the field norms and samples.
    pub norm_per_s: Vec<(f64, u32)>,
}

/// One sensor's stream in the first pass.
struct SensorStream {
    filter: StreamingFiltFilt,
    consumers: Consumers,
    /// The last raw value (gaps hold it), and the next sample index expected.
    last: Option<f64>,
    next_k: usize,
    pending: Vec<f64>,
}

struct Consumers {
    rms_detect: MovingRms,
    rms_floor: MovingRms,
    detect: Vec<f64>,
    floor: Vec<f64>,
    raw_welch: StreamingWelch,
    filtered_welch: StreamingWelch,
    norm_per_s: Vec<(f64, u32)>,
}

impl Consumers {
    fn filtered(&mut self, y: &[f64]) {
        self.rms_detect.push(y, &mut self.detect);
        self.rms_floor.push(y, &mut self.floor);
        self.filtered_welch.push(y);
    }
}

/// The margin that makes block filtering equal whole-signal filtering (to 1e-9 of the
/// impulse response's peak), samples.
pub fn margin(sos: &[Section]) -> usize {
    settling_samples(sos, 1e-9)
}

fn too_short(e: impl std::fmt::Display) -> Error {
    Error::Data(format!("the recording is too short to filter: {e}"))
}

/// [`first_pass`] with the sensors shared between two threads, each reading the recording
/// through its own handle.
pub fn first_pass_parallel(
    path: &std::path::Path,
    sensors: &[SensorId],
    chain: &Chain<'_>,
    step: usize,
    progress: &mut dyn FnMut(u64),
) -> Result<(Vec<Kept>, Coverage)> {
    let ((mut kept, mut coverage), (kept_b, coverage_b)) = in_two_threads(
        path,
        sensors,
        |recording, part, report| first_pass(recording, part, chain, step, report),
        progress,
    )?;
    kept.extend(kept_b);
    coverage.samples.extend(coverage_b.samples);
    Ok((kept, coverage))
}

/// The first pass: every sensor's `axis` (calibrated) through `sos`, gaps holding the last
/// value, and what [`Kept`] lists of it.
pub fn first_pass(
    recording: &Recording,
    sensors: &[SensorId],
    chain: &Chain<'_>,
    step: usize,
    progress: &mut dyn FnMut(u64),
) -> Result<(Vec<Kept>, Coverage)> {
    let Chain {
        calibration,
        axis,
        sos,
        grid,
    } = *chain;
    let fs = grid.fs;
    let margin = margin(sos);
    let block = margin.max((10.0 * fs) as usize);
    let mut streams: Vec<SensorStream> = sensors
        .iter()
        .map(|_| SensorStream {
            filter: StreamingFiltFilt::new(sos, block, margin),
            consumers: Consumers {
                rms_detect: MovingRms::new(fs as usize / 4, step),
                rms_floor: MovingRms::new(fs as usize / 2, step),
                detect: Vec::new(),
                floor: Vec::new(),
                raw_welch: StreamingWelch::new(fs, WELCH_SEGMENT),
                filtered_welch: StreamingWelch::new(fs, WELCH_SEGMENT),
                norm_per_s: vec![(0.0, 0); grid.n / fs as usize + 1],
            },
            last: None,
            next_k: 0,
            pending: Vec::new(),
        })
        .collect();
    let mut failure: Option<Error> = None;
    let pass = Pass {
        sensors,
        window_ns: None,
        calibration,
        period_ns: grid.period_ns,
    };
    let coverage = for_each_sample(recording, &pass, progress, &mut |i, t, b| {
        let k = ((t - grid.first_ns) / grid.period_ns) as usize;
        let s = &mut streams[i];
        if k >= grid.n || k < s.next_k || failure.is_some() {
            return;
        }
        let value = b[axis];
        // Leading samples take the first value, later gaps the last one.
        let fill = s.last.unwrap_or(value);
        s.pending.clear();
        s.pending.resize(k - s.next_k, fill);
        s.pending.push(value);
        s.last = Some(value);
        s.next_k = k + 1;
        let norm = &mut s.consumers.norm_per_s[k / fs as usize];
        norm.0 += (b[0] * b[0] + b[1] * b[1] + b[2] * b[2]).sqrt();
        norm.1 += 1;
        s.consumers.raw_welch.push(&s.pending);
        let consumers = &mut s.consumers;
        if let Err(e) = s.filter.push(&s.pending, &mut |y| consumers.filtered(y)) {
            failure = Some(too_short(e));
        }
    })?;
    if let Some(e) = failure {
        return Err(e);
    }
    let mut kept = Vec::with_capacity(streams.len());
    for mut s in streams {
        // The tail after the last sample holds it too.
        let tail = vec![s.last.unwrap_or(0.0); grid.n - s.next_k];
        s.consumers.raw_welch.push(&tail);
        let mut c = s.consumers;
        s.filter
            .push(&tail, &mut |y| c.filtered(y))
            .map_err(too_short)?;
        s.filter.finish(&mut |y| c.filtered(y)).map_err(too_short)?;
        c.rms_detect.finish(&mut c.detect);
        c.rms_floor.finish(&mut c.floor);
        kept.push(Kept {
            rms_detect: c.detect,
            rms_floor: c.floor,
            raw_spectrum: c.raw_welch.finish(),
            filtered_spectrum: c.filtered_welch.finish(),
            norm_per_s: c.norm_per_s,
        });
    }
    Ok((kept, coverage))
}

/// The second pass for one stretch: the filtered axis of `sensors` over samples `from..to`,
/// read again with the filter's margin either side (to the recording's ends at most, where
/// the whole signal's own end handling applies), so that it equals the whole signal
/// filtered at once.
pub fn filtered_stretch(
    recording: &Recording,
    sensors: &[SensorId],
    chain: &Chain<'_>,
    from: usize,
    to: usize,
) -> Result<Vec<Vec<f64>>> {
    let Chain {
        calibration,
        axis,
        sos,
        grid,
    } = *chain;
    let m = margin(sos);
    let (lo, hi) = (from.saturating_sub(m), (to + m).min(grid.n));
    let mut raw: Vec<Vec<f64>> = vec![vec![f64::NAN; hi - lo]; sensors.len()];
    let pass = Pass {
        sensors,
        window_ns: Some((
            grid.first_ns + lo as u64 * grid.period_ns,
            grid.first_ns + hi as u64 * grid.period_ns,
        )),
        calibration,
        period_ns: grid.period_ns,
    };
    for_each_sample(recording, &pass, &mut |_| {}, &mut |i, t, b| {
        let k = ((t - grid.first_ns) / grid.period_ns) as usize;
        if (lo..hi).contains(&k) {
            raw[i][k - lo] = b[axis];
        }
    })?;
    raw.iter_mut()
        .map(|series| {
            let mut last = series
                .iter()
                .copied()
                .find(|v| v.is_finite())
                .unwrap_or(0.0);
            for v in series.iter_mut() {
                if v.is_finite() {
                    last = *v;
                } else {
                    *v = last;
                }
            }
            let y = sosfiltfilt(sos, series).map_err(too_short)?;
            Ok(y[from - lo..to - lo].to_vec())
        })
        .collect()
}
