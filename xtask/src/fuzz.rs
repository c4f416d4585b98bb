//! `cargo xtask fuzz`: the fuzz targets of the recorder (`crates/msas-record/fuzz`: the stream
//! parser, the CAN decoder, any bytes read as a recording through `msas-mcap`) and of what
//! the tracker reads (`crates/msas-track/fuzz`: `map.json`, GeoJSON) for a bounded time
//! each, with `cargo fuzz` installed into `target/tools` on first use. CI runs all five; the
//! fuzz crates take the libraries without their applications (no command line, serial port
//! or Foxglove SDK to instrument).
//!
//! `cargo fuzz` wants a nightly compiler for its instrumentation flags; with
//! `RUSTC_BOOTSTRAP=1` the stable toolchain accepts them, and without a sanitizer no nightly
//! runtime is needed. New inputs go to `target/fuzz-corpus/`, so the committed seeds in
//! `fuzz/corpus/` stay as they are; a crash fails the task and leaves its input in
//! `CRATE/fuzz/artifacts/`.

use std::path::Path;
use std::process::Command;

use anyhow::{bail, Context as _, Result};

use crate::root;

/// The version of cargo-fuzz the project uses.
const CARGO_FUZZ_VERSION: &str = "0.13.2";
/// The targets: the crate whose `fuzz/` holds them, and their names.
pub const TARGETS: [(&str, &str); 5] = [
    ("msas-record", "stream"),
    ("msas-record", "can"),
    ("msas-record", "recording"),
    ("msas-track", "map"),
    ("msas-track", "geojson"),
];

fn cargo_fuzz(tools: &Path) -> Result<std::path::PathBuf> {
    let bin = tools.join("bin/cargo-fuzz");
    if bin.exists() {
        return Ok(bin);
    }
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".to_owned());
    crate::cmd(
        &cargo,
        &[
            "install",
            "cargo-fuzz",
            "--locked",
            "--version",
            CARGO_FUZZ_VERSION,
            "--root",
            &tools.to_string_lossy(),
        ],
    )?;
    Ok(bin)
}

/// Runs every target for `seconds`.
pub fn run(seconds: u64) -> Result<()> {
    let root = root();
    let bin = cargo_fuzz(&root.join("target/tools"))?;
    for (krate, target) in TARGETS {
        let crate_dir = root.join("crates").join(krate);
        let found = root.join("target/fuzz-corpus").join(target);
        std::fs::create_dir_all(&found)
            .with_context(|| format!("cannot create {}", found.display()))?;
        let seeds = crate_dir.join("fuzz/corpus").join(target);
        let time = format!("-max_total_time={seconds}");
        eprintln!("$ cargo fuzz run {target} ({seconds} s)");
        let status = Command::new(&bin)
            .current_dir(&crate_dir)
            .env("RUSTC_BOOTSTRAP", "1")
            .args([
                "fuzz",
                "run",
                "--sanitizer",
                "none",
                "--fuzz-dir",
                "fuzz",
                target,
            ])
            .arg(&found)
            .arg(&seeds)
            .args(["--", &time, "-print_final_stats=1"])
            .status()
            .with_context(|| format!("cannot run {}", bin.display()))?;
        if !status.success() {
            bail!("fuzz target {target} failed ({status}): see crates/{krate}/fuzz/artifacts/{target}");
        }
    }
    Ok(())
}
