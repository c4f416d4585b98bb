//! Project tasks that are not `cargo build` or `cargo test`. Run `cargo xtask help`.

mod bench;
mod bench_place;
mod bench_placement;
mod bench_region;
mod bench_track;
mod cycles;
mod docs;
mod fuzz;
mod interop;
mod layout;
/// The tracking tests' oracle, shared with `crates/msas-analyze/tests/track.rs`.
#[path = "../../crates/msas-analyze/tests/score/mod.rs"]
mod score;

use std::path::{Path, PathBuf};
use std::process::{Command, ExitCode};

use anyhow::{bail, Context as _, Result};

const HELP: &str = "\
cargo xtask <task>

  ci                 everything CI runs: fmt --check, clippy -D warnings, the libraries
                     without their applications, no import circles, the tests, the
                     generated-file checks, the interoperability tests and 30 s of
                     each fuzz target
  cycles             fail on an import circle between the top-level modules of any crate
  codegen [--check]  write schemas/msas.dbc and foxglove/msas.layout.json from the default
                     array (--check: fail if stale)
  testdata [--check] write the committed test captures in testdata/ (--check: fail if stale)
  interop            interoperability tests against the official tools (Python mcap reader,
                     cantools, jsonschema, Foxglove's published schemas), in target/interop
  fuzz [SECONDS]     run the fuzz targets (the recorder's stream parser and CAN decoder;
                     the analyses' recording reader, map.json and GeoJSON) for SECONDS
                     each (default 30); installs cargo-fuzz into target/tools
  bench record [--minutes N]
                     time and peak memory of converting an N-minute capture (default 25)
  bench sim          time of simulating the default drive, station stay and calibration
  bench calibrate    time of calibrating 22 sensors from a 5-minute calibration recording
  bench localize     time of the localization benchmark on the default 10-run drive
  bench thesis       the localization benchmark of seeds 1-3 of the default and the
                     ideal world beside the thesis's figures (the README's table)
  bench export [--minutes N]
                     export of a simulated N-minute drive (60) to Parquet and CSV
  bench filter       zero-phase filtering of 66 × 25 min at 200 Hz, ours and scipy's
  bench track [--seeds 1,2,3] [--length-m 2500] [--survey-runs 2] [--speed-mps LOW,HIGH] [--dc-traction-a LOW,HIGH] [--only none|stop|reversal|traction]
                     [--cold-every-s 20]
                     the tracker on simulated railway networks: tunnel error with the stop and
                     the reversed leg, track after the switch, sigma's coverage, confident
                     errors, cold starts (from standstill too), another network's recording,
                     time per recorded hour
  bench region [--km 300] [--test-runs 20] [--seed 1] [--reuse] [--map-hours H]
                     the tracker at a real network's size: map time and memory, every test
                     run with GNSS, cold starts without GNSS (from standstill, at speed, at a
                     stop) held within 5 m after 500 m, the time per global search; with
                     --map-hours, a map of that many recorded hours instead
  bench placement [--seeds 2,3,4] [--lengths-m 2500,10000]
                     the survey runs' placement through the tunnel against the truth: the
                     error in each tunnel's middle against the σ the map is given
  bench place [--hours 100] [--sql-hours 10]
                     a fleet's map: recordings of a 10 km network placed as a dataset of
                     that many recorded hours, then map --placed on it and sql/map.sql in
                     DuckDB on its first --sql-hours: time, real-time factor, peak memory
  completions        shell completions (bash, zsh, fish) of the three binaries into
                     target/completions/
  man                man pages of the binaries and their subcommands into target/man/
  demo               simulate the three scenarios, record them (and the sample capture) and
                     print where the recordings are
";

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    match run(&args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("xtask: error: {e:#}");
            ExitCode::FAILURE
        }
    }
}

fn run(args: &[String]) -> Result<()> {
    let args: Vec<&str> = args.iter().map(String::as_str).collect();
    match args.as_slice() {
        ["ci"] => ci(),
        ["cycles"] => cycles::check(),
        ["codegen"] => codegen(false),
        ["codegen", "--check"] => codegen(true),
        ["testdata"] => testdata(false),
        ["testdata", "--check"] => testdata(true),
        ["interop"] => interop::run(),
        ["fuzz"] => fuzz::run(30),
        ["fuzz", seconds] => fuzz::run(
            seconds
                .parse()
                .with_context(|| format!("fuzz takes seconds, not {seconds:?}"))?,
        ),
        ["bench", "record", rest @ ..] => bench::record(rest),
        ["bench", "sim"] => bench::sim(),
        ["bench", "calibrate"] => bench::calibrate(),
        ["bench", "localize"] => bench::localize(),
        ["bench", "filter"] => bench::filter(),
        ["bench", "export", rest @ ..] => bench::export(rest),
        ["bench", "thesis"] => bench::thesis(),
        ["bench", "track", rest @ ..] => bench_track::track(rest),
        ["bench", "region", rest @ ..] => bench_region::region_bench(rest),
        ["bench", "placement", rest @ ..] => bench_placement::placement(rest),
        ["bench", "place", rest @ ..] => bench_place::place(rest),
        ["completions"] => docs::run_completions(),
        ["man"] => docs::run_man(),
        ["demo"] => demo(),
        [] | ["help"] | ["--help"] | ["-h"] => {
            print!("{HELP}");
            Ok(())
        }
        other => bail!("unknown task {other:?}\n{HELP}"),
    }
}

/// The workspace root.
pub fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .map(Path::to_path_buf)
        .unwrap_or_default()
}

/// Builds the release binaries of the simulator, the recorder and the analysis.
pub fn build_release() -> Result<()> {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".to_owned());
    cmd(
        &cargo,
        &[
            "build",
            "--quiet",
            "--release",
            "-p",
            "msas-sim",
            "-p",
            "msas-record",
            "-p",
            "msas-analyze",
        ],
    )
}

/// A release binary of the workspace.
pub fn release_bin(name: &str) -> PathBuf {
    root().join("target/release").join(name)
}

/// Runs a command in the workspace root, failing unless it succeeds.
pub fn cmd(program: &str, args: &[&str]) -> Result<()> {
    eprintln!("$ {program} {}", args.join(" "));
    let status = Command::new(program)
        .args(args)
        .current_dir(root())
        .status()
        .with_context(|| format!("cannot run {program}"))?;
    if !status.success() {
        bail!("{program} {} failed ({status})", args.join(" "));
    }
    Ok(())
}

fn ci() -> Result<()> {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".to_owned());
    let mut steps = Steps::default();
    steps.run("fmt", || cmd(&cargo, &["fmt", "--all", "--check"]))?;
    steps.run("clippy", || {
        cmd(
            &cargo,
            &[
                "clippy",
                "--workspace",
                "--all-targets",
                "--",
                "-D",
                "warnings",
            ],
        )
    })?;
    steps.run("libraries without their CLI", || {
        library_without_cli(&cargo)
    })?;
    steps.run("dependency cycles", cycles::check)?;
    steps.run("generated files", || codegen(true))?;
    steps.run("test data", || testdata(true))?;
    steps.run("tests", || {
        cmd(&cargo, &["test", "--workspace", "--all-targets"])
    })?;
    steps.run("doc tests", || {
        cmd(&cargo, &["test", "--workspace", "--doc"])
    })?;
    steps.run("interoperability", interop::run)?;
    steps.run("fuzzing", || fuzz::run(30))?;
    steps.print();
    Ok(())
}

/// The wall time of each CI step, printed at the end (and when a step fails) so that a
/// run that nears its time limit says where the time went.
#[derive(Default)]
struct Steps(Vec<(&'static str, f64)>);

impl Steps {
    fn run(&mut self, name: &'static str, step: impl FnOnce() -> Result<()>) -> Result<()> {
        let started = std::time::Instant::now();
        let result = step();
        self.0.push((name, started.elapsed().as_secs_f64()));
        if result.is_err() {
            self.print();
        }
        result
    }

    fn print(&self) {
        let total: f64 = self.0.iter().map(|s| s.1).sum();
        eprintln!("\nCI steps (wall time):");
        for (name, s) in &self.0 {
            eprintln!("  {name:<28} {:>6.0} s", s);
        }
        eprintln!("  {:<28} {:>6.0} s", "total", total);
    }
}

/// The application crates whose libraries build without their application feature, and
/// that feature's name.
const LIBRARIES: [(&str, &str); 3] = [
    ("msas-analyze", "cli"),
    ("msas-record", "app"),
    ("msas-sim", "cli"),
];

/// Crates that only an application may bring in: the command line, the terminal, the serial
/// port and the Foxglove SDK.
const APPLICATION_ONLY: [&str; 6] = [
    "clap",
    "indicatif",
    "serialport",
    "ctrlc",
    "foxglove",
    "msas-live",
];

/// Every library crate builds without its application feature, and then neither it nor
/// anything it depends on brings in [`APPLICATION_ONLY`], nor does it depend on anyhow
/// itself. The other library crates (msas-wire, msas-mcap, msas-dsp, ...) are checked the
/// same way with their default features.
fn library_without_cli(cargo: &str) -> Result<()> {
    let metadata = std::process::Command::new(cargo)
        .args(["metadata", "--format-version", "1", "--no-deps"])
        .current_dir(root())
        .output()
        .context("cargo metadata")?;
    let metadata: serde_json::Value =
        serde_json::from_slice(&metadata.stdout).context("cargo metadata's output")?;
    let members: Vec<String> = metadata["packages"]
        .as_array()
        .context("cargo metadata lists no packages")?
        .iter()
        .filter_map(|p| p["name"].as_str().map(str::to_owned))
        .filter(|name| name.starts_with("msas-") && name != "msas-live")
        .collect();
    for name in &members {
        let feature = LIBRARIES.iter().find(|(krate, _)| krate == name);
        let mut lib = vec!["-p", name.as_str()];
        if feature.is_some() {
            lib.push("--no-default-features");
        }
        cmd(cargo, &[&["check", "--lib"][..], &lib[..]].concat())?;
        let tree = |depth: &str| -> Result<String> {
            let args = [
                &["tree", "-e", "normal", "--prefix", "none", "--depth", depth][..],
                &lib[..],
            ]
            .concat();
            let out = std::process::Command::new(cargo)
                .args(args)
                .current_dir(root())
                .output()
                .context("cargo tree")?;
            if !out.status.success() {
                bail!(
                    "cargo tree failed: {}",
                    String::from_utf8_lossy(&out.stderr)
                );
            }
            Ok(String::from_utf8_lossy(&out.stdout).into_owned())
        };
        let uses = |text: &str, dep: &str| text.lines().any(|l| l.starts_with(&format!("{dep} v")));
        let without = match feature {
            Some((_, f)) => format!(" without its `{f}` feature"),
            None => String::new(),
        };
        let all = tree("1000")?;
        for dep in APPLICATION_ONLY {
            if uses(&all, dep) {
                bail!("{name}{without} still depends on {dep}");
            }
        }
        if uses(&tree("1")?, "anyhow") {
            bail!("{name}{without} still depends on anyhow");
        }
    }
    eprintln!(
        "the libraries ({}) build without clap, indicatif, the serial port, Ctrl-C, the Foxglove SDK and anyhow",
        members.join(", ")
    );
    Ok(())
}

fn write_or_check(path: &Path, content: &[u8], check: bool) -> Result<()> {
    let shown = path
        .strip_prefix(root())
        .unwrap_or(path)
        .display()
        .to_string();
    if check {
        let current = std::fs::read(path).with_context(|| format!("cannot read {shown}"))?;
        if current != content {
            bail!("{shown} is out of date: run `cargo xtask codegen` or `cargo xtask testdata`");
        }
        eprintln!("{shown} is up to date");
    } else {
        std::fs::write(path, content).with_context(|| format!("cannot write {shown}"))?;
        eprintln!("wrote {shown}");
    }
    Ok(())
}

fn codegen(check: bool) -> Result<()> {
    let array = msas_mcap::ArrayConfig::default();
    let dbc = msas_wire::dbc::generate(array.elements, array.imu_element, &array.scales);
    write_or_check(&root().join("schemas/msas.dbc"), dbc.as_bytes(), check)?;
    let layout = layout::layout(array.elements, array.imu_element);
    let text = serde_json::to_string_pretty(&layout)? + "\n";
    write_or_check(
        &root().join("foxglove/msas.layout.json"),
        text.as_bytes(),
        check,
    )
}

/// The committed test pattern: five seconds of sawtooth values from the default array, every
/// value of every field exercised (a fixture of the decoders, not a drive).
pub fn pattern_capture() -> Vec<u8> {
    msas_wire::testing::capture_bytes(&msas_wire::testing::Pattern::default())
}

fn testdata(check: bool) -> Result<()> {
    write_or_check(
        &root().join("testdata/pattern-capture.txt"),
        &pattern_capture(),
        check,
    )?;
    // The sample a newcomer opens first: a short simulated drive.
    let (scenario, options) = msas_sim::fixtures::sample();
    let scratch = root().join("target/testdata-sim/sample");
    let (written, _) = msas_sim::simulate_to_dir(&scenario, &options, &scratch)?;
    write_or_check(
        &root().join("testdata/sample-drive.txt"),
        &std::fs::read(&written.capture)?,
        check,
    )?;
    for (name, scenario, options) in msas_sim::fixtures::committed() {
        let target = root().join("testdata/sim").join(name);
        let scratch = root().join("target/testdata-sim").join(name);
        let (written, _) = msas_sim::simulate_to_dir(&scenario, &options, &scratch)?;
        std::fs::create_dir_all(&target)?;
        for file in [Some(written.capture), Some(written.truth), written.poses]
            .into_iter()
            .flatten()
        {
            let name = file.file_name().unwrap_or_default().to_owned();
            write_or_check(&target.join(name), &std::fs::read(&file)?, check)?;
        }
    }
    Ok(())
}

fn demo() -> Result<()> {
    let out_dir = root().join("target/demo");
    std::fs::create_dir_all(&out_dir)?;
    build_release()?;
    let bin = release_bin;
    let record = |capture: &Path, output: &Path| {
        cmd(
            &bin("msas-record").to_string_lossy(),
            &[
                &capture.to_string_lossy(),
                "-o",
                &output.to_string_lossy(),
                "--force",
            ],
        )
    };
    // The committed sample first: the recorder on its own.
    let sample = out_dir.join("sample-drive.mcap");
    record(&root().join("testdata/sample-drive.txt"), &sample)?;
    let mut results = vec![("sample capture", sample)];
    for (scenario, label) in [
        ("drive", "drive: 10 runs of a 360 m route"),
        ("station", "station: 25 min on a platform, 4 trains"),
        ("calibration", "calibration: 42 still poses"),
    ] {
        let dir = out_dir.join(scenario);
        cmd(
            &bin("msas-sim").to_string_lossy(),
            &[
                scenario,
                "--seed",
                "1",
                "--force",
                "-o",
                &dir.to_string_lossy(),
            ],
        )?;
        let mcap = dir.join(format!("{scenario}.mcap"));
        record(&dir.join("capture.txt"), &mcap)?;
        results.push((label, mcap));
    }
    // Calibrate the array from the simulated session.
    let cal_dir = out_dir.join("calibration");
    let calibration = cal_dir.join("results/calibration.json");
    cmd(
        &bin("msas-analyze").to_string_lossy(),
        &[
            "calibrate",
            "--force",
            &cal_dir.join("calibration.mcap").to_string_lossy(),
            "--reference",
            &cal_dir.join("poses.csv").to_string_lossy(),
            "-o",
            &calibration.to_string_lossy(),
        ],
    )?;
    // The localization benchmark on the simulated drive, start and end from its truth.
    let (start, end) = route_endpoints(&out_dir.join("drive/truth.json"))?;
    let localization = out_dir.join("drive/localization");
    cmd(
        &bin("msas-analyze").to_string_lossy(),
        &[
            "localize",
            "--force",
            &out_dir.join("drive/drive.mcap").to_string_lossy(),
            "--calibration",
            &calibration.to_string_lossy(),
            "--start",
            &start,
            "--end",
            &end,
            "--export",
            "parquet",
            "-o",
            &localization.to_string_lossy(),
        ],
    )?;
    // A drive with trains passing on the neighbouring track: the benchmark with and without
    // the disturbed sensors.
    let passing_dir = out_dir.join("drive-passing");
    cmd(
        &bin("msas-sim").to_string_lossy(),
        &[
            "drive",
            "--passing-trains",
            "9",
            "--seed",
            "3",
            "--force",
            "-o",
            &passing_dir.to_string_lossy(),
        ],
    )?;
    let passing = passing_dir.join("drive-passing.mcap");
    record(&passing_dir.join("capture.txt"), &passing)?;
    results.push(("drive: 10 runs, 9 trains passing", passing.clone()));
    let (start, end) = route_endpoints(&passing_dir.join("truth.json"))?;
    let excluded = passing_dir.join("localization");
    cmd(
        &bin("msas-analyze").to_string_lossy(),
        &[
            "localize",
            "--force",
            &passing.to_string_lossy(),
            "--start",
            &start,
            "--end",
            &end,
            "--exclude-disturbed",
            "-o",
            &excluded.to_string_lossy(),
        ],
    )?;
    // The neighbouring-train analysis of the station stay.
    let neighbor = out_dir.join("station/neighbor-train");
    cmd(
        &bin("msas-analyze").to_string_lossy(),
        &[
            "neighbor-train",
            &out_dir.join("station/station.mcap").to_string_lossy(),
            "--calibration",
            &calibration.to_string_lossy(),
            "--export",
            "parquet",
            "-o",
            &neighbor.to_string_lossy(),
        ],
    )?;
    // Every simulated recording (the array the calibration is of) as one Parquet dataset,
    // for pandas, MATLAB or DuckDB.
    let dataset = out_dir.join("dataset");
    let mut export_args = vec![
        "export".to_owned(),
        "--force".to_owned(),
        "--calibration".to_owned(),
        calibration.to_string_lossy().into_owned(),
        "-o".to_owned(),
        dataset.to_string_lossy().into_owned(),
    ];
    export_args.extend(
        results
            .iter()
            .skip(1)
            .map(|(_, p)| p.to_string_lossy().into_owned()),
    );
    let export_refs: Vec<&str> = export_args.iter().map(String::as_str).collect();
    cmd(&bin("msas-analyze").to_string_lossy(), &export_refs)?;
    println!("\nThe demo's recordings (open them in Foxglove: File > Open local file):");
    for (label, path) in &results {
        println!("  {label:<42} {}", path.display());
    }
    println!(
        "Ground truth beside each: truth.json; the calibration's reference readings: {}",
        out_dir.join("calibration/poses.csv").display()
    );
    println!(
        "Calibration of the 22 magnetometers: {} (with calibration-report.html, .csv and .svg plots beside it)",
        calibration.display()
    );
    println!(
        "Localization benchmark of the drive: {} (report.html to open in a browser, localization.json, CSV, SVG plots)",
        localization.display()
    );
    println!(
        "The same with trains passing, disturbed sensors left out: {}",
        excluded.display()
    );
    println!(
        "Every recording as Parquet tables (magnetic, imu, gnss_fix, …; one folder per recording): {}",
        dataset.display()
    );
    println!(
        "Neighbouring trains at the station: {} (report.html, neighbor-train.json, CSV, SVG plots)",
        neighbor.display()
    );
    demo_network(&out_dir)
}

/// The demo's last part: the railway network, its map from the survey runs, and the first
/// test run tracked through the tunnel (and its switch) with GNSS where there is some.
fn demo_network(out_dir: &Path) -> Result<()> {
    let dir = out_dir.join("network");
    let bin = |name: &str| release_bin(name).to_string_lossy().into_owned();
    cmd(
        &bin("msas-sim"),
        &["network", "--force", "-o", &dir.to_string_lossy()],
    )?;
    let info: msas_sim::network::NetworkInfo =
        serde_json::from_str(&std::fs::read_to_string(dir.join("network.json"))?)?;
    let mut surveys = Vec::new();
    let mut tests = Vec::new();
    for run in &info.runs {
        let folder = dir.join(&run.name);
        let mcap = folder.join(format!("{}.mcap", run.name));
        cmd(
            &bin("msas-record"),
            &[
                &folder.join("capture.txt").to_string_lossy(),
                "-o",
                &mcap.to_string_lossy(),
                "--quiet",
                "--force",
            ],
        )?;
        let path = mcap.to_string_lossy().into_owned();
        if run.kind == "survey" {
            surveys.push(path);
        } else {
            tests.push(path);
        }
    }
    let map = dir.join("map").to_string_lossy().into_owned();
    let tracks = dir.join("tracks.geojson").to_string_lossy().into_owned();
    let mut args: Vec<&str> = vec!["map", "--force"];
    args.extend(surveys.iter().map(String::as_str));
    args.extend(["--tracks", &tracks, "-o", &map]);
    cmd(&bin("msas-analyze"), &args)?;
    let Some(test) = tests.first() else {
        return Ok(());
    };
    let tracked = dir.join("track").to_string_lossy().into_owned();
    cmd(
        &bin("msas-analyze"),
        &["track", "--force", test, "--map", &map, "-o", &tracked],
    )?;
    println!(
        "The railway network: {} (tracks.geojson, survey and test runs); its map: {map}",
        dir.display()
    );
    println!(
        "The first test run tracked through the tunnel: {tracked} (track.csv, track.json, SVG plots); \
         open {test} and {tracked}/track.mcap together in Foxglove to see /msas/localization beside /gnss/fix"
    );
    Ok(())
}

/// `LAT,LON` of the start and end of a simulated drive's first path.
pub fn route_endpoints(truth: &Path) -> Result<(String, String)> {
    let text = std::fs::read_to_string(truth)
        .with_context(|| format!("cannot read {}", truth.display()))?;
    let truth: msas_sim::truth::Truth = serde_json::from_str(&text)
        .with_context(|| format!("{} is not a truth file", truth.display()))?;
    let drive = truth.drive.context("the truth file is not a drive's")?;
    let path = drive.paths.first().context("the drive has no path")?;
    Ok((
        format!("{},{}", path.start.lat, path.start.lon),
        format!("{},{}", path.end.lat, path.end.lon),
    ))
}
