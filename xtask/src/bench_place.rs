//! `cargo xtask bench place [--hours 100] [--sql-hours 10]`: a fleet's map by the routes of
//! CONTRACT §11. A
//! simulated 10 km network (two survey runs per route and two test runs, every effect of
//! the network scenario) is recorded once; its recordings are placed as a fleet of as many
//! recordings as make `--hours` recorded hours (each recording placed again under another
//! name: the work per hour is that of distinct drives), then the map is built from that
//! dataset by `map --placed`, and from its first `--sql-hours` by `sql/map.sql` in DuckDB
//! (then `map --cells`): wall time, real-time factor (per core for `place`) and peak memory
//! of each.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

use anyhow::{bail, Context as _, Result};

use crate::bench::{folder_bytes, wait_with_peak_rss};
use crate::bench_track::os;
use crate::root;

/// Runs `program` (a path) quietly; its wall time, s, and peak resident memory, bytes.
fn timed(program: &Path, args: &[&std::ffi::OsStr]) -> Result<(f64, u64)> {
    let started = Instant::now();
    let child = Command::new(program)
        .args(args)
        .stdout(Stdio::null())
        .stderr(Stdio::inherit())
        .spawn()
        .with_context(|| format!("cannot run {}", program.display()))?;
    let (ok, rss) = wait_with_peak_rss(child)?;
    if !ok {
        bail!("{} failed", program.display());
    }
    Ok((started.elapsed().as_secs_f64(), rss))
}

pub fn place(args: &[&str]) -> Result<()> {
    let (mut hours, mut sql_hours) = (100.0f64, 10.0f64);
    let mut it = args.iter();
    while let Some(&flag) = it.next() {
        let mut value = |name: &str| -> Result<f64> {
            it.next()
                .with_context(|| format!("{name} needs a value"))?
                .parse()
                .with_context(|| name.to_owned())
        };
        match flag {
            "--hours" => hours = value("--hours")?,
            "--sql-hours" => sql_hours = value("--sql-hours")?,
            other => bail!("unknown option {other:?} (--hours H, --sql-hours H)"),
        }
    }
    crate::build_release()?;
    let python = root().join("target/interop/venv/bin/python");
    if !python.exists() {
        bail!("run `cargo xtask interop` once to install DuckDB under target/interop");
    }
    let dir = root().join("target/bench/place");
    let sim = dir.join("sim");
    if !sim.join("network.json").exists() {
        eprintln!("simulating a 10 km network into {} ...", sim.display());
        if sim.exists() {
            std::fs::remove_dir_all(&sim)?;
        }
        timed(
            &crate::release_bin("msas-sim"),
            &[
                os("--seed"),
                os("4"),
                os("-o"),
                sim.as_os_str(),
                os("network"),
                os("--length-m"),
                os("10000"),
                os("--survey-runs"),
                os("2"),
                os("--test-runs"),
                os("2"),
                os("--quiet"),
            ],
        )?;
    }
    let info: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(sim.join("network.json"))?)?;
    let names: Vec<String> = (info["runs"]
        .as_array()
        .context("network.json: runs")?
        .iter())
    .filter_map(|r| r["name"].as_str().map(str::to_owned))
    .collect();
    let mcaps: Vec<PathBuf> = names.iter().map(|n| sim.join(n).join("rec.mcap")).collect();
    let missing: Vec<&PathBuf> = mcaps.iter().filter(|m| !m.exists()).collect();
    if !missing.is_empty() {
        eprintln!("recording {} runs ...", missing.len());
    }
    let next = AtomicUsize::new(0);
    let record = || -> Result<()> {
        loop {
            let Some(mcap) = missing.get(next.fetch_add(1, Ordering::SeqCst)) else {
                return Ok(());
            };
            let capture = mcap.with_file_name("capture.txt");
            timed(
                &crate::release_bin("msas-record"),
                &[
                    capture.as_os_str(),
                    os("-o"),
                    mcap.as_os_str(),
                    os("--quiet"),
                ],
            )?;
        }
    };
    std::thread::scope(|scope| -> Result<()> {
        let other = scope.spawn(record);
        let mine = record();
        other
            .join()
            .map_err(|_| anyhow::anyhow!("a recorder thread panicked"))??;
        mine
    })?;
    let spans: Vec<f64> = mcaps
        .iter()
        .map(|m| -> Result<f64> {
            let (a, b) = msas_mcap::Recording::open(m)?
                .time_span_ns()
                .context("an empty recording")?;
            Ok((b - a) as f64 * 1e-9)
        })
        .collect::<Result<_>>()?;
    let distinct_s: f64 = spans.iter().sum();
    // The fleet: the recordings again and again under names of their own.
    let fleet = dir.join("fleet");
    if fleet.exists() {
        std::fs::remove_dir_all(&fleet)?;
    }
    std::fs::create_dir_all(&fleet)?;
    let mut fleet_mcaps = Vec::new();
    let mut recorded_s = 0.0;
    'fill: for copy in 0.. {
        for ((name, mcap), span) in names.iter().zip(&mcaps).zip(&spans) {
            if recorded_s >= hours * 3600.0 {
                break 'fill;
            }
            let link = fleet.join(format!("c{copy:03}-{name}.mcap"));
            std::os::unix::fs::symlink(mcap, &link)?;
            fleet_mcaps.push(link);
            recorded_s += span;
        }
    }
    let tracks = sim.join("tracks.geojson");
    let analyze = crate::release_bin("msas-analyze");
    let dataset = dir.join("dataset");
    for old in [&dataset, &dir.join("map-sql"), &dir.join("map-placed")] {
        if old.exists() {
            std::fs::remove_dir_all(old)?;
        }
    }
    eprintln!(
        "placing {} recordings ({:.1} h; {:.2} h of distinct drives) ...",
        fleet_mcaps.len(),
        recorded_s / 3600.0,
        distinct_s / 3600.0
    );
    let mut place_args: Vec<&std::ffi::OsStr> = vec![os("place")];
    place_args.extend(fleet_mcaps.iter().map(|p| p.as_os_str()));
    place_args.extend([
        os("--tracks"),
        tracks.as_os_str(),
        os("-o"),
        dataset.as_os_str(),
        os("--quiet"),
    ]);
    let (place_s, place_rss) = timed(&analyze, &place_args)?;
    let dataset_bytes = folder_bytes(&dataset)?;
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    eprintln!(
        "place: {place_s:.1} s, {:.0}x real time ({:.0}x per core), {:.2} GB peak; dataset {:.1} GB",
        recorded_s / place_s,
        recorded_s / place_s / cores as f64,
        place_rss as f64 / 1e9,
        dataset_bytes as f64 / 1e9
    );
    // The SQL on the first recordings of the dataset that make `--sql-hours`: DuckDB spills
    // what exceeds 80 % of the memory to disk, and 100 hours' stages outgrow a 70 GB disk.
    let subset = dir.join("dataset-sql");
    if subset.exists() {
        std::fs::remove_dir_all(&subset)?;
    }
    let mut sql_recorded_s = 0.0;
    for (link, span) in fleet_mcaps.iter().zip(spans.iter().cycle()) {
        if sql_recorded_s >= sql_hours * 3600.0 {
            break;
        }
        let name = link
            .file_stem()
            .context("a fleet recording without a name")?
            .to_string_lossy()
            .into_owned();
        for table in ["placed", "runs"] {
            let partition = format!("recording={name}");
            std::fs::create_dir_all(subset.join(table))?;
            std::os::unix::fs::symlink(
                dataset.join(table).join(&partition),
                subset.join(table).join(&partition),
            )?;
        }
        sql_recorded_s += span;
    }
    eprintln!(
        "running sql/map.sql in DuckDB on {:.1} h of the dataset ...",
        sql_recorded_s / 3600.0
    );
    let cells = dir.join("cells.parquet");
    if cells.exists() {
        std::fs::remove_file(&cells)?;
    }
    let script = root().join("interop/map_sql.py");
    let (sql_s, sql_rss) = timed(
        &python,
        &[
            script.as_os_str(),
            os("duckdb"),
            subset.as_os_str(),
            cells.as_os_str(),
        ],
    )?;
    eprintln!(
        "sql/map.sql in DuckDB: {sql_s:.1} s, {:.0}x real time, {:.2} GB peak",
        sql_recorded_s / sql_s,
        sql_rss as f64 / 1e9
    );
    let map_sql = dir.join("map-sql");
    let (cells_s, _) = timed(
        &analyze,
        &[
            os("map"),
            os("--cells"),
            cells.as_os_str(),
            os("--tracks"),
            tracks.as_os_str(),
            os("-o"),
            map_sql.as_os_str(),
            os("--quiet"),
        ],
    )?;
    eprintln!("map --placed ...");
    let map_placed = dir.join("map-placed");
    let (placed_s, placed_rss) = timed(
        &analyze,
        &[
            os("map"),
            os("--placed"),
            dataset.as_os_str(),
            os("--tracks"),
            tracks.as_os_str(),
            os("-o"),
            map_placed.as_os_str(),
            os("--quiet"),
        ],
    )?;
    let gb = |b: u64| b as f64 / 1e9;
    println!(
        "fleet: {} recordings, {:.1} recorded hours ({:.2} h of distinct drives on the 10 km network, seed 4); dataset {:.1} GB; {cores} cores",
        fleet_mcaps.len(),
        recorded_s / 3600.0,
        distinct_s / 3600.0,
        gb(dataset_bytes)
    );
    println!("step                       wall       x real time    peak RSS");
    println!(
        "place                  {place_s:>8.1} s   {:>6.0}x ({:.0}x per core) {:>7.2} GB",
        recorded_s / place_s,
        recorded_s / place_s / cores as f64,
        gb(place_rss)
    );
    println!(
        "sql/map.sql in DuckDB  {sql_s:>8.1} s   {:>6.0}x              {:>7.2} GB  (on {:.1} h)",
        sql_recorded_s / sql_s,
        gb(sql_rss),
        sql_recorded_s / 3600.0
    );
    println!("map --cells            {cells_s:>8.1} s");
    println!(
        "map --placed           {placed_s:>8.1} s   {:>6.0}x              {:>7.2} GB",
        recorded_s / placed_s,
        gb(placed_rss)
    );
    let summary = serde_json::json!({
        "recordings": fleet_mcaps.len(),
        "recorded_h": recorded_s / 3600.0,
        "distinct_h": distinct_s / 3600.0,
        "dataset_gb": gb(dataset_bytes),
        "cores": cores,
        "place_s": place_s, "place_rss_gb": gb(place_rss),
        "sql_duckdb_s": sql_s, "sql_duckdb_rss_gb": gb(sql_rss),
        "sql_duckdb_recorded_h": sql_recorded_s / 3600.0,
        "map_cells_s": cells_s,
        "map_placed_s": placed_s, "map_placed_rss_gb": gb(placed_rss),
    });
    std::fs::write(
        dir.join("summary.json"),
        serde_json::to_string_pretty(&summary)? + "\n",
    )?;
    Ok(())
}
