//! `cargo xtask bench record`: converts a long test-pattern capture with the release binary
//! and reports wall time, throughput and peak memory of the recorder process.

use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

use anyhow::{bail, Context as _, Result};
use msas_wire::testing::{generate, Pattern, Tag};

use crate::{cmd, root};

/// Waits for a child and returns whether it succeeded and its peak resident memory, bytes.
#[allow(unsafe_code)]
fn wait_with_peak_rss(child: std::process::Child) -> Result<(bool, u64)> {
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

pub fn record(args: &[&str]) -> Result<()> {
    let minutes: u64 = match args {
        [] => 25,
        ["--minutes", n] => n.parse().context("--minutes takes a whole number")?,
        other => bail!("bench record: unknown arguments {other:?}"),
    };
    let dir = root().join("target/bench");
    std::fs::create_dir_all(&dir)?;
    let capture = dir.join(format!("pattern-{minutes}min.txt"));
    let output = dir.join(format!("pattern-{minutes}min.mcap"));
    let pattern = Pattern {
        seconds: minutes * 60,
        ..Pattern::default()
    };
    let mut frames = 0u64;
    if !capture.exists() {
        eprintln!("generating {} ...", capture.display());
        let mut out = BufWriter::new(std::fs::File::create(&capture)?);
        let mut result = Ok(());
        generate(&pattern, |line, tag| {
            if result.is_err() {
                return;
            }
            if matches!(tag, Tag::Frame { .. }) {
                frames += 1;
            }
            result = out
                .write_all(line.as_bytes())
                .and_then(|_| out.write_all(b"\r"));
        });
        result?;
        out.flush()?;
    } else {
        generate(&pattern, |_, tag| {
            if matches!(tag, Tag::Frame { .. }) {
                frames += 1;
            }
        });
    }
    let bytes = std::fs::metadata(&capture)?.len();
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".to_owned());
    cmd(
        &cargo,
        &["build", "--quiet", "--release", "-p", "msas-record"],
    )?;
    let binary = root().join("target/release/msas-record");
    let mut best = f64::INFINITY;
    let mut peak = 0;
    for run in 1..=5 {
        let started = Instant::now();
        let child = Command::new(&binary)
            .arg(&capture)
            .arg("-o")
            .arg(&output)
            .arg("--quiet")
            .spawn()?;
        let (ok, rss) = wait_with_peak_rss(child)?;
        if !ok {
            bail!("msas-record failed");
        }
        let secs = started.elapsed().as_secs_f64();
        eprintln!(
            "run {run}: {secs:.2} s, peak memory {:.0} MB",
            rss as f64 / 1e6
        );
        best = best.min(secs);
        peak = peak.max(rss);
    }
    let out_bytes = std::fs::metadata(&output)?.len();
    let simulated_s = (minutes * 60) as f64;
    println!(
        "capture:        {minutes} min, {frames} CAN frames, {:.1} MB",
        bytes as f64 / 1e6
    );
    println!(
        "conversion:     {best:.2} s (best of 5), {:.0}x real time",
        simulated_s / best
    );
    println!(
        "throughput:     {:.1} M frames/s, {:.0} MB/s",
        frames as f64 / best / 1e6,
        bytes as f64 / best / 1e6
    );
    println!(
        "peak memory:    {:.0} MB (largest of the runs)",
        peak as f64 / 1e6
    );
    println!("output:         {:.1} MB MCAP", out_bytes as f64 / 1e6);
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
                .args([scenario, "-o"])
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
            .arg("--quiet")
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

/// `cargo xtask bench localize`: the whole benchmark (10 methods × 10 lengths × 2 families)
/// on the default 10-run drive, with the release binary.
pub fn localize() -> Result<()> {
    crate::build_release()?;
    let bin = crate::release_bin;
    let dir = root().join("target/bench/localize");
    let mcap = simulate_and_record(&["drive"], &dir, "drive.mcap")?;
    let (start, end) = crate::route_endpoints(&dir.join("truth.json"))?;
    let mut best = f64::INFINITY;
    let mut peak = 0;
    for _ in 0..3 {
        let started = Instant::now();
        let child = Command::new(bin("msas-analyze"))
            .arg("localize")
            .arg(&mcap)
            .args(["--start", &start, "--end", &end, "--quiet", "-o"])
            .arg(dir.join("results"))
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::null())
            .spawn()?;
        let (ok, rss) = wait_with_peak_rss(child)?;
        if !ok {
            bail!("msas-analyze localize failed");
        }
        best = best.min(started.elapsed().as_secs_f64());
        peak = peak.max(rss);
    }
    println!(
        "msas-analyze localize, default drive (10 runs × 360 m, 10 methods × 10 lengths × 2 families): {best:.2} s (best of 3), peak memory {:.0} MB",
        peak as f64 / 1e6
    );
    Ok(())
}

/// Simulates a scenario (`msas-sim ARGS -o DIR`) and records its capture into `DIR/NAME`.
fn simulate_and_record(args: &[&str], dir: &Path, name: &str) -> Result<PathBuf> {
    let status = Command::new(crate::release_bin("msas-sim"))
        .args(args)
        .arg("-o")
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
        .arg("--quiet")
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
