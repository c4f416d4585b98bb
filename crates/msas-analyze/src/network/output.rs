//! What `track` writes (CONTRACT §8): `track.csv`, `track.json` (settings, and the error
//! against the GNSS withheld from the filter), `track.mcap` (`/msas/localization`,
//! `/msas/track`), `probabilities.csv` and the plots.

use std::path::Path;

use msas_mcap::{topics, RecordingWriter, WriterOptions};
use serde::Serialize;

use super::placement::match_fixes;
pub use super::track::row_messages;
use super::track::{GnssUse, Row, Status, TrackOptions, Tracked, TrackerConfig};
use super::{Network, Place};
use crate::core::csv::Table;
use crate::core::output::OutputDir;
use crate::core::plot::{Chart, Style};
use crate::error::{Error, Result};

/// The error of the estimate against fixes the filter did not see.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Against {
    /// Fixes compared (map-matched onto a track).
    pub fixes: usize,
    /// Along-track RMSE, m (where the tracks differ, the shorter of the distances over the
    /// graph and in the plane).
    pub rmse_m: f64,
    /// 95th percentile, m.
    pub p95_m: f64,
    /// Largest, m.
    pub max_m: f64,
    /// Share of the compared rows whose track agrees with the fix's map-matched track.
    pub track_agreement: f64,
}

/// `track.json`.
#[derive(Debug, Clone, Serialize)]
pub struct TrackSummary {
    /// The recording.
    pub recording: String,
    /// MAPDIR.
    pub map: String,
    /// `all` or `none`.
    pub gnss: GnssUse,
    /// Outages asked for, Unix s.
    pub gnss_outages: Vec<(f64, f64)>,
    /// The calibration applied.
    pub calibration: Option<String>,
    /// Particles.
    pub particles: usize,
    /// The filter's seed.
    pub seed: u64,
    /// The settings file given (`--config`), if any.
    pub config_file: Option<String>,
    /// Every setting the tracker ran with (`docs/tracker.toml`'s keys), whether from the
    /// file or the defaults: a run can be repeated from its `track.json` alone.
    pub config: TrackerConfig,
    /// Rows written.
    pub rows: usize,
    /// Seconds of recording tracked.
    pub span_s: f64,
    /// Global searches (cold start, recovery).
    pub searches: usize,
    /// Their mean wall time on this machine, ms (null without a search).
    pub search_ms_mean: Option<f64>,
    /// The longest one's, ms.
    pub search_ms_max: Option<f64>,
    /// The index of the map's signatures' build time before the first search, ms (null:
    /// not built).
    pub index_ms: Option<f64>,
    /// Share of rows with a track named.
    pub named_share: f64,
    /// Against the withheld GNSS, when some was withheld.
    pub against_gnss: Option<Against>,
    /// The first row that holds a place (`tracking` or `standstill`): seconds after the
    /// first row, and metres travelled by then (the estimate's speed integrated); null if
    /// none does.
    pub first_lock_s: Option<f64>,
    /// See `first_lock_s`, m.
    pub first_lock_m: Option<f64>,
    /// Against the withheld GNSS from the first lock on.
    pub against_gnss_after_lock: Option<Against>,
    /// Share of rows of each status.
    pub status_share: StatusShare,
    /// GNSS fixes the filter used, and those it did not because they lie far from every
    /// track.
    pub gnss_fixes_used: usize,
    /// See `gnss_fixes_used`.
    pub gnss_fixes_off_network: usize,
    /// What the user should know (a recording that does not match the map, say).
    pub warnings: Vec<String>,
}

/// Share of rows of each status.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct StatusShare {
    /// `tracking`.
    pub tracking: f64,
    /// `standstill`.
    pub standstill: f64,
    /// `searching`.
    pub searching: f64,
    /// `lost`.
    pub lost: f64,
}

impl StatusShare {
    fn of(rows: &[Row]) -> Self {
        let n = rows.len().max(1) as f64;
        let share = |s: Status| rows.iter().filter(|r| r.status == s).count() as f64 / n;
        StatusShare {
            tracking: share(Status::Tracking),
            standstill: share(Status::Standstill),
            searching: share(Status::Searching),
            lost: share(Status::Lost),
        }
    }
}

/// The first locked row: its index, seconds after the first row and metres travelled by
/// then (the rows' speed integrated).
pub fn first_lock(rows: &[Row]) -> Option<(usize, f64, f64)> {
    let i = rows.iter().position(|r| r.status.locked())?;
    let t0 = rows.first()?.unix_time_s;
    let travelled: f64 = rows[..=i]
        .windows(2)
        .map(|w| w[1].speed_mps.abs() * (w[1].unix_time_s - w[0].unix_time_s))
        .sum();
    Some((i, rows[i].unix_time_s - t0, travelled))
}

/// What a user should be told of a tracking: GNSS off the network, a field that never
/// matched, a run that ends without a place.
pub fn warnings(tracked: &Tracked) -> Vec<String> {
    let mut out = Vec::new();
    if tracked.strong_field_s > 0.0 {
        let field = tracked.mean_field_ut.unwrap_or(f64::NAN);
        out.push(format!(
            "the sensors saw {field:.0} µT on average, far above the Earth's field (25-66 µT): \
             a DC traction current or steel beside the array dominates it, and the tracker \
             did not use the field for {:.0} s of the run (above {} µT): there the place \
             rests on the IMU and GNSS alone",
            tracked.strong_field_s, tracked.config.field.strong_field_ut
        ));
    }
    let fixes = tracked.used_fixes + tracked.off_network_fixes;
    if tracked.off_network_fixes > 0 && tracked.off_network_fixes * 2 >= fixes {
        out.push(format!(
            "{} of {} GNSS fixes lie farther than {} m from every track of the map: the \
             recording may not be of this network (they were not used)",
            tracked.off_network_fixes, fixes, tracked.config.gnss.off_network_m
        ));
    }
    let locked = tracked.rows.iter().filter(|r| r.status.locked()).count();
    if tracked.rows.is_empty() {
        out.push("the filter made no estimate: no window of the field matched".to_owned());
    } else if locked == 0 {
        out.push(
            "the filter never held a place: the recording's field matches the map nowhere \
             (is it of this network?)"
                .to_owned(),
        );
    } else if let Some(last) = tracked.rows.last().filter(|r| !r.status.locked()) {
        out.push(format!(
            "the filter ends {}: the last rows hold no place",
            last.status.as_str()
        ));
    }
    out
}

/// How far apart two places are, m: the shorter of the distance over the track graph (the
/// end of a crossover and the same point of the track it joins are 0 m apart) and the
/// distance in the plane (just past a switch, a place on the branch and one on the straight
/// track lie side by side, however far apart over the graph). Whether the track is right is
/// scored apart. (The summary's comparison with withheld fixes; the tests score strictly.)
pub fn place_error(network: &Network, a: Place, b: Place) -> f64 {
    let graph = network.route_distance_m(a, b);
    let (p, q) = (
        network.tracks[a.0].point(a.1),
        network.tracks[b.0].point(b.1),
    );
    graph.min(super::dist(p, q))
}

/// RMSE, 95th percentile and largest of errors, m (None without any).
pub fn error_stats(errors: &[f64]) -> Option<(f64, f64, f64)> {
    if errors.is_empty() {
        return None;
    }
    let n = errors.len();
    let rmse = (errors.iter().map(|e| e * e).sum::<f64>() / n as f64).sqrt();
    let max = errors.iter().copied().fold(0.0, f64::max);
    let mut sorted = errors.to_vec();
    sorted.sort_by(f64::total_cmp);
    let p95 = sorted[((n as f64 * 0.95).ceil() as usize).clamp(1, n) - 1];
    Some((rmse, p95, max))
}

/// Each fix map-matched and compared with the row nearest in time (within 0.2 s): its time,
/// the error (along the track when both name the same track, else the shorter of the
/// distances over the graph and in the plane, [`place_error`]) and whether the row names the
/// fix's track.
fn compare(
    network: &Network,
    rows: &[Row],
    fixes: &[(f64, crate::core::geo::LatLon)],
) -> Vec<(f64, f64, bool)> {
    let plane: Vec<(u64, [f64; 2])> = fixes
        .iter()
        .map(|(t, f)| ((t * 1e9) as u64, network.to_plane(*f)))
        .collect();
    let matched = match_fixes(network, &plane, super::map::GNSS_SIGMA_M);
    fixes
        .iter()
        .zip(matched)
        .filter_map(|((t, _), place)| {
            let place = place?;
            let i = rows.partition_point(|r| r.unix_time_s < *t);
            let row = [i.checked_sub(1), Some(i)]
                .into_iter()
                .flatten()
                .filter_map(|k| rows.get(k))
                .min_by(|a, b| {
                    (a.unix_time_s - t)
                        .abs()
                        .total_cmp(&(b.unix_time_s - t).abs())
                })
                .filter(|r| (r.unix_time_s - t).abs() <= 0.2)?;
            let error = place_error(network, (row.best_track, row.along_m), place);
            let agrees = row.best_track == place.0 && row.track_id.is_some();
            Some((*t, error, agrees))
        })
        .collect()
}

/// The error of the rows against fixes the filter did not see.
pub fn against(
    network: &Network,
    rows: &[Row],
    fixes: &[(f64, crate::core::geo::LatLon)],
) -> Option<Against> {
    let compared = compare(network, rows, fixes);
    let errors: Vec<f64> = compared.iter().map(|c| c.1).collect();
    let (rmse_m, p95_m, max_m) = error_stats(&errors)?;
    let n = compared.len();
    let agree = compared.iter().filter(|c| c.2).count();
    Some(Against {
        fixes: n,
        rmse_m,
        p95_m,
        max_m,
        track_agreement: agree as f64 / n as f64,
    })
}

/// Writes every output into `dir` (refused if it holds anything and `existing` refuses; the
/// files appear in it only once all are written); returns the summary and the files.
pub fn write_outputs(
    options: &TrackOptions,
    network: &Network,
    tracked: &Tracked,
    dir: &Path,
    existing: msas_output::Existing,
) -> Result<(TrackSummary, Vec<std::path::PathBuf>)> {
    let mut out = OutputDir::create(dir, existing)?;
    let mut csv = Table::new([
        "unix_time_s",
        "track_id",
        "along_m",
        "lat",
        "lon",
        "speed_mps",
        "sigma_m",
        "gnss_used",
        "status",
    ])?;
    let mut probabilities = Table::new(
        std::iter::once("unix_time_s").chain(network.tracks.iter().map(|t| t.id.as_str())),
    )?;
    for r in &tracked.rows {
        let time = format!("{:.3}", r.unix_time_s);
        csv.row([
            time.clone(),
            r.track_id.clone().unwrap_or_default(),
            format!("{:.3}", r.along_m),
            format!("{:.8}", r.lat),
            format!("{:.8}", r.lon),
            format!("{:.3}", r.speed_mps),
            format!("{:.3}", r.sigma_m),
            r.gnss_used.to_string(),
            r.status.as_str().to_owned(),
        ])?;
        probabilities
            .row(std::iter::once(time).chain(r.probability.iter().map(|p| format!("{p:.4}"))))?;
    }
    let (csv, probabilities) = (csv.finish()?, probabilities.finish()?);
    out.write("track.csv", &csv)?;
    out.write("probabilities.csv", &probabilities)?;
    let against_gnss = against(network, &tracked.rows, &tracked.withheld);
    let lock = first_lock(&tracked.rows);
    let named = tracked.rows.iter().filter(|r| r.track_id.is_some()).count();
    let summary = TrackSummary {
        recording: options.recording.display().to_string(),
        map: options.map.display().to_string(),
        gnss: options.gnss,
        gnss_outages: options.outages.clone(),
        calibration: options
            .calibration
            .as_ref()
            .map(|p| p.display().to_string()),
        particles: options.particles,
        seed: options.seed,
        config_file: options
            .config_file
            .as_ref()
            .map(|p| p.display().to_string()),
        config: tracked.config,
        rows: tracked.rows.len(),
        span_s: tracked.span_s,
        searches: tracked.searches,
        search_ms_mean: tracked.search_ms.map(|s| s.0),
        search_ms_max: tracked.search_ms.map(|s| s.1),
        index_ms: tracked.index_ms,
        named_share: named as f64 / tracked.rows.len().max(1) as f64,
        against_gnss: against_gnss.clone(),
        first_lock_s: lock.map(|l| l.1),
        // The tracker's own account of the metres, which knows the speed before the lock
        // from the IMU; the rows' speeds integrated where it has none.
        first_lock_m: lock.map(|l| tracked.first_lock_m.unwrap_or(l.2)),
        against_gnss_after_lock: lock.and_then(|(i, _, _)| {
            let t = tracked.rows[i].unix_time_s;
            let after: Vec<_> = tracked
                .withheld
                .iter()
                .filter(|w| w.0 >= t)
                .cloned()
                .collect();
            against(network, &tracked.rows[i..], &after)
        }),
        status_share: StatusShare::of(&tracked.rows),
        gnss_fixes_used: tracked.used_fixes,
        gnss_fixes_off_network: tracked.off_network_fixes,
        warnings: warnings(tracked),
    };
    let json = serde_json::to_string_pretty(&summary).map_err(|e| Error::Data(e.to_string()))?;
    out.write("track.json", &(json + "\n"))?;
    write_mcap(&out.file("track.mcap"), &tracked.rows)?;
    // Plots: σ and speed along the recording, the track probabilities.
    let t0 = tracked.rows.first().map_or(0.0, |r| r.unix_time_s);
    // σ spans 0.1 m while tracking to kilometres while searching: a logarithmic axis.
    let mut sigma = Chart::new(
        "Along-track uncertainty",
        crate::core::time::since_start(t0),
        "sigma_m, m (logarithmic)",
    )
    .with(
        "1-σ",
        tracked
            .rows
            .iter()
            .map(|r| (r.unix_time_s - t0, r.sigma_m))
            .collect(),
        Style::Line,
    );
    sigma.log_y = true;
    out.figure(
        "sigma.svg",
        &sigma.to_svg(),
        "The filter's 1-σ along-track uncertainty",
    )?;
    out.figure(
        "map.svg",
        &map_view(network, tracked).to_svg(),
        "The network, the GNSS fixes and the estimate (one a second) coloured by its σ",
    )?;
    let mut prob = Chart::new(
        "Track probabilities",
        crate::core::time::since_start(t0),
        "probability",
    );
    for (k, t) in network.tracks.iter().enumerate() {
        prob = prob.with(
            t.id.clone(),
            tracked
                .rows
                .iter()
                .map(|r| (r.unix_time_s - t0, r.probability[k]))
                .collect(),
            Style::Line,
        );
    }
    prob.y_range = Some((0.0, 1.0));
    out.figure(
        "probabilities.svg",
        &prob.to_svg(),
        "The probability of every track",
    )?;
    if !tracked.withheld.is_empty() {
        let errors = errors_over_time(network, &tracked.rows, &tracked.withheld);
        let chart = Chart::new(
            "Error against the withheld GNSS",
            crate::core::time::since_start(t0),
            "error, m",
        )
        .with(
            "|estimate − GNSS|",
            errors.iter().map(|(t, e)| (t - t0, *e)).collect(),
            Style::Line,
        )
        .with(
            "2σ",
            errors
                .iter()
                .filter_map(|(t, _)| {
                    let i = tracked.rows.partition_point(|r| r.unix_time_s < *t);
                    tracked.rows.get(i).map(|r| (t - t0, 2.0 * r.sigma_m))
                })
                .collect(),
            Style::Dashed,
        );
        out.figure(
            "error.svg",
            &chart.to_svg(),
            "Along-track error against the GNSS withheld from the filter",
        )?;
    }
    let settings = vec![
        ("recording".to_owned(), summary.recording.clone()),
        ("map".to_owned(), summary.map.clone()),
        (
            "GNSS".to_owned(),
            format!("{:?}", summary.gnss).to_lowercase(),
        ),
        (
            "calibration".to_owned(),
            summary
                .calibration
                .clone()
                .unwrap_or_else(|| "none".to_owned()),
        ),
        ("particles".to_owned(), summary.particles.to_string()),
        ("seed".to_owned(), summary.seed.to_string()),
        (
            "settings".to_owned(),
            summary
                .config_file
                .clone()
                .unwrap_or_else(|| "defaults".to_owned()),
        ),
        ("start".to_owned(), crate::core::time::utc(t0)),
    ];
    out.report(
        "msas-analyze track",
        settings,
        super::track_table(&summary),
        &summary.warnings,
    )?;
    let files = out.finish()?;
    Ok((summary, files))
}

/// A class of rows on the map view: its legend label, its palette colour, which rows.
type RowClass = (&'static str, usize, fn(&Row) -> bool);

/// The map view: every track, the estimate once a second coloured by its σ (rows that hold
/// no place, searching or lost, apart), and over them the GNSS fixes given to the filter
/// and those withheld.
fn map_view(network: &Network, tracked: &Tracked) -> Chart {
    let mut chart = Chart::new(
        "Map: the estimate coloured by σ",
        "east of the network's origin (m)",
        "north (m)",
    );
    chart.equal_aspect = true;
    for t in &network.tracks {
        let step = (t.length_m() / 400.0).max(1.0);
        let points = (0..=(t.length_m() / step).ceil() as usize)
            .map(|k| {
                let p = t.point((k as f64 * step).min(t.length_m()));
                (p[0], p[1])
            })
            .collect();
        chart = chart.with_colour(format!("track {}", t.id), points, Style::Line, 7);
    }
    // (label, colour, holds): σ classes of the rows that hold a place, then the others.
    let classes: [RowClass; 4] = [
        ("estimate, σ ≤ 1 m", 2, |r| {
            r.status.locked() && r.sigma_m <= 1.0
        }),
        ("estimate, σ 1-5 m", 1, |r| {
            r.status.locked() && r.sigma_m > 1.0 && r.sigma_m <= 5.0
        }),
        ("estimate, σ > 5 m", 3, |r| {
            r.status.locked() && r.sigma_m > 5.0
        }),
        ("no place held", 5, |r| !r.status.locked()),
    ];
    let to_plane = |r: &Row| {
        let p = network.to_plane(crate::core::geo::LatLon {
            lat: r.lat,
            lon: r.lon,
        });
        (p[0], p[1])
    };
    for (label, colour, holds) in classes {
        let points: Vec<(f64, f64)> = (tracked.rows.iter().step_by(10))
            .filter(|r| holds(r))
            .map(to_plane)
            .collect();
        if !points.is_empty() {
            chart = chart.with_colour(label, points, Style::Points, colour);
        }
    }
    let plane = |fixes: &[(f64, crate::core::geo::LatLon)]| -> Vec<(f64, f64)> {
        fixes
            .iter()
            .map(|(_, f)| {
                let p = network.to_plane(*f);
                (p[0], p[1])
            })
            .collect()
    };
    if !tracked.given.is_empty() {
        chart = chart.with_colour("GNSS fix", plane(&tracked.given), Style::Points, 0);
    }
    if !tracked.withheld.is_empty() {
        chart = chart.with_colour(
            "GNSS fix withheld",
            plane(&tracked.withheld),
            Style::Points,
            9,
        );
    }
    chart
}

/// The error at each withheld fix: (Unix s, m).
pub fn errors_over_time(
    network: &Network,
    rows: &[Row],
    fixes: &[(f64, crate::core::geo::LatLon)],
) -> Vec<(f64, f64)> {
    compare(network, rows, fixes)
        .into_iter()
        .map(|(t, e, _)| (t, e))
        .collect()
}

fn write_mcap(path: &Path, rows: &[Row]) -> Result<()> {
    let file = std::fs::File::create(path).map_err(|e| Error::io(path, e))?;
    let mut w = RecordingWriter::new(
        std::io::BufWriter::new(file),
        concat!("msas-analyze ", env!("CARGO_PKG_VERSION")),
        WriterOptions::default(),
    )?;
    let [(localization, fix_schema), (track, estimate_schema)] = topics::TRACKER;
    let fix = w.channel(localization, fix_schema)?;
    let estimate = w.channel(track, estimate_schema)?;
    for r in rows {
        let (t_ns, location, track_estimate) = row_messages(r);
        w.write(fix, t_ns, t_ns, &location)?;
        w.write(estimate, t_ns, t_ns, &track_estimate)?;
    }
    w.finish()?;
    Ok(())
}

/// Reads back the rows `track` wrote into `dir` (`track.csv` and `probabilities.csv`).
pub fn read_rows(dir: &Path, network: &Network) -> Result<Vec<Row>> {
    let read = |name: &str| {
        let path = dir.join(name);
        std::fs::read_to_string(&path).map_err(|e| Error::io(&path, e))
    };
    let (track, probabilities) = (read("track.csv")?, read("probabilities.csv")?);
    let (_, track) = crate::core::csv::read(&track, "track.csv")?;
    let (header, probabilities) = crate::core::csv::read(&probabilities, "probabilities.csv")?;
    let bad = |line: &[String]| {
        Error::Data(format!(
            "{}: a row is not of track: {:?}",
            dir.display(),
            line.join(",")
        ))
    };
    if track.len() != probabilities.len() || header.len() != network.tracks.len() + 1 {
        return Err(Error::Data(format!(
            "{}: track.csv and probabilities.csv are not of one tracking on this map",
            dir.display()
        )));
    }
    let mut rows = Vec::new();
    for (f, p) in track.iter().zip(&probabilities) {
        let probability: Vec<f64> = p
            .iter()
            .skip(1)
            .map(|x| x.parse().map_err(|_| bad(p)))
            .collect::<Result<_>>()?;
        if f.len() != 9 {
            return Err(bad(f));
        }
        let status = Status::parse(&f[8]).ok_or_else(|| bad(f))?;
        let num = |i: usize| f[i].parse::<f64>().map_err(|_| bad(f));
        let best_track = (0..probability.len())
            .max_by(|&a, &b| probability[a].total_cmp(&probability[b]))
            .unwrap_or(0);
        rows.push(Row {
            unix_time_s: num(0)?,
            track_id: (!f[1].is_empty()).then(|| f[1].to_owned()),
            along_m: num(2)?,
            lat: num(3)?,
            lon: num(4)?,
            speed_mps: num(5)?,
            sigma_m: num(6)?,
            gnss_used: f[7] == "true",
            status,
            probability,
            best_track,
        });
    }
    Ok(rows)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_first_lock_is_the_first_row_that_holds_a_place_and_the_metres_to_it() {
        let row = |t: f64, speed_mps: f64, status: Status| Row {
            unix_time_s: t,
            track_id: None,
            along_m: 0.0,
            lat: 0.0,
            lon: 0.0,
            speed_mps,
            sigma_m: 1.0,
            gnss_used: false,
            status,
            probability: vec![1.0],
            best_track: 0,
        };
        let rows = [
            row(100.0, 10.0, Status::Searching),
            row(100.1, -10.0, Status::Searching),
            row(100.2, 10.0, Status::Tracking),
            row(100.3, 10.0, Status::Lost),
        ];
        let (i, s, m) = first_lock(&rows).unwrap_or_default();
        assert_eq!(i, 2);
        assert!(
            (s - 0.2).abs() < 1e-9 && (m - 2.0).abs() < 1e-9,
            "{s} s {m} m"
        );
        assert!(first_lock(&rows[..2]).is_none());
    }

    #[test]
    fn a_field_far_above_the_earth_s_is_warned_of_and_an_ordinary_one_is_not() {
        let tracked = |mean_field_ut, strong_field_s| Tracked {
            rows: Vec::new(),
            withheld: Vec::new(),
            given: Vec::new(),
            mean_field_ut,
            samples: 0,
            span_s: 0.0,
            searches: 0,
            search_ms: None,
            index_ms: None,
            first_lock_m: None,
            used_fixes: 0,
            off_network_fixes: 0,
            strong_field_s,
            config: TrackerConfig::default(),
        };
        let says = |w: &[String]| w.iter().any(|w| w.contains("far above the Earth's field"));
        // The tracker set the field aside for 300 s: the warning says so, and for how long.
        let warned = warnings(&tracked(Some(420.0), 300.0));
        assert!(says(&warned));
        assert!(
            warned
                .iter()
                .any(|w| w.contains("did not use the field for 300 s")),
            "{warned:?}"
        );
        assert!(!says(&warnings(&tracked(Some(52.0), 0.0))));
        assert!(!says(&warnings(&tracked(None, 0.0))));
    }
}
