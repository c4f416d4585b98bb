//! `cargo xtask bench track`: the tracker on the simulated railway network (issue targets):
//! the map from the survey runs, every test run through the tunnel, cold starts without GNSS
//! over the test runs, and the time per recorded hour, with the release binaries.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

use anyhow::{bail, Context as _, Result};
use msas_analyze::network::evaluate::{convergence_m, score_run, TruthRow};
use msas_analyze::network::map::Map;
use msas_analyze::network::output::read_rows;
use msas_analyze::network::Network;
use msas_sim::network::{NetworkInfo, NetworkTruth};
use msas_sim::truth::Truth;

use crate::root;

fn run(program: &str, args: &[&std::ffi::OsStr]) -> Result<f64> {
    let started = Instant::now();
    let status = Command::new(crate::release_bin(program))
        .args(args)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .status()
        .with_context(|| format!("cannot run {program}"))?;
    if !status.success() {
        bail!("{program} {:?} failed", args);
    }
    Ok(started.elapsed().as_secs_f64())
}

/// The truth of a run as the scorer takes it, and where it passes the switch (m travelled).
pub fn truth_rows(network: &Network, truth: &NetworkTruth) -> Result<(Vec<TruthRow>, Option<f64>)> {
    let travelled = truth.travelled_m();
    let rows = (0..truth.unix_time_s.len())
        .map(|i| {
            let track = network
                .track_index(&truth.track_id[i])
                .with_context(|| format!("track {} is not in the map", truth.track_id[i]))?;
            Ok(TruthRow {
                unix_time_s: truth.unix_time_s[i],
                track,
                along_m: truth.along_m[i],
                in_tunnel: truth.in_tunnel[i],
                travelled_m: travelled[i],
            })
        })
        .collect::<Result<_>>()?;
    Ok((rows, truth.switch_travelled_m()))
}

fn os(s: &str) -> &std::ffi::OsStr {
    std::ffi::OsStr::new(s)
}

/// Simulates (once) and records the default network into `dir`.
fn scenario(dir: &Path) -> Result<(NetworkInfo, Vec<PathBuf>)> {
    let sim = dir.join("sim");
    if !sim.join("network.json").exists() {
        eprintln!("simulating the network into {} ...", sim.display());
        run(
            "msas-sim",
            &[os("network"), os("--force"), os("-o"), sim.as_os_str()],
        )?;
    }
    let info: NetworkInfo =
        serde_json::from_str(&std::fs::read_to_string(sim.join("network.json"))?)?;
    let mut mcaps = Vec::new();
    for r in &info.runs {
        let folder = sim.join(&r.name);
        let mcap = folder.join("rec.mcap");
        if !mcap.exists() {
            run(
                "msas-record",
                &[
                    folder.join("capture.txt").as_os_str(),
                    os("-o"),
                    mcap.as_os_str(),
                    os("--quiet"),
                ],
            )?;
        }
        mcaps.push(mcap);
    }
    Ok((info, mcaps))
}

/// `cargo xtask bench track`.
pub fn track() -> Result<()> {
    crate::build_release()?;
    let dir = root().join("target/bench/track");
    std::fs::create_dir_all(&dir)?;
    let (info, mcaps) = scenario(&dir)?;
    let sim = dir.join("sim");
    let surveys: Vec<&PathBuf> = (info.runs.iter().zip(&mcaps))
        .filter(|(r, _)| r.kind == "survey")
        .map(|(_, m)| m)
        .collect();
    let map_dir = dir.join("map");
    let mut args: Vec<&std::ffi::OsStr> = vec![os("map")];
    args.extend(surveys.iter().map(|p| p.as_os_str()));
    let tracks = sim.join("tracks.geojson");
    args.extend([
        os("--tracks"),
        tracks.as_os_str(),
        os("-o"),
        map_dir.as_os_str(),
        os("--quiet"),
    ]);
    let map_s = run("msas-analyze", &args)?;
    let network = Map::load(&map_dir)?.file.network;
    println!(
        "map of {} tracks from {} survey runs: {map_s:.2} s",
        network.tracks.len(),
        surveys.len()
    );
    println!();
    println!("| test run | route | tunnel s | RMSE m | p95 m | max m | within 2σ | track right after switch | time s | × real time |");
    println!("|---|---|---|---|---|---|---|---|---|---|");
    let (mut all_sq, mut all_n, mut all_max, mut right, mut after) =
        (0.0, 0usize, 0.0f64, 0.0, 0usize);
    let (mut within, mut recorded_s, mut tracking_s) = (0.0, 0.0, 0.0);
    let mut p95 = Vec::new();
    let mut truths = Vec::new();
    let mut figure = None;
    for (r, mcap) in info
        .runs
        .iter()
        .zip(&mcaps)
        .filter(|(r, _)| r.kind == "test")
    {
        let truth: Truth = serde_json::from_str(&std::fs::read_to_string(
            sim.join(&r.name).join("truth.json"),
        )?)?;
        let truth = truth.network.context("not a network run")?;
        let out = dir.join(format!("track-{}", r.name));
        let s = run(
            "msas-analyze",
            &[
                os("track"),
                mcap.as_os_str(),
                os("--map"),
                map_dir.as_os_str(),
                os("-o"),
                out.as_os_str(),
                os("--quiet"),
            ],
        )?;
        let rows = read_rows(&out, &network)?;
        let (truth_rows, switch) = truth_rows(&network, &truth)?;
        let score = score_run(&network, &rows, &truth_rows, switch);
        let span = truth.unix_time_s.last().copied().unwrap_or(0.0)
            - truth.unix_time_s.first().copied().unwrap_or(0.0);
        println!(
            "| {} | {} | {:.0} | {:.2} | {:.2} | {:.2} | {:.1} % | {:.2} % | {:.2} | {:.0} |",
            r.name,
            r.route,
            score.tunnel_rows as f64 / 10.0,
            score.tunnel_rmse_m,
            score.tunnel_p95_m,
            score.tunnel_max_m,
            100.0 * score.tunnel_within_2_sigma,
            100.0 * score.after_switch_right,
            s,
            span / s
        );
        all_sq += score.tunnel_rmse_m.powi(2) * score.tunnel_rows as f64;
        all_n += score.tunnel_rows;
        all_max = all_max.max(score.tunnel_max_m);
        within += score.tunnel_within_2_sigma * score.tunnel_rows as f64;
        right += score.after_switch_right * score.after_switch_rows as f64;
        after += score.after_switch_rows;
        p95.push(score.tunnel_p95_m);
        if r.route.contains('X') && figure.is_none() {
            figure = Some((
                r.name.clone(),
                score.tunnel_errors.clone(),
                truth.switch_unix_s,
            ));
        }
        recorded_s += span;
        tracking_s += s;
        truths.push((mcap.clone(), truth_rows));
    }
    let n = all_n.max(1) as f64;
    println!(
        "| all | | {:.0} | {:.2} | {:.2} (worst run) | {:.2} | {:.1} % | {:.2} % | {:.2} | {:.0} |",
        all_n as f64 / 10.0,
        (all_sq / n).sqrt(),
        p95.iter().copied().fold(0.0, f64::max),
        all_max,
        100.0 * within / n,
        100.0 * right / after.max(1) as f64,
        tracking_s,
        recorded_s / tracking_s.max(1e-9)
    );
    println!();
    println!(
        "tracking: {:.1} s per recorded hour ({:.0}x real time, 11 elements x 2 families, GNSS where the recording has it)",
        3600.0 * tracking_s / recorded_s.max(1e-9),
        recorded_s / tracking_s.max(1e-9)
    );
    if let Some((name, errors, switch)) = figure {
        let path = dir.join("tunnel-error.svg");
        std::fs::write(&path, tunnel_chart(&name, &errors, switch))?;
        println!("the error through the tunnel of {name}: {}", path.display());
    }
    // Cold starts: every 20 s of every test run, each tracked without GNSS over 150 m.
    let (mut starts, mut held, mut distances, mut cold_s, mut cold_recorded) =
        (0, 0, Vec::new(), 0.0, 0.0);
    for (mcap, rows) in &truths {
        let Some(mut k) = rows.iter().position(|r| r.travelled_m > 20.0) else {
            continue;
        };
        while let Some(end) = rows[k..]
            .iter()
            .position(|r| r.travelled_m > rows[k].travelled_m + 150.0)
        {
            let out = dir.join("cold");
            let (from, to) = (rows[k].unix_time_s, rows[k + end].unix_time_s);
            let s = run(
                "msas-analyze",
                &[
                    os("track"),
                    mcap.as_os_str(),
                    os("--map"),
                    map_dir.as_os_str(),
                    os("--gnss"),
                    os("none"),
                    os("--from-s"),
                    os(&format!("{from:.1}")),
                    os("--to-s"),
                    os(&format!("{to:.1}")),
                    os("-o"),
                    out.as_os_str(),
                    os("--quiet"),
                ],
            )?;
            let tracked = read_rows(&out, &network)?;
            let d = convergence_m(&network, &tracked, rows, 5.0);
            starts += 1;
            held += usize::from(d.is_some_and(|d| d <= 100.0));
            distances.push(d.unwrap_or(f64::INFINITY));
            cold_s += s;
            cold_recorded += to - from;
            k += 200;
            if k >= rows.len() {
                break;
            }
        }
    }
    distances.sort_by(f64::total_cmp);
    let median = distances
        .get(distances.len() / 2)
        .copied()
        .unwrap_or(f64::NAN);
    println!(
        "cold start (--gnss none): {held} of {starts} within 5 m after 100 m of travel ({:.1} %), median convergence {median:.0} m, {:.1} s per start ({:.0}x real time)",
        100.0 * held as f64 / starts.max(1) as f64,
        cold_s / starts.max(1) as f64,
        cold_recorded / cold_s.max(1e-9)
    );
    Ok(())
}

/// The figure of a run's error through the tunnel: |error| and 2σ against the time in the
/// tunnel, the switch marked.
pub fn tunnel_chart(name: &str, errors: &[(f64, f64, f64)], switch_unix_s: Option<f64>) -> String {
    use msas_analyze::core::plot::{Chart, Style};
    let t0 = errors.first().map_or(0.0, |e| e.0);
    let mut chart = Chart::new(
        format!("Along-track error through the 60+ s tunnel without GNSS ({name}, A-X-B)"),
        "time in the tunnel, s",
        "m",
    )
    .with(
        "|error|",
        errors.iter().map(|e| (e.0 - t0, e.1)).collect(),
        Style::Line,
    )
    .with(
        "2σ (sigma_m)",
        errors.iter().map(|e| (e.0 - t0, 2.0 * e.2)).collect(),
        Style::Dashed,
    );
    if let Some(s) = switch_unix_s {
        let top = errors
            .iter()
            .map(|e| (2.0 * e.2).max(e.1))
            .fold(0.0, f64::max);
        chart = chart.with("switch", vec![(s - t0, 0.0), (s - t0, top)], Style::Dashed);
    }
    chart.y_range = Some((0.0, 2.0));
    chart.to_svg()
}
