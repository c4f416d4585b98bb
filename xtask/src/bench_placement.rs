//! `cargo xtask bench placement`: how far the map's survey runs lie from the true places
//! where the IMU alone placed them (tunnels), against the σ the placement gives
//! (`Timeline::imu_sigma_m`), on simulated networks of several lengths and seeds.

use std::path::Path;

use anyhow::{bail, Context as _, Result};
use msas_analyze::core::samples::open_recording;
use msas_analyze::network::map::GNSS_SIGMA_M;
use msas_analyze::network::placement::{Motion, Timeline};
use msas_analyze::network::Network;
use msas_sim::truth::Truth;

use crate::root;

/// What the benchmark is asked: `--seeds 2,3,4` and `--lengths-m 2500,10000` (the parallel
/// tracks' length; the switch at 48 %, the tunnel over 24-76 %, one survey run per route).
struct PlacementArgs {
    seeds: Vec<u64>,
    lengths_m: Vec<f64>,
}

fn parse(args: &[&str]) -> Result<PlacementArgs> {
    let mut out = PlacementArgs {
        seeds: vec![2, 3, 4],
        lengths_m: vec![2500.0, 10000.0],
    };
    let mut it = args.iter();
    while let Some(&flag) = it.next() {
        let value = it.next().with_context(|| format!("{flag} needs a value"))?;
        let list = |what: &str| -> Result<Vec<f64>> {
            value
                .split(',')
                .map(|v| {
                    v.parse::<f64>()
                        .with_context(|| format!("{flag}: {v:?} is not {what}"))
                })
                .collect()
        };
        match flag {
            "--seeds" => out.seeds = list("a seed")?.into_iter().map(|s| s as u64).collect(),
            "--lengths-m" => out.lengths_m = list("a length in m")?,
            other => bail!("bench placement takes --seeds and --lengths-m, not {other}"),
        }
    }
    Ok(out)
}

/// One bridged sample of a survey run: error against the truth, m, and the σ given, m.
#[derive(Debug, Clone, Copy)]
struct Bridged {
    error_m: f64,
    sigma_m: f64,
}

/// Every bridged sample of the survey runs in `sim` (once a second), per run and gap.
fn bridged_samples(sim: &Path) -> Result<Vec<Vec<Bridged>>> {
    let text = std::fs::read_to_string(sim.join("tracks.geojson"))?;
    let network = Network::from_geojson(&text, "tracks.geojson")?;
    let info: msas_sim::network::NetworkInfo =
        serde_json::from_str(&std::fs::read_to_string(sim.join("network.json"))?)?;
    let mut gaps = Vec::new();
    for run in info.runs.iter().filter(|r| r.kind == "survey") {
        let folder = sim.join(&run.name);
        let recording = open_recording(&folder.join("rec.mcap"))?;
        let motion = Motion::read(&recording)?;
        let timeline = Timeline::new(&network, &motion, GNSS_SIGMA_M);
        let truth: Truth =
            serde_json::from_str(&std::fs::read_to_string(folder.join("truth.json"))?)?;
        let truth = truth.network.context("not a network run")?;
        let mut per_gap: Vec<Vec<Bridged>> = vec![Vec::new(); timeline.gaps.len()];
        for i in (0..truth.unix_time_s.len()).step_by(10) {
            let t_ns = (truth.unix_time_s[i] * 1e9).round() as u64;
            let (Some(place), Some(sigma_m)) = (timeline.at(t_ns), timeline.imu_sigma_m(t_ns))
            else {
                continue;
            };
            let Some(g) = timeline
                .gaps
                .iter()
                .position(|g| (g.from_ns..=g.to_ns).contains(&t_ns))
            else {
                continue;
            };
            if network.tracks[place.track].id != truth.track_id[i] || sigma_m <= 0.0 {
                continue;
            }
            per_gap[g].push(Bridged {
                error_m: place.along_m - truth.along_m[i],
                sigma_m,
            });
        }
        gaps.extend(per_gap.into_iter().filter(|g| !g.is_empty()));
    }
    Ok(gaps)
}

fn shares(z: &[f64]) -> [f64; 3] {
    let n = z.len().max(1) as f64;
    [1.0, 2.0, 3.0].map(|k| 100.0 * z.iter().filter(|z| z.abs() <= k).count() as f64 / n)
}

/// `cargo xtask bench placement [--seeds 2,3,4] [--lengths-m 2500,10000]`.
pub fn placement(args: &[&str]) -> Result<()> {
    let args = parse(args)?;
    crate::build_release()?;
    let base = root().join("target/bench/placement");
    println!("| length m | seed | tunnels | largest error m | largest σ m | middles within 1σ / 2σ / 3σ |");
    println!("|---|---|---|---|---|---|");
    let (mut all_middles, mut all_samples) = (Vec::new(), Vec::new());
    for &length_m in &args.lengths_m {
        for &seed in &args.seeds {
            let dir = base.join(format!("l{length_m}-seed{seed}"));
            let network_args: Vec<String> = [
                "--length-m".to_owned(),
                format!("{length_m}"),
                "--switch-m".to_owned(),
                format!("{}", (0.48 * length_m).round()),
                "--tunnel-m".to_owned(),
                format!(
                    "{},{}",
                    (0.24 * length_m).round(),
                    (0.76 * length_m).round()
                ),
                "--survey-runs".to_owned(),
                "1".to_owned(),
                "--test-runs".to_owned(),
                "0".to_owned(),
            ]
            .into();
            crate::bench_track::scenario(&dir, seed, &network_args)?;
            let gaps = bridged_samples(&dir.join("sim"))?;
            // Per gap, its middle: the sample with the largest σ.
            let middles: Vec<f64> = gaps
                .iter()
                .filter_map(|g| g.iter().max_by(|a, b| a.sigma_m.total_cmp(&b.sigma_m)))
                .map(|b| b.error_m / b.sigma_m)
                .collect();
            let largest_error = gaps
                .iter()
                .flatten()
                .map(|b| b.error_m.abs())
                .fold(0.0, f64::max);
            let largest_sigma = gaps.iter().flatten().map(|b| b.sigma_m).fold(0.0, f64::max);
            let [a, b, c] = shares(&middles);
            println!(
                "| {length_m} | {seed} | {} | {largest_error:.2} | {largest_sigma:.2} | {a:.0} / {b:.0} / {c:.0} % |",
                middles.len()
            );
            all_samples.extend(gaps.iter().flatten().map(|b| b.error_m / b.sigma_m));
            all_middles.extend(middles);
        }
    }
    let [a, b, c] = shares(&all_middles);
    let rms =
        (all_middles.iter().map(|z| z * z).sum::<f64>() / all_middles.len().max(1) as f64).sqrt();
    println!();
    println!(
        "{} tunnels' middles within 1σ / 2σ / 3σ: {a:.0} / {b:.0} / {c:.0} % (RMS of error/σ {rms:.2})",
        all_middles.len()
    );
    let [a, b, c] = shares(&all_samples);
    println!(
        "every bridged second ({}): {a:.0} / {b:.0} / {c:.0} %",
        all_samples.len()
    );
    Ok(())
}
