//! `msas-sim`: simulates MSAS captures with ground truth.

use std::process::ExitCode;
use std::time::Instant;

use anyhow::Context as _;
use clap::Parser as _;
use msas_sim::calibration::{CalibrationOptions, SessionWorld};
use msas_sim::capture::Faults;
use msas_sim::cli::{Cli, Command};
use msas_sim::drive::{DriveOptions, Vehicle};
use msas_sim::network::{simulate_network, NetworkOptions};
use msas_sim::region::{plan_region, simulate_region, RegionOptions};
use msas_sim::sensors::Family;
use msas_sim::station::StationOptions;
use msas_sim::world::World;
use msas_sim::{simulate_to_dir, Scenario, SimOptions};
use msas_wire::ArrayConfig;

fn main() -> ExitCode {
    let cli = Cli::parse();
    match run(&cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("msas-sim: error: {e:#}");
            ExitCode::FAILURE
        }
    }
}

fn run(cli: &Cli) -> anyhow::Result<()> {
    let faults = Faults::parse(&cli.faults).map_err(|e| anyhow::anyhow!("--faults: {e}"))?;
    let array = match &cli.array {
        Some(path) => ArrayConfig::load(path).context("cannot use the array configuration")?,
        None => ArrayConfig::default(),
    };
    let scenario = match &cli.scenario {
        Command::Drive {
            runs,
            length_m,
            vehicle,
            sensors,
            fork,
            passing_trains,
            ideal,
            lateral_spread_m,
            speed_scale_sigma,
            speed_latency_s,
            speed_noise_mps,
            interference_ut,
            vehicles_per_km,
            pni_drift_ut,
            kmx_drift_ut,
        } => {
            let vehicle = Vehicle::parse(vehicle).ok_or_else(|| {
                anyhow::anyhow!("--vehicle must be car, train or walk, not {vehicle:?}")
            })?;
            let train = vehicle == Vehicle::Train;
            let mut world = match (*ideal, vehicle) {
                (true, _) => World::ideal(train),
                (false, Vehicle::Walk) => World::WALK,
                (false, _) => World::default_for(train),
            };
            for (name, value, knob, max) in [
                (
                    "--lateral-spread-m",
                    lateral_spread_m,
                    &mut world.lateral_spread_m,
                    2.0,
                ),
                (
                    "--speed-scale-sigma",
                    speed_scale_sigma,
                    &mut world.speed_scale_sigma,
                    0.2,
                ),
                (
                    "--speed-latency-s",
                    speed_latency_s,
                    &mut world.speed_latency_s,
                    5.0,
                ),
                (
                    "--speed-noise-mps",
                    speed_noise_mps,
                    &mut world.speed_noise_mps,
                    5.0,
                ),
                (
                    "--interference-ut",
                    interference_ut,
                    &mut world.interference_ut,
                    50.0,
                ),
                (
                    "--vehicles-per-km",
                    vehicles_per_km,
                    &mut world.vehicles_per_km,
                    1000.0,
                ),
                (
                    "--pni-drift-ut",
                    pni_drift_ut,
                    &mut world.pni_drift_ut,
                    50.0,
                ),
                (
                    "--kmx-drift-ut",
                    kmx_drift_ut,
                    &mut world.kmx_drift_ut,
                    50.0,
                ),
            ] {
                if let Some(v) = value {
                    if !(0.0..=max).contains(v) {
                        anyhow::bail!("{name} must be between 0 and {max}, not {v}");
                    }
                    *knob = *v;
                }
            }
            if lateral_spread_m.is_some() {
                world.lateral_max_m = world.lateral_max_m.max(2.5 * world.lateral_spread_m);
            }
            Scenario::Drive(DriveOptions {
                runs: *runs,
                route_length_m: *length_m,
                vehicle,
                fork: *fork,
                passing_trains: *passing_trains,
                world,
                sensors: sensors
                    .as_deref()
                    .map(|list| sensor_subset(list, array.elements))
                    .transpose()?,
            })
        }
        Command::Station {
            duration_s,
            trains,
            interference_ut,
        } => Scenario::Station(StationOptions {
            duration_s: *duration_s,
            trains: *trains,
            interference_ut: *interference_ut,
        }),
        Command::Network { .. } => return run_network(cli, faults, array),
        Command::Region { .. } => return run_region(cli, faults, array),
        Command::Calibration {
            poses,
            still_s,
            turn_s,
            ideal,
            gradient_ut_per_m,
        } => {
            let mut world = if *ideal {
                SessionWorld::IDEAL
            } else {
                SessionWorld::THESIS
            };
            if let Some(g) = gradient_ut_per_m {
                if !(0.0..=100.0).contains(g) {
                    anyhow::bail!("--gradient-ut-per-m must be between 0 and 100, not {g}");
                }
                world.gradient_ut_per_m = *g;
            }
            Scenario::Calibration(CalibrationOptions {
                poses: *poses,
                still_s: *still_s,
                turn_s: *turn_s,
                world,
            })
        }
    };
    let options = SimOptions {
        seed: cli.seed,
        faults,
        array,
        ..SimOptions::default()
    };
    refuse_a_full_folder(cli)?;
    let started = Instant::now();
    if !cli.quiet {
        eprintln!("simulating {} (seed {}) ...", scenario.name(), cli.seed);
    }
    // Before anything is written.
    scenario.check().map_err(anyhow::Error::msg)?;
    let (written, truth) = simulate_to_dir(&scenario, &options, &cli.output)
        .with_context(|| format!("cannot write into {}", cli.output.display()))?;
    if cli.quiet {
        return Ok(());
    }
    let seconds = truth.samples as f64 * truth.sample_period_ns as f64 / 1e9;
    eprintln!(
        "{:.0} s of capture ({} samples) in {:.2} s",
        seconds,
        truth.samples,
        started.elapsed().as_secs_f64()
    );
    eprintln!("  capture: {}", written.capture.display());
    eprintln!("  truth:   {}", written.truth.display());
    if let Some(p) = &written.poses {
        eprintln!("  poses:   {}", p.display());
    }
    if let Some(p) = &written.tracks {
        eprintln!("  tracks:  {}", p.display());
    }
    if let Some(d) = &truth.drive {
        let p = &d.paths[0];
        eprintln!(
            "  route start {:.6},{:.6} end {:.6},{:.6} ({} runs)",
            p.start.lat,
            p.start.lon,
            p.end.lat,
            p.end.lon,
            d.runs.len()
        );
    }
    Ok(())
}

/// Parses `A,B` into two numbers.
fn pair(name: &str, text: &str) -> anyhow::Result<(f64, f64)> {
    let parsed = text
        .split_once(',')
        .and_then(|(a, b)| Some((a.trim().parse().ok()?, b.trim().parse().ok()?)));
    parsed.ok_or_else(|| anyhow::anyhow!("{name} must be two numbers A,B, not {text:?}"))
}

/// A pair, or `None` for "none" and in the ideal world.
/// A distance in m, or `none`.
fn optional_m(name: &str, text: &str) -> anyhow::Result<Option<f64>> {
    if text == "none" {
        return Ok(None);
    }
    text.parse()
        .map(Some)
        .map_err(|_| anyhow::anyhow!("{name}: {text:?} is not a distance in m or none"))
}

fn optional_pair(name: &str, text: &str, ideal: bool) -> anyhow::Result<Option<(f64, f64)>> {
    if text == "none" || ideal {
        Ok(None)
    } else {
        pair(name, text).map(Some)
    }
}

fn run_network(cli: &Cli, faults: Faults, array: ArrayConfig) -> anyhow::Result<()> {
    let Command::Network {
        length_m,
        spacing_m,
        switch_m,
        crossover_m,
        tunnel_m,
        throat_m,
        survey_runs,
        test_runs,
        speed_mps,
        stop_s,
        reversal_m,
        traction_a,
        dc_traction_a,
        receiver_sigma_m,
        grade_permille,
        play_m,
        roll_deg,
        survey_vehicle,
        passing_trains,
        no_heights,
        ideal,
    } = &cli.scenario
    else {
        anyhow::bail!("not the network scenario");
    };
    let options = NetworkOptions {
        length_m: *length_m,
        spacing_m: *spacing_m,
        switch_m: *switch_m,
        crossover_m: *crossover_m,
        tunnel_m: pair("--tunnel-m", tunnel_m)?,
        throat_m: optional_m("--throat-m", throat_m)?,
        survey_runs: *survey_runs,
        test_runs: *test_runs,
        speed_mps: pair("--speed-mps", speed_mps)?,
        world: if *ideal {
            World::ideal(true)
        } else {
            World::TRAIN
        },
        stop_s: if stop_s == "none" {
            None
        } else {
            Some(pair("--stop-s", stop_s)?)
        },
        reversal_m: optional_m("--reversal-m", reversal_m)?,
        traction_a: optional_pair("--traction-a", traction_a, *ideal)?,
        dc_traction_a: optional_pair("--dc-traction-a", dc_traction_a, *ideal)?,
        receiver_sigma_m: optional_pair("--receiver-sigma-m", receiver_sigma_m, *ideal)?,
        grade_permille: if grade_permille == "none" || *ideal {
            None
        } else {
            Some(grade_permille.parse().map_err(|_| {
                anyhow::anyhow!(
                    "--grade-permille: {grade_permille:?} is not a gradient in ‰ or none"
                )
            })?)
        },
        play_m: optional_pair("--play-m", play_m, *ideal)?,
        roll_deg: optional_pair("--roll-deg", roll_deg, *ideal)?,
        other_survey_vehicle: match survey_vehicle.as_str() {
            "other" => !*ideal,
            "same" => false,
            other => anyhow::bail!("--survey-vehicle takes other or same, not {other:?}"),
        },
        passing_trains: if *ideal { 0 } else { *passing_trains },
        heights: !*no_heights,
    };
    options.validate().map_err(|e| anyhow::anyhow!("{e}"))?;
    let sim = SimOptions {
        seed: cli.seed,
        faults,
        array,
        ..SimOptions::default()
    };
    refuse_a_full_folder(cli)?;
    let started = Instant::now();
    let quiet = cli.quiet;
    let written = simulate_network(&options, &sim, &cli.output, &mut |i, n| {
        if !quiet && i < n {
            eprintln!(
                "simulating network run {} of {n} (seed {}) ...",
                i + 1,
                sim.seed
            );
        }
    })
    .with_context(|| format!("cannot write into {}", cli.output.display()))?;
    if quiet {
        return Ok(());
    }
    let seconds = written.samples as f64 * sim.array.sample_period_ns() as f64 / 1e9;
    eprintln!(
        "{:.0} s of capture in {} runs in {:.2} s",
        seconds,
        written.runs.len(),
        started.elapsed().as_secs_f64()
    );
    eprintln!("  tracks:  {}", written.tracks.display());
    for (run, folder) in written.info.runs.iter().zip(&written.runs) {
        eprintln!(
            "  {:<10} {:<6} {:<6} {:>5.1} m/s  {}",
            run.name,
            run.kind,
            run.route,
            run.cruise_mps,
            folder.join("capture.txt").display()
        );
    }
    Ok(())
}

fn run_region(cli: &Cli, faults: Faults, array: ArrayConfig) -> anyhow::Result<()> {
    let Command::Region {
        km,
        tracks,
        survey_runs,
        test_runs,
        test_km,
        speed_mps,
        survey_speed_mps,
        stop_s,
        plan,
        ideal,
    } = &cli.scenario
    else {
        anyhow::bail!("not the region scenario");
    };
    let defaults = RegionOptions::default();
    let options = RegionOptions {
        km: *km,
        tracks: tracks.clone(),
        survey_runs: *survey_runs,
        test_runs: *test_runs,
        test_km: pair("--test-km", test_km)?,
        speed_mps: pair("--speed-mps", speed_mps)?,
        survey_speed_mps: pair("--survey-speed-mps", survey_speed_mps)?,
        stop_s: optional_pair("--stop-s", stop_s, false)?,
        world: if *ideal {
            World::ideal(true)
        } else {
            World::TRAIN
        },
        traction_a: defaults.traction_a.filter(|_| !*ideal),
        receiver_sigma_m: defaults.receiver_sigma_m.filter(|_| !*ideal),
        play_m: defaults.play_m.filter(|_| !*ideal),
        roll_deg: defaults.roll_deg.filter(|_| !*ideal),
        other_survey_vehicle: !*ideal,
    };
    options.validate().map_err(|e| anyhow::anyhow!("{e}"))?;
    let sim = SimOptions {
        seed: cli.seed,
        faults,
        array,
        ..SimOptions::default()
    };
    refuse_a_full_folder(cli)?;
    let started = Instant::now();
    let quiet = cli.quiet;
    if *plan {
        let info = plan_region(&options, &sim)
            .with_context(|| format!("cannot plan the region into {}", cli.output.display()))?;
        std::fs::create_dir_all(&cli.output)?;
        let json = serde_json::to_string_pretty(&info)?;
        std::fs::write(cli.output.join("region.json"), json + "\n")?;
        if !quiet {
            print_region(&info, started);
        }
        return Ok(());
    }
    let written = simulate_region(&options, &sim, &cli.output, &mut |i, n| {
        if !quiet && i < n {
            eprintln!(
                "simulating region run {} of {n} (seed {}) ...",
                i + 1,
                sim.seed
            );
        }
    })
    .with_context(|| format!("cannot write into {}", cli.output.display()))?;
    if quiet {
        return Ok(());
    }
    print_region(&written.info, started);
    let seconds = written.samples as f64 * sim.array.sample_period_ns() as f64 / 1e9;
    eprintln!(
        "{:.0} s of capture in {} runs; tracks: {}",
        seconds,
        written.runs.len(),
        written.tracks.display()
    );
    Ok(())
}

fn print_region(info: &msas_sim::region::RegionInfo, started: Instant) {
    let tunnels: f64 = (info.tunnels.iter().flatten()).map(|(a, b)| b - a).sum();
    let routes: f64 = info.runs.iter().map(|r| r.length_m).sum();
    eprintln!(
        "region: {} tracks, {:.1} km of track, {} switches (closest {:.0} m apart), {:.1} km in \
         tunnels (per track); {} runs over {:.1} km, in {:.1} s",
        info.tracks.len(),
        info.total_m / 1000.0,
        info.switch_count,
        info.closest_switches_m,
        tunnels / 1000.0,
        info.runs.len(),
        routes / 1000.0,
        started.elapsed().as_secs_f64()
    );
}

/// Refuses an output folder that is not empty, unless `--force`.
fn refuse_a_full_folder(cli: &Cli) -> anyhow::Result<()> {
    let not_empty = std::fs::read_dir(&cli.output).is_ok_and(|mut d| d.next().is_some());
    if not_empty && !cli.force {
        anyhow::bail!(
            "the output folder {} is not empty: give another -o, or --force to replace its files",
            cli.output.display()
        );
    }
    Ok(())
}

/// The magnetometers of a `--sensors` list (`e06/pni`, `e06`, `pni`), checked against the
/// array's elements.
fn sensor_subset(list: &str, elements: u8) -> anyhow::Result<Vec<(u8, Family)>> {
    let family = |name: &str| match name {
        "pni" => Some(Family::Pni),
        "kmx" => Some(Family::Kmx),
        _ => None,
    };
    let mut out = Vec::new();
    for item in list.split(',').map(str::trim).filter(|s| !s.is_empty()) {
        let bad = || {
            anyhow::anyhow!(
                "--sensors: {item:?} is not eNN/pni, eNN/kmx, eNN, pni or kmx with an element 1 to {elements}"
            )
        };
        if let Some(f) = family(item) {
            out.extend((1..=elements).map(|e| (e, f)));
            continue;
        }
        let (element, families) = match item.split_once('/') {
            Some((e, f)) => (e, vec![family(f).ok_or_else(bad)?]),
            None => (item, vec![Family::Pni, Family::Kmx]),
        };
        let number: u8 = element
            .strip_prefix('e')
            .and_then(|n| n.parse().ok())
            .filter(|n| (1..=elements).contains(n))
            .ok_or_else(bad)?;
        out.extend(families.into_iter().map(|f| (number, f)));
    }
    if out.is_empty() {
        anyhow::bail!("--sensors names no sensor");
    }
    out.sort_by_key(|&(e, f)| (e, f == Family::Kmx));
    out.dedup();
    Ok(out)
}
