//! `cargo xtask bench track`: the tracker on the simulated railway network (issue targets):
//! the map from the survey runs, every test run through the tunnel, cold starts without GNSS
//! over the test runs, and the time per recorded hour, with the release binaries.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

use anyhow::{bail, Context as _, Result};
use msas_analyze::network::map::Map;
use msas_analyze::network::output::read_rows;
use msas_analyze::network::track::Row;
use msas_analyze::network::Network;
use msas_sim::network::{NetworkInfo, NetworkTruth};
use msas_sim::truth::Truth;

use crate::root;
use crate::score::{convergence_m, error_m, pairs, score_run, TruthRow};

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

pub(crate) fn os(s: &str) -> &std::ffi::OsStr {
    std::ffi::OsStr::new(s)
}

/// The world's effects, each with the `msas-sim network` arguments that turn it off.
const EFFECTS: [(&str, &[&str]); 9] = [
    ("stop", &["--stop-s", "none"]),
    ("reversal", &["--reversal-m", "none"]),
    ("traction", &["--traction-a", "none"]),
    ("receiver", &["--receiver-sigma-m", "none"]),
    ("grade", &["--grade-permille", "none"]),
    ("play", &["--play-m", "none"]),
    ("roll", &["--roll-deg", "none"]),
    ("vehicle", &["--survey-vehicle", "same"]),
    ("passing", &["--passing-trains", "0"]),
];

/// What the benchmark is asked: `--seeds 1,2,3`, `--length-m M` (the parallel tracks'
/// length; the switch and the tunnel scale with it), `--survey-runs N`, `--only EFFECT` (that
/// effect alone, or `none`), `--without EFFECT` (every effect but that one),
/// `--cold-every-s S` (a cold start every S s of each test run, 20 by default), `--speed-mps
/// LOW,HIGH` (the test runs' speeds), `--dc-traction-a LOW,HIGH` (a DC line).
#[derive(Debug, Clone)]
struct BenchArgs {
    seeds: Vec<u64>,
    length_m: f64,
    survey_runs: u32,
    /// Extra arguments of `msas-sim network` (one effect at a time).
    sim_args: Vec<String>,
    label: String,
    /// A cold start every this many seconds of each test run.
    cold_every_s: f64,
}

impl BenchArgs {
    fn parse(args: &[&str]) -> Result<Self> {
        let mut out = BenchArgs {
            seeds: vec![1, 2, 3],
            length_m: 2500.0,
            survey_runs: 2,
            sim_args: Vec::new(),
            label: "all effects".to_owned(),
            cold_every_s: 20.0,
        };
        let mut it = args.iter();
        while let Some(&a) = it.next() {
            let mut value = || {
                it.next()
                    .copied()
                    .with_context(|| format!("{a} needs a value"))
            };
            match a {
                "--seeds" => {
                    out.seeds = value()?
                        .split(',')
                        .map(|s| s.trim().parse().with_context(|| format!("seed {s:?}")))
                        .collect::<Result<_>>()?;
                }
                "--length-m" => out.length_m = value()?.parse().context("--length-m")?,
                "--survey-runs" => out.survey_runs = value()?.parse().context("--survey-runs")?,
                // The test runs' cruising speeds (`msas-sim network --speed-mps`): 40,56 for
                // a line run at up to 200 km/h.
                // A DC line (`msas-sim network --dc-traction-a`): 1000,4000.
                "--dc-traction-a" => {
                    let current = value()?.to_owned();
                    out.label = format!("{}, DC traction {current} A", out.label);
                    out.sim_args.extend(["--dc-traction-a".to_owned(), current]);
                }
                "--speed-mps" => {
                    let speeds = value()?.to_owned();
                    out.label = format!("{}, test runs at {speeds} m/s", out.label);
                    out.sim_args.extend(["--speed-mps".to_owned(), speeds]);
                }
                "--cold-every-s" => {
                    out.cold_every_s = value()?.parse().context("--cold-every-s")?;
                    if out.cold_every_s.is_nan() || out.cold_every_s < 1.0 {
                        bail!("--cold-every-s must be at least 1 s");
                    }
                }
                "--only" | "--without" => {
                    let effect = value()?;
                    let known = EFFECTS.iter().any(|(name, _)| *name == effect);
                    if !(known || a == "--only" && effect == "none") {
                        bail!(
                            "{a} takes {}{}, not {effect:?}",
                            if a == "--only" { "none, " } else { "" },
                            EFFECTS.map(|e| e.0).join(", ")
                        );
                    }
                    out.sim_args.extend(
                        EFFECTS
                            .iter()
                            .filter(|(name, _)| (*name == effect) != (a == "--only"))
                            .flat_map(|(_, off)| off.iter().map(|s| (*s).to_owned())),
                    );
                    out.label = format!("{} {effect}", a.trim_start_matches("--"));
                }
                other => bail!("bench track: unknown argument {other:?}"),
            }
        }
        if out.seeds.is_empty() {
            bail!("--seeds needs at least one seed");
        }
        Ok(out)
    }

    /// `msas-sim network` arguments: the switch at 48 % and the tunnel over 24-76 % of the
    /// length, as in the default 2.5 km network.
    fn network_args(&self) -> Vec<String> {
        let l = self.length_m;
        let mut out = vec![
            "--length-m".to_owned(),
            format!("{l}"),
            "--switch-m".to_owned(),
            format!("{:.0}", 0.48 * l),
            "--tunnel-m".to_owned(),
            format!("{:.0},{:.0}", 0.24 * l, 0.76 * l),
            "--survey-runs".to_owned(),
            format!("{}", self.survey_runs),
        ];
        out.extend(self.sim_args.iter().cloned());
        out
    }
}

/// Simulates (once) and records a network into `dir`.
pub fn scenario(
    dir: &Path,
    seed: u64,
    network_args: &[String],
) -> Result<(NetworkInfo, Vec<PathBuf>)> {
    let sim = dir.join("sim");
    // A world simulated or recorded by another build, or with other arguments, is not this
    // one: the stamp names the builds and the arguments, and a stale world is made again.
    let stamp = build_stamp(format!("seed {seed} {network_args:?}\n"))?;
    let stamp_path = dir.join("sim-stamp.txt");
    let current = std::fs::read_to_string(&stamp_path).is_ok_and(|s| s == stamp);
    if !current || !sim.join("network.json").exists() {
        if sim.exists() {
            std::fs::remove_dir_all(&sim)?;
        }
        eprintln!("simulating the network into {} ...", sim.display());
        let seed = seed.to_string();
        let mut args = vec![
            os("--seed"),
            os(&seed),
            os("--force"),
            os("-o"),
            sim.as_os_str(),
            os("network"),
        ];
        args.extend(network_args.iter().map(|a| os(a)));
        run("msas-sim", &args)?;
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
    std::fs::write(&stamp_path, stamp)?;
    Ok((info, mcaps))
}

/// `head` followed by the builds of the simulator and the recorder (modified time and size):
/// a world simulated or recorded by another build does not carry this stamp.
pub(crate) fn build_stamp(head: String) -> Result<String> {
    let mut stamp = head;
    for program in ["msas-sim", "msas-record"] {
        let binary = std::fs::metadata(crate::release_bin(program))?;
        let built = binary
            .modified()?
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_nanos());
        stamp += &format!("{program} {built} {}\n", binary.len());
    }
    Ok(stamp)
}

/// Every row's error against the truth at its time: (error m, σ m, status locked).
pub(crate) fn row_errors(
    network: &Network,
    rows: &[Row],
    truth: &[TruthRow],
) -> Vec<(f64, f64, bool)> {
    pairs(rows, truth)
        .map(|(r, t)| (error_m(network, r, t), r.sigma_m, r.status.locked()))
        .collect()
}

/// Tallies of σ's honesty over rows.
#[derive(Debug, Default, Clone, Copy)]
pub(crate) struct Honesty {
    rows: usize,
    within: [usize; 3],
    pub(crate) confident: usize,
    confident_wrong: usize,
}

impl Honesty {
    pub(crate) fn add(&mut self, errors: &[(f64, f64, bool)]) {
        for &(e, sigma, locked) in errors {
            self.rows += 1;
            for (k, w) in self.within.iter_mut().enumerate() {
                *w += usize::from(e <= (k + 1) as f64 * sigma);
            }
            if locked && sigma <= 2.5 {
                self.confident += 1;
                self.confident_wrong += usize::from(e > 5.0);
            }
        }
    }

    pub(crate) fn share(&self, k: usize) -> f64 {
        100.0 * self.within[k] as f64 / self.rows.max(1) as f64
    }

    pub(crate) fn wrong(&self) -> f64 {
        100.0 * self.confident_wrong as f64 / self.confident.max(1) as f64
    }
}

pub(crate) fn track_args<'a>(
    mcap: &'a Path,
    map: &'a Path,
    out: &'a Path,
) -> Vec<&'a std::ffi::OsStr> {
    vec![
        os("track"),
        mcap.as_os_str(),
        os("--map"),
        map.as_os_str(),
        os("-o"),
        out.as_os_str(),
        os("--quiet"),
        os("--force"),
    ]
}

/// `cargo xtask bench track [--seeds 1,2,3] [--length-m M] [--survey-runs N] [--only E]
/// [--cold-every-s S]`.
pub fn track(args: &[&str]) -> Result<()> {
    let args = BenchArgs::parse(args)?;
    crate::build_release()?;
    let base = root().join("target/bench/track");
    println!(
        "network of {} m, {} survey run(s) per route, {}; seeds {:?}",
        args.length_m, args.survey_runs, args.label, args.seeds
    );
    println!();
    println!("| seed | test run | route | tunnel s | RMSE m | p95 m | max m | within 2σ | track right after switch | × real time |");
    println!("|---|---|---|---|---|---|---|---|---|---|");
    let (mut all_sq, mut all_n, mut all_max, mut right, mut after) =
        (0.0, 0usize, 0.0f64, 0.0, 0usize);
    let (mut recorded_s, mut tracking_s) = (0.0, 0.0);
    let mut honesty = Honesty::default();
    let mut cold_honesty = Honesty::default();
    let (mut starts, mut held, mut still_starts, mut still_held) = (0, 0, 0, 0);
    let mut distances = Vec::new();
    let (mut cold_s, mut cold_recorded) = (0.0, 0.0);
    let mut figure = None;
    let mut foreign = (0usize, 0usize, 0usize);
    let mut maps = Vec::new();
    std::fs::create_dir_all(&base)?;
    let mut cold_csv = String::from(
        "seed,run,from_unix_s,standing,track,along_m,speed_mps,converged_m,first_locked_m,locked_wrong_rows,last_error_m,last_status\n",
    );
    for &seed in &args.seeds {
        let dir = base.join(format!(
            "l{}-s{}-{}-seed{seed}",
            args.length_m,
            args.survey_runs,
            args.label.replace(' ', "-")
        ));
        std::fs::create_dir_all(&dir)?;
        let (info, mcaps) = scenario(&dir, seed, &args.network_args())?;
        let sim = dir.join("sim");
        let surveys: Vec<&PathBuf> = (info.runs.iter().zip(&mcaps))
            .filter(|(r, _)| r.kind == "survey")
            .map(|(_, m)| m)
            .collect();
        let map_dir = dir.join("map");
        let mut margs: Vec<&std::ffi::OsStr> = vec![os("map")];
        margs.extend(surveys.iter().map(|p| p.as_os_str()));
        let tracks = sim.join("tracks.geojson");
        margs.extend([
            os("--tracks"),
            tracks.as_os_str(),
            os("-o"),
            map_dir.as_os_str(),
            os("--quiet"),
            os("--force"),
        ]);
        run("msas-analyze", &margs)?;
        let network = Map::load(&map_dir)?.file.network;
        let mut truths = Vec::new();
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
            let s = run("msas-analyze", &track_args(mcap, &map_dir, &out))?;
            let rows = read_rows(&out, &network)?;
            let (truth_rows, switch) = truth_rows(&network, &truth)?;
            let score = score_run(&network, &rows, &truth_rows, switch);
            honesty.add(&row_errors(&network, &rows, &truth_rows));
            let span = truth.unix_time_s.last().copied().unwrap_or(0.0)
                - truth.unix_time_s.first().copied().unwrap_or(0.0);
            println!(
                "| {seed} | {} | {} | {:.0} | {:.2} | {:.2} | {:.2} | {:.1} % | {:.2} % | {:.0} |",
                r.name,
                r.route,
                score.tunnel_rows as f64 / 10.0,
                score.tunnel_rmse_m,
                score.tunnel_p95_m,
                score.tunnel_max_m,
                100.0 * score.tunnel_within_2_sigma,
                100.0 * score.after_switch_right,
                span / s
            );
            all_sq += score.tunnel_rmse_m.powi(2) * score.tunnel_rows as f64;
            all_n += score.tunnel_rows;
            all_max = all_max.max(score.tunnel_max_m);
            right += score.after_switch_right * score.after_switch_rows as f64;
            after += score.after_switch_rows;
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
        // Cold starts without GNSS: at the first row (standing at the track's end) and
        // every `--cold-every-s` (20 s) after, each tracked over the next 250 m of travel.
        for (mcap, rows) in &truths {
            let mut k = 0;
            while let Some(end) = rows[k..]
                .iter()
                .position(|r| r.travelled_m > rows[k].travelled_m + 250.0)
            {
                let out = dir.join("cold");
                let (from, to) = (rows[k].unix_time_s, rows[k + end].unix_time_s);
                let (from_s, to_s) = (format!("{from:.1}"), format!("{to:.1}"));
                let mut targs = track_args(mcap, &map_dir, &out);
                targs.extend([
                    os("--gnss"),
                    os("none"),
                    os("--from-s"),
                    os(&from_s),
                    os("--to-s"),
                    os(&to_s),
                ]);
                let s = run("msas-analyze", &targs)?;
                let tracked = read_rows(&out, &network)?;
                cold_honesty.add(&row_errors(&network, &tracked, rows));
                let d = convergence_m(&network, &tracked, rows, 5.0);
                let ok = d.is_some_and(|d| d <= 200.0);
                starts += 1;
                held += usize::from(ok);
                // Standing at the start: the train has not moved in the last second.
                let standing =
                    k == 0 || rows[k].travelled_m - rows[k.saturating_sub(10)].travelled_m < 0.05;
                still_starts += usize::from(standing);
                still_held += usize::from(standing && ok);
                distances.push(d.unwrap_or(f64::INFINITY));
                cold_csv.push_str(&cold_start_line(
                    seed,
                    mcap,
                    &network,
                    &tracked,
                    &rows[k..],
                    standing,
                    d,
                ));
                cold_s += s;
                cold_recorded += to - from;
                k += (args.cold_every_s * 10.0).round() as usize;
                if k >= rows.len() {
                    break;
                }
            }
        }
        maps.push((map_dir, network, truths));
    }
    // A recording of another network (the next seed's world) on each map, without GNSS.
    for i in 0..maps.len() {
        let (map_dir, network, _) = &maps[i];
        let (_, _, other) = &maps[(i + 1) % maps.len()];
        if maps.len() < 2 {
            break;
        }
        let Some((mcap, _)) = other.first() else {
            continue;
        };
        let out = base.join("foreign");
        let mut targs = track_args(mcap, map_dir, &out);
        targs.extend([os("--gnss"), os("none")]);
        run("msas-analyze", &targs)?;
        let rows = read_rows(&out, network)?;
        foreign.0 += rows.len();
        foreign.1 += rows
            .iter()
            .filter(|r| r.status.locked() && r.sigma_m <= 2.5)
            .count();
        foreign.2 += rows.iter().filter(|r| r.status.locked()).count();
    }
    let n = all_n.max(1) as f64;
    println!(
        "| all | | | {:.0} | {:.2} | | {:.2} | | {:.2} % | {:.0} |",
        all_n as f64 / 10.0,
        (all_sq / n).sqrt(),
        all_max,
        100.0 * right / after.max(1) as f64,
        recorded_s / tracking_s.max(1e-9)
    );
    println!();
    println!(
        "σ over every row of the test runs (GNSS where there is some): within 1σ {:.1} %, 2σ {:.1} %, 3σ {:.1} %; rows claiming σ ≤ 2.5 m that are > 5 m off: {:.2} % of {}",
        honesty.share(0),
        honesty.share(1),
        honesty.share(2),
        honesty.wrong(),
        honesty.confident
    );
    println!(
        "σ over every row of the cold starts: within 1σ {:.1} %, 2σ {:.1} %, 3σ {:.1} %; rows claiming σ ≤ 2.5 m that are > 5 m off: {:.2} % of {}",
        cold_honesty.share(0),
        cold_honesty.share(1),
        cold_honesty.share(2),
        cold_honesty.wrong(),
        cold_honesty.confident
    );
    println!(
        "tracking: {:.1} s per recorded hour ({:.0}x real time, 11 elements x 2 families, GNSS where the recording has it)",
        3600.0 * tracking_s / recorded_s.max(1e-9),
        recorded_s / tracking_s.max(1e-9)
    );
    distances.sort_by(f64::total_cmp);
    let median = distances
        .get(distances.len() / 2)
        .copied()
        .unwrap_or(f64::NAN);
    println!(
        "cold start (--gnss none): {held} of {starts} within 5 m after 200 m of travel ({:.1} %; from standstill {still_held} of {still_starts}), median convergence {median:.0} m, {:.0}x real time",
        100.0 * held as f64 / starts.max(1) as f64,
        cold_recorded / cold_s.max(1e-9)
    );
    if maps.len() >= 2 {
        println!(
            "another network's recording on each map (--gnss none): {} of {} rows claim σ ≤ 2.5 m while locked, {} rows locked",
            foreign.1, foreign.0, foreign.2
        );
    }
    let cold_path = base.join("cold-starts.csv");
    std::fs::write(&cold_path, cold_csv)?;
    println!("each cold start: {}", cold_path.display());
    if let Some((name, errors, switch)) = figure {
        let path = base.join("tunnel-error.svg");
        std::fs::write(&path, tunnel_chart(&name, &errors, switch))?;
        println!("the error through the tunnel of {name}: {}", path.display());
    }
    Ok(())
}

/// One cold start's line of `cold-starts.csv`: where and how fast the train was, how far it
/// travelled before the estimate held (empty: never), before the first locked row, how many
/// locked rows were more than 5 m off, and the last row's error and status.
fn cold_start_line(
    seed: u64,
    mcap: &Path,
    network: &Network,
    tracked: &[Row],
    truth: &[TruthRow],
    standing: bool,
    converged_m: Option<f64>,
) -> String {
    let first = &truth[0];
    let speed = truth.get(10).map_or(0.0, |t| {
        (t.travelled_m - first.travelled_m) / (t.unix_time_s - first.unix_time_s)
    });
    let paired: Vec<(&Row, &TruthRow)> = pairs(tracked, truth).collect();
    let err = |r: &Row, t: &TruthRow| error_m(network, r, t);
    let first_locked = paired
        .iter()
        .find(|(r, _)| r.status.locked())
        .map(|(_, t)| t.travelled_m - first.travelled_m);
    let wrong = paired
        .iter()
        .filter(|(r, t)| r.status.locked() && err(r, t) > 5.0)
        .count();
    let last = paired.last();
    let opt = |x: Option<f64>| x.map_or(String::new(), |x| format!("{x:.1}"));
    format!(
        "{seed},{},{:.1},{standing},{},{:.1},{speed:.1},{},{},{wrong},{},{}\n",
        (mcap.parent().and_then(Path::file_name))
            .map_or(String::new(), |s| s.to_string_lossy().into_owned()),
        first.unix_time_s,
        network.tracks[first.track].id,
        first.along_m,
        opt(converged_m),
        opt(first_locked),
        opt(last.map(|(r, t)| err(r, t))),
        last.map_or("", |(r, _)| r.status.as_str()),
    )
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
    // At least 2 m, and always the largest error: a clipped axis would hide it.
    let largest = errors.iter().map(|e| e.1).fold(0.0, f64::max);
    chart.y_range = Some((0.0, (1.1 * largest).clamp(2.0, 50.0)));
    chart.to_svg()
}
