//! `cargo xtask bench …`: `record` converts a simulated drive and a test-pattern capture with
//! the release binary and reports wall time, throughput and peak memory of the recorder.

use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

use anyhow::{bail, Context as _, Result};
use msas_wire::testing::{generate, Pattern, Tag};

use crate::{cmd, root};

/// Waits for a child and returns whether it succeeded and its peak resident memory, bytes.
#[allow(unsafe_code)]
pub(crate) fn wait_with_peak_rss(child: std::process::Child) -> Result<(bool, u64)> {
    let pid = child.id() as libc::pid_t;
    let mut status: libc::c_int = 0;
    // SAFETY: wait4 fills a plain status word and struct that we own, for a child of ours
    // that nothing else waits for (the `Child` is dropped without `wait`).
    let mut usage: libc::rusage = unsafe { std::mem::zeroed() };
    let rc = unsafe { libc::wait4(pid, &mut status, 0, &mut usage) };
    if rc != pid {
        bail!("wait4 failed: {}", std::io::Error::last_os_error());
    }
    let ok = libc::WIFEXITED(status) && libc::WEXITSTATUS(status) == 0;
    // ru_maxrss is in kilobytes on Linux.
    Ok((ok, (usage.ru_maxrss.max(0) as u64) * 1024))
}

/// One capture to convert: where it is, how long it lasts and how many frames it holds.
struct Capture {
    name: &'static str,
    path: PathBuf,
    seconds: f64,
    frames: u64,
}

/// A simulated drive of at least `minutes`: the 360 m route driven there and back until the
/// capture lasts that long, 11 elements with 35 frames per SYNC, the noise of thesis Table
/// 2.1, GNSS at 1 Hz. What real data compresses and formats like.
fn drive_capture(dir: &Path, minutes: u64) -> Result<Capture> {
    let folder = dir.join(format!("drive-{minutes}min"));
    let capture = folder.join("capture.txt");
    let truth_path = folder.join("truth.json");
    if !capture.exists() || !truth_path.exists() {
        eprintln!(
            "simulating a {minutes}-minute drive into {} ...",
            folder.display()
        );
        // About 102 s a run, there and back. The simulator runs as a process of its own: a
        // child forked from a process holding the drive's model would report that memory as
        // the recorder's peak.
        let runs = (minutes * 60).div_ceil(102).max(1);
        cmd(
            &crate::release_bin("msas-sim").to_string_lossy(),
            &[
                "drive",
                "--runs",
                &runs.to_string(),
                "--force",
                "-o",
                &folder.to_string_lossy(),
            ],
        )?;
    }
    let truth: msas_sim::truth::Truth =
        serde_json::from_str(&std::fs::read_to_string(&truth_path)?)?;
    // Counted streaming: the xtask must stay small, or the recorder forked from it would
    // report the xtask's memory as its own peak.
    let mut frames = 0u64;
    let mut at_line_start = true;
    let mut reader = std::io::BufReader::new(std::fs::File::open(&capture)?);
    loop {
        let buf = std::io::BufRead::fill_buf(&mut reader)?;
        if buf.is_empty() {
            break;
        }
        for &b in buf {
            if at_line_start && b == b't' {
                frames += 1;
            }
            at_line_start = b == b'\r' || b == b'\n';
        }
        let n = buf.len();
        std::io::BufRead::consume(&mut reader, n);
    }
    Ok(Capture {
        name: "simulated drive",
        path: capture,
        seconds: truth.samples as f64 * truth.sample_period_ns as f64 / 1e9,
        frames,
    })
}

/// The test pattern of `minutes`: every value a known function of element and time.
fn pattern_capture(dir: &Path, minutes: u64) -> Result<Capture> {
    let capture = dir.join(format!("pattern-{minutes}min.txt"));
    let pattern = Pattern {
        seconds: minutes * 60,
        ..Pattern::default()
    };
    let mut frames = 0u64;
    let write = !capture.exists();
    if write {
        eprintln!("generating {} ...", capture.display());
    }
    let mut out = if write {
        Some(BufWriter::new(std::fs::File::create(&capture)?))
    } else {
        None
    };
    let mut result = Ok(());
    generate(&pattern, |line, tag| {
        if matches!(tag, Tag::Frame { .. }) {
            frames += 1;
        }
        if let (Some(out), true) = (out.as_mut(), result.is_ok()) {
            result = out
                .write_all(line.as_bytes())
                .and_then(|_| out.write_all(b"\r"));
        }
    });
    result?;
    if let Some(mut out) = out {
        out.flush()?;
    }
    Ok(Capture {
        name: "test pattern",
        path: capture,
        seconds: (minutes * 60) as f64,
        frames,
    })
}

pub fn record(args: &[&str]) -> Result<()> {
    let minutes: u64 = match args {
        [] => 25,
        ["--minutes", n] => n.parse().context("--minutes takes a whole number")?,
        other => bail!("bench record: unknown arguments {other:?}"),
    };
    let dir = root().join("target/bench");
    std::fs::create_dir_all(&dir)?;
    crate::build_release()?;
    let captures = [
        drive_capture(&dir, minutes)?,
        pattern_capture(&dir, minutes)?,
    ];
    let binary = root().join("target/release/msas-record");
    let mut rows = Vec::new();
    for c in &captures {
        let output = c.path.with_extension("mcap");
        let (mut best, mut peak) = (f64::INFINITY, 0);
        for run in 1..=5 {
            let started = Instant::now();
            let child = Command::new(&binary)
                .arg(&c.path)
                .arg("-o")
                .arg(&output)
                .args(["--quiet", "--force"])
                .spawn()?;
            let (ok, rss) = wait_with_peak_rss(child)?;
            if !ok {
                bail!("msas-record failed on {}", c.path.display());
            }
            let secs = started.elapsed().as_secs_f64();
            eprintln!(
                "{} run {run}: {secs:.2} s, peak memory {:.0} MB",
                c.name,
                rss as f64 / 1e6
            );
            best = best.min(secs);
            peak = peak.max(rss);
        }
        let bytes = std::fs::metadata(&c.path)?.len();
        let out_bytes = std::fs::metadata(&output)?.len();
        rows.push((c, best, peak, bytes, out_bytes));
    }
    println!(
        "{:<16} {:>8} {:>10} {:>9} {:>10} {:>9} {:>9} {:>9}",
        "capture", "minutes", "frames", "MB in", "best s", "x real", "M fr/s", "peak MB"
    );
    for (c, best, peak, bytes, out_bytes) in rows {
        println!(
            "{:<16} {:>8.1} {:>10} {:>9.1} {:>10.2} {:>9.0} {:>9.2} {:>9.0}   ({:.1} MB MCAP)",
            c.name,
            c.seconds / 60.0,
            c.frames,
            bytes as f64 / 1e6,
            best,
            c.seconds / best,
            c.frames as f64 / best / 1e6,
            peak as f64 / 1e6,
            out_bytes as f64 / 1e6
        );
    }
    Ok(())
}

/// `cargo xtask bench sim`: time of simulating the default drive (10 runs of 360 m) and the
/// default station stay (25 minutes) with the release binary.
pub fn sim() -> Result<()> {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".to_owned());
    cmd(&cargo, &["build", "--quiet", "--release", "-p", "msas-sim"])?;
    let binary = root().join("target/release/msas-sim");
    let dir = root().join("target/bench/sim");
    for scenario in ["drive", "station", "calibration"] {
        let mut best = f64::INFINITY;
        let mut peak = 0;
        for _ in 0..3 {
            let started = Instant::now();
            let child = Command::new(&binary)
                .args([scenario, "--force", "-o"])
                .arg(dir.join(scenario))
                .stderr(std::process::Stdio::null())
                .spawn()?;
            let (ok, rss) = wait_with_peak_rss(child)?;
            if !ok {
                bail!("msas-sim {scenario} failed");
            }
            best = best.min(started.elapsed().as_secs_f64());
            peak = peak.max(rss);
        }
        let bytes = std::fs::metadata(dir.join(scenario).join("capture.txt"))?.len();
        println!(
            "msas-sim {scenario:<12} {best:.2} s (best of 3), {:.0} MB capture, peak memory {:.0} MB",
            bytes as f64 / 1e6,
            peak as f64 / 1e6
        );
    }
    Ok(())
}

/// `cargo xtask bench calibrate`: calibrating all 22 sensors from a 5-minute calibration
/// recording (60 poses of 3 s still and 2 s turning) with the release binary.
pub fn calibrate() -> Result<()> {
    crate::build_release()?;
    let bin = crate::release_bin;
    let dir = root().join("target/bench/calibrate");
    let mcap = simulate_and_record(&["calibration", "--poses", "60"], &dir, "calibration.mcap")?;
    let mut best = f64::INFINITY;
    let mut peak = 0;
    for _ in 0..3 {
        let started = Instant::now();
        let child = Command::new(bin("msas-analyze"))
            .arg("calibrate")
            .arg(&mcap)
            .arg("--reference")
            .arg(dir.join("poses.csv"))
            .arg("-o")
            .arg(dir.join("calibration.json"))
            .args(["--quiet", "--force"])
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::null())
            .spawn()?;
        let (ok, rss) = wait_with_peak_rss(child)?;
        if !ok {
            bail!("msas-analyze calibrate failed");
        }
        best = best.min(started.elapsed().as_secs_f64());
        peak = peak.max(rss);
    }
    println!(
        "msas-analyze calibrate, 22 sensors, 5-minute session (60 poses): {best:.2} s (best of 3), peak memory {:.0} MB",
        peak as f64 / 1e6
    );
    Ok(())
}

/// `cargo xtask bench localize`: the whole benchmark (11 methods × 10 lengths × 2 families)
/// on the default 10-run drive, with the release binary.
/// `cargo xtask bench localize`: the benchmark on the default drive (10 runs × 360 m), and
/// on a 10 km route (2 runs, 25 m signatures, 20 positions a run), whose memory must stay
/// bounded by the window being matched, not by the route.
pub fn localize() -> Result<()> {
    crate::build_release()?;
    let dir = root().join("target/bench/localize");
    let mcap = simulate_and_record(&["drive"], &dir, "drive.mcap")?;
    let (best, peak) = time_localize(&dir, &mcap, &[], 3)?;
    println!(
        "msas-analyze localize, default drive (10 runs × 360 m, 11 methods × 10 lengths × 2 families, 0.1 m grid): {best:.2} s (best of 3), peak memory {:.0} MB",
        peak as f64 / 1e6
    );
    let (best, peak) = time_localize(&dir, &mcap, &["--causal"], 1)?;
    println!(
        "msas-analyze localize --causal, default drive (each position filters its own data): {best:.2} s, peak memory {:.0} MB",
        peak as f64 / 1e6
    );
    let long = root().join("target/bench/localize-10km");
    let mcap = if long.join("drive.mcap").exists() {
        long.join("drive.mcap")
    } else {
        simulate_and_record(
            &["drive", "--runs", "2", "--length-m", "10000"],
            &long,
            "drive.mcap",
        )?
    };
    let (best, peak) = time_localize(
        &long,
        &mcap,
        &["--lengths", "25", "--positions", "20", "--band", "5,25"],
        1,
    )?;
    println!(
        "msas-analyze localize, 10 km route (2 runs, 25 m, 20 positions, 11 methods × 2 families, 0.1 m grid): {best:.2} s, peak memory {:.0} MB",
        peak as f64 / 1e6
    );
    Ok(())
}

/// `cargo xtask bench export [--minutes N]`: a simulated drive of N minutes (60 by default,
/// thesis Table 2.1 noise) recorded, then exported to Parquet and to CSV with the release
/// binary: wall time, real-time factor and peak memory (which must not grow with the
/// recording).
pub fn export(args: &[&str]) -> Result<()> {
    let minutes: u64 = match args {
        [] => 60,
        ["--minutes", n] => n.parse().context("--minutes takes a whole number")?,
        other => bail!("bench export: unknown arguments {other:?}"),
    };
    crate::build_release()?;
    let dir = root().join("target/bench/export");
    std::fs::create_dir_all(&dir)?;
    let capture = drive_capture(&dir, minutes)?;
    let mcap = dir.join(format!("drive-{minutes}min.mcap"));
    if !mcap.exists() {
        eprintln!("recording {} ...", mcap.display());
        cmd(
            &crate::release_bin("msas-record").to_string_lossy(),
            &[
                &capture.path.to_string_lossy(),
                "-o",
                &mcap.to_string_lossy(),
                "--quiet",
            ],
        )?;
    }
    let mcap_mb = std::fs::metadata(&mcap)?.len() as f64 / 1e6;
    for format in ["parquet", "csv"] {
        let out = dir.join(format!("out-{format}"));
        let _ = std::fs::remove_dir_all(&out);
        let started = Instant::now();
        let child = Command::new(crate::release_bin("msas-analyze"))
            .args(["export", "--format", format, "--quiet", "-o"])
            .arg(&out)
            .arg(&mcap)
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::null())
            .spawn()?;
        let (ok, rss) = wait_with_peak_rss(child)?;
        if !ok {
            bail!(
                "msas-analyze export --format {format} failed on {}",
                mcap.display()
            );
        }
        let seconds = started.elapsed().as_secs_f64();
        println!(
            "msas-analyze export --format {format}, simulated drive {:.1} min ({mcap_mb:.0} MB MCAP): {seconds:.2} s, {:.0}x real time, {:.0} MB written, peak memory {:.0} MB",
            capture.seconds / 60.0,
            capture.seconds / seconds,
            folder_bytes(&out)? as f64 / 1e6,
            rss as f64 / 1e6
        );
    }
    Ok(())
}

/// `cargo xtask bench thesis`: the localization benchmark of the default drive as the thesis
/// ran it (calibrated, with the simulator's true calibration), on seeds 1-3 of the default
/// world and of the ideal one, beside the thesis's figures: the table of the README.
pub fn thesis() -> Result<()> {
    crate::build_release()?;
    let root_dir = root().join("target/bench/thesis");
    // (label, thesis figure, family, method, length, within m)
    // The thesis's mode is the exact one (the most frequent 0.1 m cell); `l1-mode`, which
    // groups sensors within 1 m, is ours and has no thesis figure.
    let rows: [(&str, &str, &str, &str, f64, f64); 10] = [
        (
            "PNI l1-single, 25 m, within 2.5 m",
            "just over 80 %",
            "pni",
            "l1-single",
            25.0,
            2.5,
        ),
        (
            "PNI l1-mode-exact (the thesis's mode), 25 m, within 2.5 m",
            "96 %",
            "pni",
            "l1-mode-exact",
            25.0,
            2.5,
        ),
        (
            "PNI l1-mode (ours: sensors within 1 m), 25 m, within 2.5 m",
            "",
            "pni",
            "l1-mode",
            25.0,
            2.5,
        ),
        (
            "PNI l1-mode-exact (the thesis's mode), 30 m, within 2.5 m",
            "≥ 98 %",
            "pni",
            "l1-mode-exact",
            30.0,
            2.5,
        ),
        (
            "PNI l1-mode (ours), 30 m, within 2.5 m",
            "",
            "pni",
            "l1-mode",
            30.0,
            2.5,
        ),
        (
            "KMX l1-single, 25 m, within 2.5 m",
            "below PNI",
            "kmx",
            "l1-single",
            25.0,
            2.5,
        ),
        (
            "KMX l1-mode (ours), 25 m, within 2.5 m",
            "",
            "kmx",
            "l1-mode",
            25.0,
            2.5,
        ),
        (
            "PNI l1-single, 25 m, within 15 m",
            "about 90 %",
            "pni",
            "l1-single",
            25.0,
            15.0,
        ),
        (
            "PNI best xcorr, 25 m, within 45 m",
            "about 50 %",
            "pni",
            "xcorr",
            25.0,
            45.0,
        ),
        (
            "PNI l1-joint, 25 m, within 2.5 m",
            "",
            "pni",
            "l1-joint",
            25.0,
            2.5,
        ),
    ];
    // Columns: the default world, the same drives matched causally, the ideal world.
    let mut figures = vec![[Vec::new(), Vec::new(), Vec::new()]; rows.len()];
    for world in ["default", "ideal"] {
        for seed in 1..=3u64 {
            let dir = root_dir.join(format!("{world}-seed{seed}"));
            let mut args = vec!["drive".to_owned(), "--seed".to_owned(), seed.to_string()];
            if world == "ideal" {
                args.push("--ideal".to_owned());
            }
            let args: Vec<&str> = args.iter().map(String::as_str).collect();
            let mcap = simulate_and_record(&args, &dir, "drive.mcap")?;
            let truth: msas_sim::truth::Truth =
                serde_json::from_str(&std::fs::read_to_string(dir.join("truth.json"))?)?;
            let sensors: serde_json::Map<String, serde_json::Value> = (truth.sensors.iter())
                .map(|(k, s)| (k.clone(), serde_json::json!({"A": s.a, "b": s.b})))
                .collect();
            let calibration = dir.join("calibration.json");
            std::fs::write(
                &calibration,
                serde_json::json!({ "sensors": sensors }).to_string(),
            )?;
            let (start, end) = crate::route_endpoints(&dir.join("truth.json"))?;
            let variants: &[(usize, bool)] = if world == "ideal" {
                &[(2, false)]
            } else {
                &[(0, false), (1, true)]
            };
            for &(column, causal) in variants {
                let out = dir.join(if causal { "results-causal" } else { "results" });
                let mut command = Command::new(crate::release_bin("msas-analyze"));
                command
                    .args(["localize", "--force"])
                    .arg(&mcap)
                    .args([
                        "--start",
                        &start,
                        "--end",
                        &end,
                        "--lengths",
                        "25,30",
                        "--quiet",
                    ])
                    .arg("--calibration")
                    .arg(&calibration)
                    .arg("-o")
                    .arg(&out)
                    .stdout(std::process::Stdio::null());
                if causal {
                    command.arg("--causal");
                }
                if !command.status()?.success() {
                    bail!("msas-analyze localize failed on {}", mcap.display());
                }
                let estimates = std::fs::read_to_string(out.join("estimates.csv"))?;
                for (i, value) in shares(&estimates, &rows).into_iter().enumerate() {
                    figures[i][column].push(value);
                }
            }
        }
    }
    // The calibration session: the largest norm error after a 42-pose reference fit.
    let mut residuals = [[Vec::new(), Vec::new()], [Vec::new(), Vec::new()]];
    for (w, world) in ["default", "ideal"].into_iter().enumerate() {
        for seed in 1..=3u64 {
            let dir = root_dir.join(format!("calibration-{world}-seed{seed}"));
            let mut args = vec![
                "calibration".to_owned(),
                "--seed".to_owned(),
                seed.to_string(),
            ];
            if world == "ideal" {
                args.push("--ideal".to_owned());
            }
            let args: Vec<&str> = args.iter().map(String::as_str).collect();
            let mcap = simulate_and_record(&args, &dir, "calibration.mcap")?;
            let out = dir.join("results/calibration.json");
            let status = Command::new(crate::release_bin("msas-analyze"))
                .arg("calibrate")
                .arg(&mcap)
                .arg("--reference")
                .arg(dir.join("poses.csv"))
                .arg("-o")
                .arg(&out)
                .args(["--quiet", "--force", "--keep-worse"])
                .stdout(std::process::Stdio::null())
                .status()?;
            if !status.success() {
                bail!("msas-analyze calibrate failed on {}", mcap.display());
            }
            let csv = std::fs::read_to_string(dir.join("results/calibration.csv"))?;
            for (f, family) in ["pni", "kmx"].into_iter().enumerate() {
                let worst = (csv.lines().skip(1))
                    .filter(|l| l.split(',').next().is_some_and(|k| k.ends_with(family)))
                    .filter_map(|l| l.split(',').nth(5)?.parse::<f64>().ok())
                    .fold(0.0, f64::max);
                residuals[f][w].push(worst);
            }
        }
    }
    println!(
        "| figure | thesis | default world (seeds 1, 2, 3) | default world, `--causal` | ideal world (seeds 1, 2, 3) |"
    );
    println!("|---|---|---|---|---|");
    let cell = |v: &[f64]| {
        let mean = v.iter().sum::<f64>() / v.len() as f64;
        let each: Vec<String> = v.iter().map(|x| format!("{:.1}", 100.0 * x)).collect();
        format!("**{:.1} %** ({})", 100.0 * mean, each.join(", "))
    };
    for (i, row) in rows.iter().enumerate() {
        println!(
            "| {} | {} | {} | {} | {} |",
            row.0,
            row.1,
            cell(&figures[i][0]),
            cell(&figures[i][1]),
            cell(&figures[i][2])
        );
    }
    let list = |v: &[f64]| {
        v.iter()
            .map(|x| format!("{x:.2}"))
            .collect::<Vec<_>>()
            .join(", ")
    };
    for (f, (label, thesis)) in [("PNI", "±1.8 µT"), ("KMX", "±2.9 µT")]
        .into_iter()
        .enumerate()
    {
        println!(
            "| calibration, 42 poses: largest {label} norm error after | {thesis} | {} µT | | {} µT |",
            list(&residuals[f][0]),
            list(&residuals[f][1])
        );
    }
    Ok(())
}

/// Per row of the thesis table (label, thesis, family, method, length, within m), the share
/// of the estimates in `estimates.csv` within the row's distance ("xcorr": the best of the
/// four cross-correlation methods).
fn shares(estimates: &str, rows: &[(&str, &str, &str, &str, f64, f64)]) -> Vec<f64> {
    // family,method,sensor,length_m,run,true_m,estimate_m,error_m,confidence
    let parsed: Vec<(&str, &str, f64, f64)> = estimates
        .lines()
        .skip(1)
        .filter_map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            Some((
                *f.first()?,
                *f.get(1)?,
                f.get(3)?.parse().ok()?,
                f.get(7)?.parse::<f64>().ok()?.abs(),
            ))
        })
        .collect();
    rows.iter()
        .map(|&(_, _, family, method, length, within_m)| {
            let share = |m: &str| {
                let errors: Vec<f64> = (parsed.iter())
                    .filter(|e| e.0 == family && e.1 == m && e.2 == length)
                    .map(|e| e.3)
                    .collect();
                errors.iter().filter(|&&e| e <= within_m).count() as f64
                    / errors.len().max(1) as f64
            };
            if method == "xcorr" {
                ["xcorr-sum", "xcorr-max", "xcorr-median", "xcorr-mode"]
                    .map(share)
                    .into_iter()
                    .fold(0.0, f64::max)
            } else {
                share(method)
            }
        })
        .collect()
}

/// The bytes of every file under `dir`.
pub(crate) fn folder_bytes(dir: &Path) -> Result<u64> {
    let mut total = 0;
    for entry in std::fs::read_dir(dir)? {
        let entry = entry?;
        let meta = entry.metadata()?;
        total += if meta.is_dir() {
            folder_bytes(&entry.path())?
        } else {
            meta.len()
        };
    }
    Ok(total)
}

/// Runs `msas-analyze localize` on `mcap` `times` times: the best wall time and the peak
/// memory.
fn time_localize(dir: &Path, mcap: &Path, extra: &[&str], times: usize) -> Result<(f64, u64)> {
    let (start, end) = crate::route_endpoints(&dir.join("truth.json"))?;
    let mut best = f64::INFINITY;
    let mut peak = 0;
    for _ in 0..times {
        let started = Instant::now();
        let child = Command::new(crate::release_bin("msas-analyze"))
            .args(["localize", "--force"])
            .arg(mcap)
            .args(["--start", &start, "--end", &end, "--quiet", "-o"])
            .arg(dir.join("results"))
            .args(extra)
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::null())
            .spawn()?;
        let (ok, rss) = wait_with_peak_rss(child)?;
        if !ok {
            bail!("msas-analyze localize failed on {}", mcap.display());
        }
        best = best.min(started.elapsed().as_secs_f64());
        peak = peak.max(rss);
    }
    Ok((best, peak))
}

/// Simulates a scenario (`msas-sim ARGS -o DIR`) and records its capture into `DIR/NAME`.
fn simulate_and_record(args: &[&str], dir: &Path, name: &str) -> Result<PathBuf> {
    let status = Command::new(crate::release_bin("msas-sim"))
        .args(args)
        .args(["--force", "-o"])
        .arg(dir)
        .stderr(std::process::Stdio::null())
        .status()?;
    if !status.success() {
        bail!("msas-sim {} failed", args.join(" "));
    }
    let mcap = dir.join(name);
    let status = Command::new(crate::release_bin("msas-record"))
        .arg(dir.join("capture.txt"))
        .arg("-o")
        .arg(&mcap)
        .args(["--quiet", "--force"])
        .status()?;
    if !status.success() {
        bail!("msas-record failed");
    }
    Ok(mcap)
}

/// `cargo xtask bench filter`: zero-phase filtering of 22 sensors × 3 axes × 25 minutes at
/// 200 Hz through the neighbouring-train filter chain, ours (release, two threads) and
/// scipy.signal.sosfiltfilt on the same data (needs `cargo xtask interop` run once).
pub fn filter() -> Result<()> {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".to_owned());
    let dir = root().join("target/bench/filter");
    cmd(
        &cargo,
        &[
            "run",
            "--quiet",
            "--release",
            "-p",
            "msas-analyze",
            "--example",
            "filter_bench",
            "--",
            &dir.to_string_lossy(),
        ],
    )?;
    let python = root().join("target/interop/venv/bin/python");
    if !python.exists() {
        bail!("run `cargo xtask interop` once to install scipy under target/interop");
    }
    cmd(
        &python.to_string_lossy(),
        &[
            &root().join("interop/filter_bench.py").to_string_lossy(),
            &dir.to_string_lossy(),
        ],
    )
}
