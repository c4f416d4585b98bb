//! `cargo xtask interop`: checks our files with the official tools. A Python virtual
//! environment and a Node package folder are set up under `target/interop` from the pinned
//! lists in `interop/` (reused when the pins have not changed), then pytest runs `interop/`.

use std::path::Path;
use std::process::Command;

use anyhow::{bail, Context as _, Result};

use crate::{cmd, root};

fn up_to_date(stamp: &Path, pins: &str) -> bool {
    std::fs::read_to_string(stamp).is_ok_and(|s| s == pins)
}

/// The Debian packages the tests use, installed with apt-get when a command is missing (CI
/// and the development machines run as root): Chromium for the report tests, `ss`
/// (iproute2) for the live view's listening socket, osmium (osmium-tool) to write the
/// OpenStreetMap PBF files `network --osm` reads, a Java runtime (openjdk-17-jre-headless)
/// for Spark SQL running `sql/map.sql`.
fn ensure_packages() -> Result<()> {
    let missing: Vec<&str> = [
        ("chromium", "chromium"),
        ("ss", "iproute2"),
        ("osmium", "osmium-tool"),
        ("java", "openjdk-17-jre-headless"),
    ]
    .into_iter()
    .filter(|(command, _)| {
        !Command::new("sh")
            .args(["-c", &format!("command -v {command}")])
            .output()
            .is_ok_and(|o| o.status.success())
    })
    .map(|(_, package)| package)
    .collect();
    if missing.is_empty() {
        return Ok(());
    }
    cmd("apt-get", &["update", "-qq"])?;
    let mut args = vec!["install", "-y", "-qq"];
    args.extend(missing);
    cmd("apt-get", &args)
}

pub fn run() -> Result<()> {
    let root = root();
    ensure_packages()?;
    let work = root.join("target/interop");
    let venv = work.join("venv");
    let node = work.join("node");
    std::fs::create_dir_all(&node)?;

    let requirements = std::fs::read_to_string(root.join("interop/requirements.txt"))?;
    let python = venv.join("bin/python");
    if !up_to_date(&work.join("venv.stamp"), &requirements) || !python.exists() {
        cmd("python3", &["-m", "venv", &venv.to_string_lossy()])?;
        cmd(
            &python.to_string_lossy(),
            &[
                "-m",
                "pip",
                "install",
                "--quiet",
                "--disable-pip-version-check",
                "-r",
                &root.join("interop/requirements.txt").to_string_lossy(),
            ],
        )?;
        std::fs::write(work.join("venv.stamp"), &requirements)?;
    }

    let package = std::fs::read_to_string(root.join("interop/package.json"))?;
    for script in [
        "read_mcap.mjs",
        "export_foxglove_schemas.mjs",
        "foxglove_live_client.mjs",
    ] {
        std::fs::copy(root.join("interop").join(script), node.join(script))?;
    }
    if !up_to_date(&work.join("node.stamp"), &package) || !node.join("node_modules").exists() {
        std::fs::write(node.join("package.json"), &package)?;
        eprintln!("$ npm install (in {})", node.display());
        let status = Command::new("npm")
            .args(["install", "--no-audit", "--no-fund", "--silent"])
            .current_dir(&node)
            .status()
            .context("cannot run npm")?;
        if !status.success() {
            bail!("npm install failed ({status})");
        }
        std::fs::write(work.join("node.stamp"), &package)?;
    }

    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".to_owned());
    // Every target, as `cargo test --workspace --all-targets` builds them: the binaries of a
    // build of three packages alone have other features (no dev-dependency brings its own),
    // and after the test suite rebuilt about 50 crates (8 minutes of a cold CI run) for them.
    cmd(
        &cargo,
        &["build", "--quiet", "--workspace", "--all-targets"],
    )?;
    eprintln!("$ pytest interop");
    let status = Command::new(&python)
        .args(["-m", "pytest", "-q", "-p", "no:cacheprovider", "interop"])
        .current_dir(&root)
        .env("MSAS_ROOT", &root)
        .env("MSAS_RECORD", root.join("target/debug/msas-record"))
        .env("MSAS_SIM", root.join("target/debug/msas-sim"))
        .env("MSAS_ANALYZE", root.join("target/debug/msas-analyze"))
        .env("MSAS_NODE_DIR", &node)
        .status()
        .context("cannot run pytest")?;
    if !status.success() {
        bail!("interoperability tests failed ({status})");
    }
    Ok(())
}
