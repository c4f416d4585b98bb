//! Zero-phase filtering throughput: `cargo run --release --example filter_bench -- OUT_DIR`.
//!
//! Writes 66 signals of 25 minutes at 200 Hz (22 sensors × 3 axes, 19.8 M samples) and the
//! filter chain as raw little-endian f64 files, filters them on two threads, and prints the
//! time. `cargo xtask bench filter` runs it and then scipy's sosfiltfilt on the same files.

use std::io::Write;
use std::time::Instant;

use msas_analyze::filter::{neighbor_train_chain, sosfiltfilt};

fn main() -> std::io::Result<()> {
    let dir = std::path::PathBuf::from(
        std::env::args()
            .nth(1)
            .unwrap_or_else(|| "target/bench/filter".to_owned()),
    );
    std::fs::create_dir_all(&dir)?;
    let (fs, n, channels) = (200.0, 25 * 60 * 200, 66);
    let sos = neighbor_train_chain(fs, 16.7).unwrap_or_default();
    let signals: Vec<Vec<f64>> = (0..channels)
        .map(|c| {
            (0..n)
                .map(|i| {
                    let t = i as f64 / fs;
                    20.0 * (std::f64::consts::TAU * 16.7 * t + c as f64).sin()
                        + (std::f64::consts::TAU * 2.0 * t).sin()
                        + 0.01 * ((i * 7919 + c * 104_729) % 1000) as f64
                })
                .collect()
        })
        .collect();
    let mut raw = std::fs::File::create(dir.join("signals.f64"))?;
    for s in &signals {
        for v in s {
            raw.write_all(&v.to_le_bytes())?;
        }
    }
    let mut raw = std::fs::File::create(dir.join("sos.f64"))?;
    for s in &sos {
        for v in s {
            raw.write_all(&v.to_le_bytes())?;
        }
    }
    let started = Instant::now();
    let halves: Vec<&[Vec<f64>]> = signals.chunks(channels / 2).collect();
    let checks: Vec<f64> = std::thread::scope(|scope| {
        let handles: Vec<_> = halves
            .iter()
            .map(|part| {
                let sos = &sos;
                scope.spawn(move || {
                    part.iter()
                        .map(|s| sosfiltfilt(sos, s).map(|y| y[n / 2]).unwrap_or(f64::NAN))
                        .sum::<f64>()
                })
            })
            .collect();
        handles
            .into_iter()
            .map(|h| h.join().unwrap_or(f64::NAN))
            .collect()
    });
    let secs = started.elapsed().as_secs_f64();
    println!(
        "{} sections, {channels} signals × {n} samples: {secs:.2} s on 2 threads (check {:.6})",
        sos.len(),
        checks.iter().sum::<f64>()
    );
    Ok(())
}
