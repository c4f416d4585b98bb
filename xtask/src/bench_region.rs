//! `cargo xtask bench region`: the tracker at a real network's size (issue targets): a
//! region of `msas-sim region --km 300` (314 km of track, 227 switches on seed 1), the map
//! of its survey runs, every test run tracked with GNSS, and cold starts without GNSS over
//! the test runs (from standstill at each run's start, at speed in its middle and standing
//! at its first stop), each scored after 500 m of travel; the time per global search, the
//! time per recorded hour and the peak memory of `map` and `track`.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

use anyhow::{bail, Context as _, Result};
use msas_analyze::network::map::Map;
use msas_analyze::network::output::read_rows;
use msas_sim::region::RegionInfo;
use msas_sim::truth::Truth;

use crate::bench::wait_with_peak_rss;
use crate::bench_track::{build_stamp, os, row_errors, track_args, truth_rows, Honesty};
use crate::root;
use crate::score::{convergence_m, error_m, pairs, score_run, TruthRow};

/// What the benchmark is asked: `--km K` (300), `--test-runs N` (20), `--seed S` (1), and
/// `--reuse`: the region and its recordings of an earlier build, if there are, kept though
/// the simulator or the recorder was rebuilt since (both link the tracker's crate, which
/// changes neither's output: a tracker's change need not simulate the region again).
struct RegionArgs {
    km: f64,
    test_runs: u32,
    seed: u64,
    reuse: bool,
    /// `--map-hours H`: also a map of a fleet's H recorded hours, the survey runs each given
    /// again under other names until they make H hours, and then nothing else.
    map_hours: Option<f64>,
}

impl RegionArgs {
    fn parse(args: &[&str]) -> Result<Self> {
        let mut out = RegionArgs {
            km: 300.0,
            test_runs: 20,
            seed: 1,
            reuse: false,
            map_hours: None,
        };
        let mut it = args.iter();
        while let Some(&flag) = it.next() {
            let mut value = || {
                it.next()
                    .copied()
                    .with_context(|| format!("{flag} needs a value"))
            };
            match flag {
                "--km" => out.km = value()?.parse().context("--km")?,
                "--test-runs" => out.test_runs = value()?.parse().context("--test-runs")?,
                "--seed" => out.seed = value()?.parse().context("--seed")?,
                "--reuse" => out.reuse = true,
                "--map-hours" => out.map_hours = Some(value()?.parse().context("--map-hours")?),
                other => bail!(
                    "unknown option {other:?} (--km K, --test-runs N, --seed S, --reuse, --map-hours H)"
                ),
            }
        }
        Ok(out)
    }
}

/// Runs a release binary, quietly; its wall time, s, and peak resident memory, bytes.
fn run(program: &str, args: &[&std::ffi::OsStr]) -> Result<(f64, u64)> {
    let started = Instant::now();
    let child = Command::new(crate::release_bin(program))
        .args(args)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .with_context(|| format!("cannot run {program}"))?;
    let (ok, rss) = wait_with_peak_rss(child)?;
    if !ok {
        bail!("{program} {args:?} failed");
    }
    Ok((started.elapsed().as_secs_f64(), rss))
}

/// The region simulated and every run recorded (once per build and arguments): its
/// description and each run's recording.
fn region(dir: &Path, args: &RegionArgs) -> Result<(RegionInfo, Vec<PathBuf>)> {
    let sim = dir.join("sim");
    let stamp = build_stamp(format!(
        "seed {} km {} tests {}\n",
        args.seed, args.km, args.test_runs
    ))?;
    let stamp_path = dir.join("sim-stamp.txt");
    let current = std::fs::read_to_string(&stamp_path).is_ok_and(|s| s == stamp || args.reuse);
    if !current || !sim.join("region.json").exists() {
        if sim.exists() {
            std::fs::remove_dir_all(&sim)?;
        }
        eprintln!("simulating the region into {} ...", sim.display());
        let (km, tests, seed) = (
            args.km.to_string(),
            args.test_runs.to_string(),
            args.seed.to_string(),
        );
        run(
            "msas-sim",
            &[
                os("--seed"),
                os(&seed),
                os("--force"),
                os("-o"),
                sim.as_os_str(),
                os("region"),
                os("--km"),
                os(&km),
                os("--test-runs"),
                os(&tests),
            ],
        )?;
    }
    let info: RegionInfo =
        serde_json::from_str(&std::fs::read_to_string(sim.join("region.json"))?)?;
    let mcaps: Vec<PathBuf> = (info.runs.iter())
        .map(|r| sim.join(&r.name).join("rec.mcap"))
        .collect();
    // Two recorders at a time: the machine's two cores.
    let missing: Vec<&PathBuf> = mcaps.iter().filter(|m| !m.exists()).collect();
    if !missing.is_empty() {
        eprintln!("recording {} runs ...", missing.len());
    }
    let next = AtomicUsize::new(0);
    let record = || -> Result<()> {
        loop {
            let i = next.fetch_add(1, Ordering::SeqCst);
            let Some(mcap) = missing.get(i) else {
                return Ok(());
            };
            let capture = mcap.with_file_name("capture.txt");
            run(
                "msas-record",
                &[
                    capture.as_os_str(),
                    os("-o"),
                    mcap.as_os_str(),
                    os("--quiet"),
                ],
            )?;
        }
    };
    std::thread::scope(|scope| {
        let other = scope.spawn(record);
        let mine = record();
        match other.join() {
            Ok(theirs) => mine.and(theirs),
            Err(panic) => std::panic::resume_unwind(panic),
        }
    })?;
    std::fs::write(&stamp_path, stamp)?;
    Ok((info, mcaps))
}

/// A cold start: where in a test run's truth it begins, and whether the train stands there.
struct ColdStart {
    kind: &'static str,
    first: usize,
}

/// The cold starts of a run: at its first row (standing), at the first row past half its
/// distance where it moves at 5 m/s or more, and at the first row of its first stop.
fn cold_starts(rows: &[TruthRow]) -> Vec<ColdStart> {
    let speed = |k: usize| {
        let j = (k + 10).min(rows.len() - 1);
        (rows[j].travelled_m - rows[k].travelled_m)
            / (rows[j].unix_time_s - rows[k].unix_time_s).max(0.1)
    };
    let mut out = vec![ColdStart {
        kind: "start",
        first: 0,
    }];
    let total = rows.last().map_or(0.0, |r| r.travelled_m);
    if let Some(k) =
        (0..rows.len()).find(|&k| rows[k].travelled_m >= 0.5 * total && speed(k) >= 5.0)
    {
        out.push(ColdStart {
            kind: "speed",
            first: k,
        });
    }
    // The first stop after the train has moved 100 m: standing for the next second.
    if let Some(k) = (0..rows.len()).find(|&k| rows[k].travelled_m > 100.0 && speed(k) < 0.05) {
        out.push(ColdStart {
            kind: "stop",
            first: k,
        });
    }
    out
}

/// `msas-analyze map RECORDINGS --tracks TRACKS -o MAPDIR`: its wall time, s, and peak
/// memory, bytes.
fn map(recordings: &[&Path], tracks: &Path, map_dir: &Path) -> Result<(f64, u64)> {
    let mut margs: Vec<&std::ffi::OsStr> = vec![os("map")];
    margs.extend(recordings.iter().map(|p| p.as_os_str()));
    margs.extend([
        os("--tracks"),
        tracks.as_os_str(),
        os("-o"),
        map_dir.as_os_str(),
        os("--quiet"),
        os("--force"),
    ]);
    run("msas-analyze", &margs)
}

/// A map of `hours` recorded hours: the survey runs (`survey_s` of them) linked again and
/// again under other names into `DIR/fleet`, mapped with every core; its time and peak.
fn fleet_map(
    dir: &Path,
    surveys: &[&PathBuf],
    survey_s: f64,
    tracks: &Path,
    hours: f64,
) -> Result<()> {
    let copies = ((hours * 3600.0) / survey_s.max(1.0)).ceil().max(1.0) as usize;
    let fleet = dir.join("fleet");
    if fleet.exists() {
        std::fs::remove_dir_all(&fleet)?;
    }
    std::fs::create_dir_all(&fleet)?;
    let mut linked = Vec::new();
    for copy in 1..=copies {
        for survey in surveys {
            let run = survey
                .parent()
                .and_then(|p| p.file_name())
                .context("a survey run's folder")?
                .to_string_lossy();
            let link = fleet.join(format!("{run}-{copy:03}.mcap"));
            std::os::unix::fs::symlink(survey, &link)?;
            linked.push(link);
        }
    }
    eprintln!("mapping a fleet of {} recordings ...", linked.len());
    let linked: Vec<&Path> = linked.iter().map(PathBuf::as_path).collect();
    let (map_s, map_rss) = map(&linked, tracks, &dir.join("map-fleet"))?;
    let recorded_s = survey_s * copies as f64;
    println!(
        "map of a fleet: {} recordings, {:.1} h recorded, in {map_s:.0} s ({:.0}x real time), peak {:.2} GB",
        linked.len(),
        recorded_s / 3600.0,
        recorded_s / map_s.max(1e-9),
        map_rss as f64 / 1e9
    );
    Ok(())
}

/// `cargo xtask bench region [--km K] [--test-runs N] [--seed S] [--reuse] [--map-hours H]`.
pub fn region_bench(args: &[&str]) -> Result<()> {
    let args = RegionArgs::parse(args)?;
    crate::build_release()?;
    let dir = root().join(format!(
        "target/bench/region/km{}-tests{}-seed{}",
        args.km, args.test_runs, args.seed
    ));
    std::fs::create_dir_all(&dir)?;
    let (info, mcaps) = region(&dir, &args)?;
    let sim = dir.join("sim");
    let surveys: Vec<&PathBuf> = (info.runs.iter().zip(&mcaps))
        .filter(|(r, _)| r.kind == "survey")
        .map(|(_, m)| m)
        .collect();
    let survey_s: f64 = (info.runs.iter())
        .filter(|r| r.kind == "survey")
        .map(|r| run_span_s(&sim.join(&r.name)).unwrap_or(0.0))
        .sum();
    let map_dir = dir.join("map");
    let tracks = sim.join("tracks.geojson");
    eprintln!("mapping {} survey runs ...", surveys.len());
    let survey_paths: Vec<&Path> = surveys.iter().map(|p| p.as_path()).collect();
    let (map_s, map_rss) = map(&survey_paths, &tracks, &map_dir)?;
    let network = Map::load(&map_dir)?.file.network;
    println!(
        "region of {:.1} km of track, {} switches (closest {:.0} m apart), seed {}",
        info.total_m / 1e3,
        info.switch_count,
        info.closest_switches_m,
        args.seed
    );
    println!(
        "map: {} survey runs, {:.2} h recorded, in {map_s:.0} s ({:.0}x real time), peak {:.2} GB",
        surveys.len(),
        survey_s / 3600.0,
        survey_s / map_s.max(1e-9),
        map_rss as f64 / 1e9
    );
    if let Some(hours) = args.map_hours {
        return fleet_map(&dir, &surveys, survey_s, &tracks, hours);
    }
    println!();
    println!("| test run | km | tunnel s | tunnel RMSE m | max m | track right after switch | x real time | peak MB |");
    println!("|---|---|---|---|---|---|---|---|");
    let (mut recorded_s, mut tracking_s, mut peak_rss) = (0.0, 0.0, 0u64);
    let (mut sq, mut n, mut worst, mut right, mut after) = (0.0, 0usize, 0.0f64, 0.0, 0usize);
    let mut honesty = Honesty::default();
    let mut truths = Vec::new();
    for (r, mcap) in (info.runs.iter().zip(&mcaps)).filter(|(r, _)| r.kind == "test") {
        let truth: Truth = serde_json::from_str(&std::fs::read_to_string(
            sim.join(&r.name).join("truth.json"),
        )?)?;
        let truth = truth.network.context("not a network run")?;
        let out = dir.join(format!("track-{}", r.name));
        let (s, rss) = run("msas-analyze", &track_args(mcap, &map_dir, &out))?;
        let rows = read_rows(&out, &network)?;
        let (truth_rows, switch) = truth_rows(&network, &truth)?;
        let score = score_run(&network, &rows, &truth_rows, switch);
        honesty.add(&row_errors(&network, &rows, &truth_rows));
        let span = truth.unix_time_s.last().copied().unwrap_or(0.0)
            - truth.unix_time_s.first().copied().unwrap_or(0.0);
        let tunnel = if score.tunnel_rows > 0 {
            format!("{:.2} | {:.2}", score.tunnel_rmse_m, score.tunnel_max_m)
        } else {
            "– | –".to_owned()
        };
        let switch_right = if score.after_switch_rows > 0 {
            format!("{:.2} %", 100.0 * score.after_switch_right)
        } else {
            "–".to_owned()
        };
        println!(
            "| {} | {:.1} | {:.0} | {tunnel} | {switch_right} | {:.0} | {:.0} |",
            r.name,
            r.length_m / 1e3,
            score.tunnel_rows as f64 / 10.0,
            span / s,
            rss as f64 / 1e6
        );
        sq += score.tunnel_rmse_m.powi(2) * score.tunnel_rows as f64;
        n += score.tunnel_rows;
        worst = worst.max(score.tunnel_max_m);
        right += score.after_switch_right * score.after_switch_rows as f64;
        after += score.after_switch_rows;
        recorded_s += span;
        tracking_s += s;
        peak_rss = peak_rss.max(rss);
        truths.push((r.name.clone(), mcap.clone(), truth_rows));
    }
    println!();
    println!(
        "with GNSS: tunnel RMSE {:.2} m over {:.0} s, max {worst:.2} m; track right from 50 m after each switch {:.2} %; {:.0}x real time over {:.2} h; peak {:.0} MB",
        (sq / n.max(1) as f64).sqrt(),
        n as f64 / 10.0,
        100.0 * right / after.max(1) as f64,
        recorded_s / tracking_s.max(1e-9),
        recorded_s / 3600.0,
        peak_rss as f64 / 1e6
    );
    println!(
        "σ over every row: within 1σ {:.1} %, 2σ {:.1} %, 3σ {:.1} %; rows claiming σ ≤ 2.5 m that are > 5 m off: {:.2} % of {}",
        honesty.share(0),
        honesty.share(1),
        honesty.share(2),
        honesty.wrong(),
        honesty.confident
    );

    // Cold starts without GNSS, each tracked over the next 700 m of travel and held if
    // within 5 m from 500 m on.
    let mut csv = String::from(
        "run,kind,from_unix_s,track,along_m,converged_m,held,place_within_5m_from_m,searches,search_ms_mean,search_ms_max,index_ms,peak_mb,seconds\n",
    );
    let (mut starts, mut held, mut placed) = ([0usize; 3], [0usize; 3], 0usize);
    let mut cold = Honesty::default();
    let (mut search_ms_max, mut search_ms_sum, mut searches) = (0.0f64, 0.0, 0usize);
    let (mut cold_s, mut cold_recorded, mut cold_rss) = (0.0, 0.0, 0u64);
    for (name, mcap, rows) in &truths {
        for start in cold_starts(rows) {
            let k = start.first;
            let Some(end) =
                (rows[k..].iter()).position(|r| r.travelled_m > rows[k].travelled_m + 700.0)
            else {
                continue;
            };
            let out = dir.join("cold");
            let (from, to) = (rows[k].unix_time_s, rows[k + end].unix_time_s);
            let (from_s, to_s) = (format!("{from:.1}"), format!("{to:.1}"));
            let extra = [
                os("--gnss"),
                os("none"),
                os("--from-s"),
                os(&from_s),
                os("--to-s"),
                os(&to_s),
            ];
            let mut targs = track_args(mcap, &map_dir, &out);
            targs.extend(extra);
            let (s, rss) = run("msas-analyze", &targs)?;
            let tracked = read_rows(&out, &network)?;
            cold.add(&row_errors(&network, &tracked, rows));
            let d = convergence_m(&network, &tracked, rows, 5.0);
            // The place alone, whatever the status and the track named: from where on every
            // row lies within 5 m.
            let start_m = rows[k].travelled_m;
            let mut place_from = None;
            for (r, t) in pairs(&tracked, rows) {
                match (error_m(&network, r, t) <= 5.0, place_from) {
                    (true, None) => place_from = Some(t.travelled_m - start_m),
                    (false, _) => place_from = None,
                    _ => {}
                }
            }
            placed += usize::from(place_from.is_some_and(|m| m <= 500.0));
            let ok = d.is_some_and(|d| d <= 500.0);
            let kind = ["start", "speed", "stop"]
                .iter()
                .position(|k| *k == start.kind)
                .unwrap_or(0);
            starts[kind] += 1;
            held[kind] += usize::from(ok);
            let json: serde_json::Value =
                serde_json::from_str(&std::fs::read_to_string(out.join("track.json"))?)?;
            let count = json["searches"].as_u64().unwrap_or(0) as usize;
            let mean = json["search_ms_mean"].as_f64();
            let max = json["search_ms_max"].as_f64();
            let index_ms = json["index_ms"].as_f64();
            searches += count;
            search_ms_sum += mean.unwrap_or(0.0) * count as f64;
            search_ms_max = search_ms_max.max(max.unwrap_or(0.0));
            cold_s += s;
            cold_recorded += to - from;
            cold_rss = cold_rss.max(rss);
            let opt = |x: Option<f64>| x.map_or(String::new(), |x| format!("{x:.1}"));
            csv.push_str(&format!(
                "{name},{},{from:.1},{},{:.1},{},{ok},{},{count},{},{},{},{:.0},{s:.2}\n",
                start.kind,
                network.tracks[rows[k].track].id,
                rows[k].along_m,
                opt(d),
                opt(place_from),
                opt(mean),
                opt(max),
                opt(index_ms),
                rss as f64 / 1e6
            ));
            eprintln!(
                "cold start {name} {}: {}",
                start.kind,
                if ok { "held" } else { "not held" }
            );
        }
    }
    let all_starts: usize = starts.iter().sum();
    let all_held: usize = held.iter().sum();
    println!(
        "cold start (--gnss none): {all_held} of {all_starts} within 5 m after 500 m of travel ({:.1} %; from standstill at a run's start {} of {}, at speed {} of {}, standing at a stop {} of {})",
        100.0 * all_held as f64 / all_starts.max(1) as f64,
        held[0],
        starts[0],
        held[1],
        starts[1],
        held[2],
        starts[2]
    );
    println!(
        "the place alone (whatever the status and track named) within 5 m after 500 m: {placed} of {all_starts}"
    );
    println!(
        "global searches: {searches}, mean {:.1} ms, longest {search_ms_max:.1} ms (the index's build before the first one apart); cold starts {:.0}x real time, peak {:.0} MB",
        search_ms_sum / searches.max(1) as f64,
        cold_recorded / cold_s.max(1e-9),
        cold_rss as f64 / 1e6
    );
    println!(
        "σ over the cold starts' rows: within 1σ {:.1} %, 2σ {:.1} %, 3σ {:.1} %; rows claiming σ ≤ 2.5 m that are > 5 m off: {:.2} % of {}",
        cold.share(0),
        cold.share(1),
        cold.share(2),
        cold.wrong(),
        cold.confident
    );
    let path = dir.join("cold-starts.csv");
    std::fs::write(&path, csv)?;
    println!("each cold start: {}", path.display());
    Ok(())
}

/// A run's recorded span, s, from its truth.
fn run_span_s(folder: &Path) -> Result<f64> {
    let truth: Truth = serde_json::from_str(&std::fs::read_to_string(folder.join("truth.json"))?)?;
    let t = truth.network.context("not a network run")?.unix_time_s;
    Ok(t.last().copied().unwrap_or(0.0) - t.first().copied().unwrap_or(0.0))
}
