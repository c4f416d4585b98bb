//! The poses of a calibration session: the reference fluxgate's readings (`poses.csv`), or
//! the still periods found in the recording when there is none.

use std::path::Path;

use msas_mcap::Recording;
use serde::Serialize;

use crate::core::kinds::{Family, SensorId};
use crate::core::samples::{for_each_sample, Pass};
use crate::error::{Error, Result};

/// One reference reading.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Pose {
    /// Time of the reading, Unix s.
    pub unix_time_s: f64,
    /// The reference field, µT (absent for still periods found without a reference).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub reference_ut: Option<[f64; 3]>,
}

/// Parses `poses.csv`: header `unix_time_s,x_ut,y_ut,z_ut`, one pose a line.
pub fn read_poses(path: &Path) -> Result<Vec<Pose>> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
    let mut reader = csv::ReaderBuilder::new()
        .has_headers(true)
        .trim(csv::Trim::All)
        .flexible(true)
        .from_reader(text.as_bytes());
    let header_ok = reader
        .headers()
        .is_ok_and(|h| h.iter().eq(["unix_time_s", "x_ut", "y_ut", "z_ut"]));
    if !header_ok {
        return Err(Error::Input(format!(
            "{}: the header must be unix_time_s,x_ut,y_ut,z_ut",
            path.display()
        )));
    }
    let mut poses = Vec::new();
    for record in reader.records() {
        let bad = |line: u64, got: &str| {
            Error::Input(format!(
                "{}:{line}: expected four numbers, got {got:?}",
                path.display()
            ))
        };
        let record = record.map_err(|e| {
            let line = e.position().map_or(0, csv::Position::line);
            bad(line, &e.to_string())
        })?;
        let line = record.position().map_or(0, csv::Position::line);
        if record.iter().all(str::is_empty) {
            continue;
        }
        let v: Vec<f64> = record
            .iter()
            .map(str::parse::<f64>)
            .collect::<std::result::Result<_, _>>()
            .ok()
            .filter(|v: &Vec<f64>| v.len() == 4 && v.iter().all(|x| x.is_finite()))
            .ok_or_else(|| bad(line, &record.iter().collect::<Vec<_>>().join(",")))?;
        poses.push(Pose {
            unix_time_s: v[0],
            reference_ut: Some([v[1], v[2], v[3]]),
        });
    }
    poses.sort_by(|a, b| a.unix_time_s.total_cmp(&b.unix_time_s));
    Ok(poses)
}

/// Finds still periods from one sensor: 0.1 s block means that change less than a few times
/// the noise for at least a second; returns the centre time of each, Unix s.
pub(super) fn still_periods(
    recording: &Recording,
    probe: SensorId,
    sync_hz: f64,
) -> Result<Vec<f64>> {
    let pass = Pass {
        sensors: &[probe],
        window_ns: None,
        calibration: None,
        period_ns: (1e9 / sync_hz) as u64,
    };
    let block = (sync_hz / 10.0).max(1.0) as usize;
    let limit = match probe.family {
        Family::Pni => 0.1,
        Family::Kmx => 0.7,
    };
    let mut blocks: Vec<(f64, [f64; 3])> = Vec::new();
    let mut acc = ([0.0; 3], 0usize, 0.0);
    for_each_sample(recording, &pass, &mut |_| {}, &mut |_, t, m| {
        for (a, v) in acc.0.iter_mut().zip(m) {
            *a += v;
        }
        acc.1 += 1;
        acc.2 += t as f64 / 1e9;
        if acc.1 == block {
            let n = block as f64;
            blocks.push((acc.2 / n, acc.0.map(|v| v / n)));
            acc = ([0.0; 3], 0, 0.0);
        }
    })?;
    let mut periods = Vec::new();
    let mut run_start = 0;
    let still = |a: &[f64; 3], b: &[f64; 3]| {
        ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt() < limit
    };
    for i in 1..=blocks.len() {
        let ends = i == blocks.len() || !still(&blocks[i - 1].1, &blocks[i].1);
        if ends {
            if i - run_start >= 10 {
                let mid = (blocks[run_start].0 + blocks[i - 1].0) / 2.0;
                periods.push(mid);
            }
            run_start = i;
        }
    }
    Ok(periods)
}

/// The time span of the poses, for messages.
pub(super) fn span_text(poses: &[Pose]) -> String {
    match (poses.first(), poses.last()) {
        (Some(a), Some(b)) => format!("Unix {:.1} s to {:.1} s", a.unix_time_s, b.unix_time_s),
        _ => "none".to_owned(),
    }
}
