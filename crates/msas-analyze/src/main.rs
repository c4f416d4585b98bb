//! `msas-analyze`: analyses of MSAS recordings.

use std::process::ExitCode;

use clap::Parser as _;
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use msas_analyze::calibrate::fit::Method;
use msas_analyze::calibrate::{self, CalibrateOptions};
use msas_analyze::cli::{Cli, Command, MethodArg};
use msas_analyze::core::kinds::Axis;
use msas_analyze::export::{self, ExportOptions};
use msas_analyze::localize::signatures::FilterShape;
use msas_analyze::localize::{self, Component, LocalizeOptions};
use msas_analyze::neighbor::{self, NeighborOptions};
use msas_analyze::network::map::{self, MapOptions};
use msas_analyze::network::track::{self, GnssUse, TrackOptions};
use msas_analyze::network::{self, output};
use msas_output::Existing;

fn main() -> ExitCode {
    let cli = Cli::parse();
    match run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("msas-analyze: error: {e:#}");
            ExitCode::FAILURE
        }
    }
}

/// Runs an analysis behind a progress bar (`prefix` until the analysis names its phase).
fn with_bar<T>(
    quiet: bool,
    prefix: &str,
    analysis: impl FnOnce(&mut dyn FnMut(&str, u64, u64)) -> msas_analyze::Result<T>,
) -> anyhow::Result<T> {
    let progress = bar(quiet);
    progress.set_prefix(prefix.to_owned());
    let result = analysis(&mut |phase, n, total| {
        if !phase.is_empty() {
            progress.set_prefix(phase.to_owned());
        }
        progress.set_length(total);
        progress.set_position(n);
    });
    progress.finish_and_clear();
    Ok(result?)
}

/// Prints an analysis's warnings, one a line.
fn warn_all(warnings: &[String]) {
    for warning in warnings {
        eprintln!("warning: {warning}");
    }
}

fn bar(quiet: bool) -> ProgressBar {
    let bar = if quiet {
        ProgressBar::hidden()
    } else {
        ProgressBar::with_draw_target(Some(0), ProgressDrawTarget::stderr())
    };
    bar.set_style(
        ProgressStyle::with_template("{prefix:>9} [{bar:30}] {pos}/{len} ({eta})")
            .unwrap_or_else(|_| ProgressStyle::default_bar())
            .progress_chars("=> "),
    );
    bar
}

fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Calibrate {
            recording,
            reference,
            method,
            readings,
            field_ut,
            draws,
            output,
            keep_worse,
            force,
            quiet,
        } => {
            let method = match (method, &reference) {
                (Some(MethodArg::Reference), _) => Method::Reference,
                (Some(MethodArg::Ellipsoid), _) | (None, None) => Method::Ellipsoid,
                (None, Some(_)) => Method::Reference,
            };
            let options = CalibrateOptions {
                recording,
                keep_worse,
                existing: Existing::from_force(force),
                reference,
                method,
                readings_per_pose: readings,
                field_ut,
                draws,
                output,
            };
            let report = with_bar(quiet, "reading", |p| {
                calibrate::run(&options, &mut |n, total| p("", n, total))
            })?;
            warn_all(&report.warnings);
            print!("{}", calibrate::table(&report));
            if !quiet {
                for path in &report.written {
                    eprintln!("wrote {}", path.display());
                }
            }
            Ok(())
        }
        Command::Localize {
            recording,
            calibration,
            start,
            end,
            radius,
            reference_run,
            lengths,
            thresholds,
            band,
            positions,
            match_step,
            causal,
            no_scale,
            filter,
            component,
            exclude_disturbed,
            export,
            output,
            force,
            quiet,
        } => {
            let band_m = match band.as_slice() {
                [a, b] => (*a, *b),
                _ => {
                    anyhow::bail!("--band takes SHORT,LONG spatial periods in metres, SHORT < LONG")
                }
            };
            let Some(component) = Component::parse(&component) else {
                anyhow::bail!("--axis must be norm, x, y or z, not {component:?}");
            };
            let options = LocalizeOptions {
                recording,
                calibration,
                start,
                end,
                radius_m: radius,
                reference_run,
                lengths_m: lengths,
                thresholds_m: thresholds.clone(),
                band_m,
                positions,
                match_step_m: match_step,
                causal,
                scale_to_reference: !no_scale,
                filter: FilterShape::parse(&filter).ok_or_else(|| {
                    anyhow::anyhow!("--filter must be butterworth or raised-cosine, not {filter:?}")
                })?,
                component,
                exclude_disturbed,
                export: export.map(|f| f.format()),
                output,
                existing: Existing::from_force(force),
            };
            let report = with_bar(quiet, "reading", |p| localize::run(&options, p))?;
            print!("{}", localize::output::table(&report, &thresholds));
            if !quiet {
                eprintln!(
                    "wrote {} files into {}",
                    report.written.len(),
                    options.output.display()
                );
            }
            Ok(())
        }
        Command::NeighborTrain {
            recording,
            calibration,
            axis,
            traction_hz,
            export,
            output,
            force,
            quiet,
        } => {
            let Some(axis) = Axis::parse(&axis) else {
                anyhow::bail!("--axis must be x, y or z, not {axis:?}");
            };
            let options = NeighborOptions {
                recording,
                calibration,
                axis,
                traction_hz,
                export: export.map(|f| f.format()),
                output,
                existing: Existing::from_force(force),
            };
            let report = with_bar(quiet, "reading", |p| {
                neighbor::run(&options, &mut |n, total| p("", n, total))
            })?;
            warn_all(&report.warnings);
            print!("{}", neighbor::table(&report));
            if !quiet {
                eprintln!(
                    "wrote {} files into {}",
                    report.written.len(),
                    options.output.display()
                );
            }
            Ok(())
        }
        Command::Map {
            recordings,
            placed,
            cells,
            tracks,
            calibration,
            output,
            force,
            quiet,
        } => {
            let options = MapOptions {
                recordings,
                tracks,
                calibration,
                output,
                existing: Existing::from_force(force),
            };
            let started = std::time::Instant::now();
            let progress = bar(quiet);
            progress.set_prefix("mapping");
            progress.set_length(options.recordings.len() as u64);
            let position = |n: usize, of: usize| {
                progress.set_length(of as u64);
                progress.set_position(n as u64);
            };
            let summary = match (&placed, &cells) {
                (Some(dataset), _) => map::build_map_placed(
                    dataset,
                    &options.tracks,
                    &options.output,
                    options.existing,
                    &position,
                ),
                (_, Some(cells)) => {
                    map::build_map_cells(cells, &options.tracks, &options.output, options.existing)
                }
                _ => map::build_map(&options, &position),
            };
            progress.finish_and_clear();
            let summary = summary?;
            warn_all(&summary.warnings);
            print!("{}", network::map_table(&summary.file));
            if !quiet {
                eprintln!(
                    "map of {} tracks from {} runs in {:.1} s: {}",
                    summary.file.tracks.len(),
                    summary.file.runs.len(),
                    started.elapsed().as_secs_f64(),
                    options.output.display()
                );
            }
            Ok(())
        }
        Command::Place {
            recordings,
            tracks,
            calibration,
            output,
            force,
            quiet,
        } => {
            let options = network::place::PlaceOptions {
                recordings,
                tracks,
                calibration,
                output,
                existing: Existing::from_force(force),
            };
            let started = std::time::Instant::now();
            let progress = bar(quiet);
            progress.set_prefix("placing");
            progress.set_length(options.recordings.len() as u64);
            let report = network::place::run(&options, &|n, _| progress.set_position(n as u64));
            progress.finish_and_clear();
            let report = report?;
            print!("{}", network::place::table(&report));
            if !quiet {
                let recorded_s: f64 = report.recordings.iter().map(|r| r.recorded_s).sum();
                let elapsed_s = started.elapsed().as_secs_f64();
                eprintln!(
                    "placed {} recordings ({:.1} min recorded) in {elapsed_s:.1} s ({:.0}x real time) into {}",
                    report.recordings.len(),
                    recorded_s / 60.0,
                    recorded_s / elapsed_s.max(1e-9),
                    options.output.display()
                );
            }
            Ok(())
        }
        Command::Track {
            recording,
            map,
            calibration,
            gnss,
            gnss_outage,
            particles,
            seed,
            config: config_file,
            from_s,
            to_s,
            foxglove,
            rate,
            output,
            force,
            quiet,
        } => {
            let config = match &config_file {
                Some(path) => track::read_config(path)?,
                None => track::TrackerConfig::default(),
            };
            let existing = Existing::from_force(force);
            // Before hours of tracking, not after.
            msas_output::check(&output, existing)?;
            let gnss = match gnss.as_str() {
                "all" => GnssUse::All,
                "none" => GnssUse::None,
                other => anyhow::bail!("--gnss must be all or none, not {other:?}"),
            };
            let mut outages = Vec::new();
            for o in &gnss_outage {
                let pair = o
                    .split_once(',')
                    .and_then(|(a, b)| {
                        Some((a.trim().parse::<f64>().ok()?, b.trim().parse::<f64>().ok()?))
                    })
                    .filter(|(a, b)| a.is_finite() && b.is_finite() && a < b);
                match pair {
                    Some(p) => outages.push(p),
                    None => anyhow::bail!("--gnss-outage must be START_S,END_S (Unix seconds, start before end), not {o:?}"),
                }
            }
            let options = TrackOptions {
                calibration,
                gnss,
                outages,
                particles,
                seed,
                start_unix_s: from_s,
                end_unix_s: to_s,
                config,
                config_file,
                ..TrackOptions::new(recording, map)
            };
            let rate = match (rate, &foxglove) {
                (Some(_), None) => anyhow::bail!("--rate paces the live view: give --foxglove too"),
                (Some(r), _) if !(r == 0.0 || (1e-3..=1e6).contains(&r)) => {
                    anyhow::bail!(
                        "--rate must be 0 (no pacing) or a factor from 0.001 to 1000000, not {r}"
                    )
                }
                (rate, _) => rate.unwrap_or(1.0),
            };
            let view = match &foxglove {
                Some(text) => {
                    let (host, port) =
                        msas_live::parse_foxglove_arg(text).map_err(anyhow::Error::msg)?;
                    let name = concat!("msas-analyze track ", env!("CARGO_PKG_VERSION"));
                    let view = msas_live::LiveView::start(name, &host, port)
                        .map_err(anyhow::Error::msg)?;
                    eprintln!(
                        "live view on ws://{} (Foxglove: Open connection, Foxglove WebSocket)",
                        view.address()
                    );
                    Some(view)
                }
                None => None,
            };
            let started = std::time::Instant::now();
            let (map, tracked) = with_bar(quiet, "tracking", |p| {
                let mut progress = |share: f64| p("", (share * 1000.0) as u64, 1000);
                match &view {
                    Some(view) => {
                        let mut live = network::live::LiveTrack::new(view.clone(), rate);
                        track::track_watched(&options, &mut progress, &mut live)
                    }
                    None => track::track(&options, &mut progress),
                }
            })?;
            if let Some(view) = &view {
                // The last messages on their way to the viewers.
                std::thread::sleep(std::time::Duration::from_millis(500));
                warn_all(&view.failures());
                if view.dropped() > 0 {
                    eprintln!(
                        "the live view's viewers did not get {} messages (they could not keep up)",
                        view.dropped()
                    );
                }
            }
            let (summary, files) =
                output::write_outputs(&options, &map.file.network, &tracked, &output, existing)?;
            print!("{}", network::track_table(&summary));
            let elapsed = started.elapsed().as_secs_f64();
            if !quiet {
                eprintln!(
                    "tracked {:.1} min in {elapsed:.1} s ({:.0}x real time); wrote {} files into {}",
                    tracked.span_s / 60.0,
                    tracked.span_s / elapsed.max(1e-9),
                    files.len() + 1,
                    output.display()
                );
            }
            Ok(())
        }
        Command::Network {
            osm,
            bbox,
            output,
            force,
            quiet,
        } => {
            let bbox = bbox
                .map(|b| {
                    network::osm::Bbox::parse(&b).ok_or_else(|| {
                        anyhow::anyhow!("--bbox takes W,S,E,N in degrees, west < east and south < north, not {b:?}")
                    })
                })
                .transpose()?;
            let report = network::osm::run(&osm, bbox, &output, Existing::from_force(force))?;
            print!("{}", network::osm::table(&report));
            if !quiet {
                eprintln!("wrote {}", output.display());
            }
            Ok(())
        }
        Command::Export {
            recordings,
            format,
            topics,
            calibration,
            output,
            force,
            quiet,
        } => {
            let options = ExportOptions {
                recordings,
                format: format.format(),
                topics,
                calibration,
                output,
                existing: Existing::from_force(force),
                messages_per_part: export::MESSAGES_PER_PART,
            };
            let started = std::time::Instant::now();
            let report = with_bar(quiet, "exporting", |p| {
                export::run(&options, &mut |n, total| p("", n, total))
            })?;
            warn_all(&report.warnings);
            print!("{}", export::table(&report));
            let elapsed_s = started.elapsed().as_secs_f64();
            if !quiet {
                eprintln!(
                    "exported {} messages ({:.1} min recorded) in {elapsed_s:.1} s ({:.0}x real time) into {}",
                    report.messages,
                    report.recorded_s / 60.0,
                    report.recorded_s / elapsed_s.max(1e-9),
                    options.output.display()
                );
            }
            Ok(())
        }
    }
}
