//! `msas-analyze neighbor-train` (thesis chapter 5): with the array still on a platform, find
//! the neighbouring trains that pass, and how their disturbance fades across the array.
//!
//! The chosen axis (X, along the track, by default) of every magnetometer goes through the
//! thesis's filter chain: Chebyshev II band-stops at the traction frequency and each harmonic
//! below Nyquist, a 1 Hz high-pass and a 5 Hz low-pass, zero-phase. A transit is a stretch where
//! the filtered signal of some element rises well above its own noise floor and the elements
//! move together (a train's pattern is synchronised across the array, the currents' residual
//! is not).

use std::path::PathBuf;

use serde::Serialize;

use crate::core::calfile::CalibrationFile;
use crate::core::kinds::{Axis, Family, SensorId, Side};
use crate::core::samples::{open_recording, require_magnetometers};
use crate::core::stats::median;
use crate::core::transit::{self, THRESHOLDS};
use crate::error::{Error, Result};
use crate::filter::Section;

mod output;
pub mod stream;

pub use output::table;

/// Options of the analysis.
#[derive(Debug, Clone, PartialEq)]
pub struct NeighborOptions {
    /// The recording.
    pub recording: PathBuf,
    /// A calibration to apply on load.
    pub calibration: Option<PathBuf>,
    /// Axis analysed.
    pub axis: Axis,
    /// Traction-current fundamental, Hz; from the recording's array configuration when `None`.
    pub traction_hz: Option<f64>,
    /// Also write the data behind the figures as tables (norms, spectra, filtered
    /// transits), in this format.
    pub export: Option<msas_table::Format>,
    /// Output folder.
    pub output: PathBuf,
    /// What to do when the output exists already (`--force`: replace it).
    pub existing: msas_output::Existing,
}

/// The thesis's filter chain at `fs_hz` (see [`crate::filter::neighbor_train_chain`]).
pub fn filter_chain(fs_hz: f64, traction_hz: f64) -> Result<Vec<Section>> {
    crate::filter::neighbor_train_chain(fs_hz, traction_hz).map_err(|e| Error::Input(e.to_string()))
}

/// One transit.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Transit {
    /// Start, Unix s.
    pub start_unix_s: f64,
    /// End, Unix s.
    pub end_unix_s: f64,
    /// The element with the largest disturbance.
    pub nearest_element: u8,
    /// Element 1's side (`left`) or the other.
    pub side: Side,
    /// Peak |filtered axis| of every element of the detection family, µT.
    pub peak_ut: Vec<f64>,
    /// `peak_ut` over the nearest element's.
    pub normalized: Vec<f64>,
    /// Median correlation of the elements with the nearest one in the window.
    pub coherence: f64,
}

/// Faster than this, as the median GNSS speed, the recording is not a stay on a platform.
const STILL_SPEED_MPS: f64 = 1.0;

/// The analysis is for a stay on a platform: a moving recording is refused with what to use
/// instead (its 1–5 Hz band is the route's signature, not trains). A recording without GNSS
/// speed is taken as still.
fn refuse_moving(path: &std::path::Path) -> Result<()> {
    // A recording without GNSS reads as no fixes; an error reading it is an error.
    let track = crate::localize::runs::Track::read(path)?;
    let Some(speed) = median(&track.speed_mps) else {
        return Ok(());
    };
    if speed > STILL_SPEED_MPS {
        return Err(Error::Input(format!(
            "{} moves (median GNSS speed {speed:.1} m/s): neighbor-train analyses a stay on a platform; \
             for passing trains in a moving recording use localize --exclude-disturbed",
            path.display()
        )));
    }
    Ok(())
}

/// What the analysis found.
#[derive(Debug, Clone, PartialEq)]
pub struct NeighborReport {
    /// The transits.
    pub transits: Vec<Transit>,
    /// Median RMS of the filtered axis outside transits, per family, µT.
    pub noise_floor_ut: Vec<(&'static str, f64)>,
    /// RMS of the traction current's components in the raw axis, per family, µT.
    pub traction_ut: Vec<(&'static str, f64)>,
    /// Disturbed stretches rejected because the elements did not move together.
    pub incoherent_rejected: usize,
    /// Elements of the detection family, in order.
    pub elements: Vec<u8>,
    /// Traction frequency used, Hz.
    pub traction_hz: f64,
    /// The recording's first message, Unix s: the table's times count from it.
    pub start_unix_s: f64,
    /// The axis analysed (`x`, `y`, `z`): the noise floors and the traction current are
    /// that axis's.
    pub axis: &'static str,
    /// Sensors that delivered less than 99 % of their samples, and the like.
    pub warnings: Vec<String>,
    /// Files written.
    pub written: Vec<PathBuf>,
}

/// Samples between two values of the moving RMS the detector reads (0.1 s).
pub(super) fn detect_step(fs: f64) -> usize {
    (fs / 10.0).max(1.0) as usize
}

/// Runs the analysis and writes its files.
pub fn run(
    options: &NeighborOptions,
    progress: &mut dyn FnMut(u64, u64),
) -> Result<NeighborReport> {
    if options
        .traction_hz
        .is_some_and(|f| !(f.is_finite() && f > 1.0))
    {
        return Err(Error::Input(
            "--traction-hz must be a frequency above 1 Hz".to_owned(),
        ));
    }
    msas_output::check(&options.output, options.existing)?;
    let mut recording = open_recording(&options.recording)?;
    let sensors = require_magnetometers(&recording, &options.recording)?;
    let config = recording.array_config()?.unwrap_or_default();
    let fs = f64::from(config.sync_hz);
    let traction_hz = options.traction_hz.unwrap_or(config.traction_hz);
    if !(traction_hz > 0.0 && traction_hz < fs / 2.0) {
        return Err(Error::Input(format!(
            "--traction-hz {traction_hz}: at or above the Nyquist frequency ({} Hz) of this {fs} Hz recording",
            fs / 2.0
        )));
    }
    refuse_moving(&options.recording)?;
    let calibration = CalibrationFile::load_checked(options.calibration.as_deref(), &sensors)?;
    let (first_ns, last_ns) = recording
        .time_span_ns()
        .ok_or_else(|| Error::Data("the recording is empty".to_owned()))?;
    let period_ns = config.sample_period_ns();
    let n = ((last_ns - first_ns) / period_ns.max(1)).saturating_add(1);
    let counts: Vec<u64> = (sensors.iter())
        .map(|s| recording.message_count(&s.topic()))
        .collect();
    let total: u64 = counts.iter().sum();
    // The analysis holds per-second sums over the recording's span: a span far longer than
    // its samples (one message with a wrong time, a receiver's week rollover) is refused.
    let most = counts.iter().copied().max().unwrap_or(0);
    if n > 2 * most + 600 * fs as u64 {
        return Err(Error::Data(format!(
            "{}: the recording spans {:.0} s but its magnetometers hold {:.0} s of samples: a \
             message with a wrong time (a GNSS week rollover?) stretches it",
            options.recording.display(),
            (last_ns - first_ns) as f64 / 1e9,
            most as f64 / fs
        )));
    }
    let n = n as usize;
    let sos = filter_chain(fs, traction_hz)?;
    let grid = stream::Grid {
        first_ns,
        period_ns,
        n,
        fs,
    };
    let step = detect_step(fs);
    let axis = options.axis.index();
    let chain = stream::Chain {
        calibration: calibration.as_ref(),
        axis,
        sos: &sos,
        grid,
    };
    let (kept, coverage) =
        stream::first_pass_parallel(&options.recording, &sensors, &chain, step, &mut |m| {
            progress(m, total)
        })?;

    // Detection on the quieter family.
    let family = if sensors.iter().any(|s| s.family == Family::Pni) {
        Family::Pni
    } else {
        Family::Kmx
    };
    let members: Vec<usize> = (0..sensors.len())
        .filter(|&i| sensors[i].family == family)
        .collect();
    let rms: Vec<Vec<f64>> = members
        .iter()
        .map(|&i| kept[i].rms_detect.clone())
        .collect();
    let floors: Vec<f64> = rms
        .iter()
        .map(|r| median(r).unwrap_or(0.0).max(1e-12))
        .collect();
    // The filters' start and end transients are no transits: the first and last 10 s are
    // left out of the detection.
    let settle = (10.0 * fs) as usize / step;
    let ratio: Vec<Vec<f64>> = rms
        .iter()
        .zip(&floors)
        .map(|(r, f)| r.iter().map(|v| v / f).collect())
        .collect();
    // A transit starts where some element's disturbance rises 8 times above its floor, and
    // extends while it stays above twice the floor, across dips of up to 1 s (then trimmed,
    // below).
    let (min_len, merge_gap, bridge) = (10usize, 200usize, (6.0 * fs) as usize / step);
    let mut windows = transit::stretches(
        &transit::largest(&ratio),
        &THRESHOLDS,
        merge_gap,
        settle,
        bridge,
    );
    // Each stretch ends where the element that stands out most (the nearest) falls below 5 %
    // of its largest disturbance in the stretch (in amplitude: 5 %·√2 of the RMS ratio).
    for w in windows.iter_mut() {
        let element_ratio = |e: usize, j: usize| rms[e][j] / floors[e];
        let (best, peak) = (0..rms.len())
            .map(|e| {
                (
                    e,
                    (w.0..=w.1)
                        .map(|j| element_ratio(e, j))
                        .fold(0.0f64, f64::max),
                )
            })
            .fold((0, 0.0), |acc, x| if x.1 > acc.1 { x } else { acc });
        let leave = (0.05 * std::f64::consts::SQRT_2 * peak).max(2.0);
        while w.0 < w.1 && element_ratio(best, w.0) <= leave {
            w.0 += 1;
        }
        while w.1 > w.0 && element_ratio(best, w.1) <= leave {
            w.1 -= 1;
        }
    }
    windows.retain(|(a, b)| b - a >= min_len);
    let t0 = first_ns as f64 / 1e9;
    let mut transits = Vec::new();
    let mut incoherent = 0;
    let elements: Vec<u8> = members.iter().map(|&i| sensors[i].element).collect();
    let member_ids: Vec<SensorId> = members.iter().map(|&i| sensors[i]).collect();
    // Per transit: its first sample and the filtered axis of every member over it.
    let mut stretches: Vec<(usize, Vec<Vec<f64>>)> = Vec::new();
    for (a, b) in &windows {
        let (sa, sb) = (a * step, ((b + 1) * step).min(n));
        let filtered = stream::filtered_stretch(&recording, &member_ids, &chain, sa, sb)?;
        let peaks: Vec<f64> = filtered
            .iter()
            .map(|y| y.iter().fold(0.0f64, |m, v| m.max(v.abs())))
            .collect();
        let nearest = transit::nearest(&peaks);
        let signals: Vec<&[f64]> = filtered.iter().map(Vec::as_slice).collect();
        let coherence = transit::coherence(&signals, nearest, 0, sb - sa);
        if members.len() > 1 && coherence < THRESHOLDS.min_coherence {
            incoherent += 1;
            continue;
        }
        stretches.push((sa, filtered));
        let top = peaks[nearest].max(1e-12);
        transits.push(Transit {
            start_unix_s: t0 + sa as f64 / fs,
            end_unix_s: t0 + sb as f64 / fs,
            nearest_element: elements[nearest],
            side: transit::side(nearest, elements.len()),
            normalized: peaks.iter().map(|p| p / top).collect(),
            peak_ut: peaks,
            coherence,
        });
    }
    // Noise floors outside transits (with 3 s margins), and the traction current in the raw axis.
    let margin = (3.0 * fs) as usize;
    let quiet = |k: usize| {
        windows
            .iter()
            .all(|(a, b)| k + margin < a * step || k > (b + 1) * step + margin)
    };
    let mut noise_floor_ut = Vec::new();
    let mut traction_ut = Vec::new();
    for fam in [Family::Pni, Family::Kmx] {
        let ids: Vec<usize> = (0..sensors.len())
            .filter(|&i| sensors[i].family == fam)
            .collect();
        if ids.is_empty() {
            continue;
        }
        // The median of 1 s RMS values outside transits: robust to the tails of transits and
        // to bursts of the currents' residual.
        let floors: Vec<f64> = ids
            .iter()
            .map(|&i| {
                let windowed = &kept[i].rms_floor;
                let outside: Vec<f64> = windowed
                    .iter()
                    .enumerate()
                    .filter(|(j, _)| *j >= settle && j + settle < windowed.len() && quiet(j * step))
                    .map(|(_, v)| *v)
                    .collect();
                median(&outside).ok_or_else(|| {
                    Error::Data(format!(
                        "{}: no quiet stretch outside the transits to measure the noise floor on",
                        sensors[i].key()
                    ))
                })
            })
            .collect::<Result<_>>()?;
        noise_floor_ut.push((fam.name(), median(&floors).unwrap_or(0.0)));
        let currents: Vec<f64> = ids
            .iter()
            .map(|&i| {
                let (f, psd) = &kept[i].raw_spectrum;
                let df = f.get(1).copied().unwrap_or(1.0);
                let power: f64 = f
                    .iter()
                    .zip(psd)
                    .filter(|(freq, _)| {
                        let h = (*freq / traction_hz).round();
                        h >= 1.0 && (*freq - h * traction_hz).abs() <= 0.5
                    })
                    .map(|(_, p)| p * df)
                    .sum();
                power.sqrt()
            })
            .collect();
        traction_ut.push((fam.name(), median(&currents).unwrap_or(0.0)));
    }
    let mut report = NeighborReport {
        transits,
        noise_floor_ut,
        traction_ut,
        incoherent_rejected: incoherent,
        elements,
        traction_hz,
        start_unix_s: t0,
        axis: options.axis.name(),
        warnings: coverage.warnings(&sensors, 0.99, "the recording"),
        written: Vec::new(),
    };
    report.written = output::write_outputs(
        options, &report, &sensors, &members, &kept, &stretches, fs, t0,
    )?;
    Ok(report)
}
