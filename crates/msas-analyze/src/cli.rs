//! The command line, as a clap definition: the binary parses it, and `cargo xtask` makes
//! shell completions and man pages from it.
#![allow(missing_docs)]

use std::path::PathBuf;

use clap::{Parser, Subcommand, ValueEnum};

use crate::core::geo::LatLon;

/// Analyse MSAS recordings (MCAP files written by msas-record): sensor calibration,
/// signature extraction and the localization benchmark, neighbouring-train disturbances,
/// a track network from OpenStreetMap, the magnetic map of a track network and the tracker
/// on it, export to Parquet or CSV.
///
/// Exit status: 0 done; 1 an error (one line says what), nothing written in place of the
/// output; 2 a usage error (unknown option, missing or malformed argument).
#[derive(Debug, Parser)]
#[command(name = "msas-analyze", version, about, long_about)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum MethodArg {
    /// Least squares against the reference fluxgate readings (thesis eq. 3.8).
    Reference,
    /// Ellipsoid fit from the constant field norm (no reference sensor needed).
    Ellipsoid,
}

#[derive(Debug, Subcommand)]
pub enum Command {
    /// Calibrate every magnetometer: m_real = A·m_sensor + b (thesis chapter 3).
    ///
    /// Writes OUTPUT (calibration.json) and beside it OUTPUT-stem.csv (per-sensor summary),
    /// -norm-before.svg and -norm-after.svg (thesis Figure 3.2) and -poses.svg (max error
    /// against the number of poses, Table 3.1).
    Calibrate {
        /// The recording of the calibration session.
        recording: PathBuf,
        /// Reference fluxgate readings: unix_time_s,x_ut,y_ut,z_ut, one per static pose.
        /// Without it, still periods are detected and the ellipsoid method is used.
        #[arg(long, value_name = "poses.csv")]
        reference: Option<PathBuf>,
        /// Calibration method [default: reference with --reference, else ellipsoid].
        #[arg(long, value_enum)]
        method: Option<MethodArg>,
        /// Readings averaged per pose.
        #[arg(long, default_value_t = 100)]
        readings: usize,
        /// Local field magnitude for the ellipsoid method, µT [default: from the data].
        #[arg(long)]
        field_ut: Option<f64>,
        /// Random subsets per size in the poses analysis.
        #[arg(long, default_value_t = 30)]
        draws: usize,
        /// Output file.
        #[arg(short, long, default_value = "calibration.json")]
        output: PathBuf,
        /// Write the calibration even if it makes a sensor's norm error larger than without
        /// it (which otherwise stops with exit 1: usually poses of another session).
        #[arg(long)]
        keep_worse: bool,
        /// Replace an existing OUTPUT (and its CSV, figures and report beside it).
        #[arg(long)]
        force: bool,
        /// Nothing on stderr but warnings, errors and a live view's address (no progress bar,
        /// no lines of what was written); the summary on stdout stays.
        #[arg(short, long)]
        quiet: bool,
    },
    /// Localization benchmark (thesis chapter 4): split the recording into runs from the
    /// start to the end point, build every sensor's signature, and estimate the position of
    /// every run against the reference run with L1 and cross-correlation methods.
    ///
    /// Writes DIR/localization.json and .csv (accuracy by family, method, length and
    /// threshold), DIR/estimates.csv (every estimate with its error and confidence),
    /// DIR/runs.csv, and the plots of thesis Figures 4.4–4.8 as SVG.
    Localize {
        /// The recording of the runs.
        recording: PathBuf,
        /// Calibration to apply on load.
        #[arg(long, value_name = "calibration.json")]
        calibration: Option<PathBuf>,
        /// Start point of the route.
        #[arg(long, value_name = "LAT,LON", value_parser = parse_point, allow_hyphen_values = true)]
        start: LatLon,
        /// End point of the route.
        #[arg(long, value_name = "LAT,LON", value_parser = parse_point, allow_hyphen_values = true)]
        end: LatLon,
        /// Radius around the start and end points a run must enter, m.
        #[arg(long, default_value_t = 10.0)]
        radius: f64,
        /// The reference run (from 1).
        #[arg(long, default_value_t = 1)]
        reference_run: usize,
        /// Signature lengths, m.
        #[arg(
            long,
            value_delimiter = ',',
            default_value = "5,10,15,20,25,30,35,40,45,50"
        )]
        lengths: Vec<f64>,
        /// Error thresholds, m.
        #[arg(long, value_delimiter = ',', default_value = "2.5,4")]
        thresholds: Vec<f64>,
        /// Spatial periods kept by the band-pass, m: the edges are where the gain is one half,
        /// with raised-cosine transitions of ±10 % of each edge's frequency around them.
        #[arg(long, value_delimiter = ',', default_value = "5,25", num_args = 1)]
        band: Vec<f64>,
        /// Estimates per non-reference run, the same positions for every length.
        #[arg(long, default_value_t = 100)]
        positions: usize,
        /// Step of the matching grid, m (a multiple of the 0.1 m resampling step; 0.5 takes
        /// about 60 % of the time).
        #[arg(long, default_value_t = 0.1, value_name = "M")]
        match_step: f64,
        /// Signatures from the data up to each estimated point only, as a live system sees
        /// them (the band-pass applied to what was recorded so far), instead of from the
        /// whole run.
        #[arg(long)]
        causal: bool,
        /// Keep each run's own GNSS distance instead of scaling it to the reference run's
        /// length (the scaling spreads the receiver's speed error evenly over the run; it is
        /// off with --causal, which cannot know where a run ends).
        #[arg(long)]
        no_scale: bool,
        /// The band-pass: `raised-cosine` (an FFT filter with sharp edges: nothing outside
        /// the band) or `butterworth` (2nd order, forwards and backwards, as scipy's butter +
        /// sosfiltfilt).
        #[arg(long, default_value = "raised-cosine", value_name = "SHAPE")]
        filter: String,
        /// What the signature is made of: the field norm, or one axis (x, y, z); the same
        /// option as neighbor-train's --axis (--component is the older name).
        #[arg(
            long = "axis",
            alias = "component",
            default_value = "norm",
            value_name = "norm|x|y|z"
        )]
        component: String,
        /// Leave out the sensors on the near side of a neighbouring train where it disturbs
        /// a run (a residual against the median of the other runs that fades across the
        /// array from one end), and report the accuracy with every sensor beside it.
        #[arg(long)]
        exclude_disturbed: bool,
        /// Also write the signatures behind the figures (every run, sensor and grid point) as the
        /// table DIR/signatures/recording=NAME/part-0.parquet (or .csv).
        #[arg(long, value_enum, value_name = "FORMAT")]
        export: Option<FormatArg>,
        /// Output folder.
        #[arg(short, long, default_value = "localization")]
        output: PathBuf,
        /// Replace the files of an output folder that holds anything (files this run does
        /// not write stay); without it such a folder is refused before any work.
        #[arg(long)]
        force: bool,
        /// Nothing on stderr but warnings, errors and a live view's address (no progress bar,
        /// no lines of what was written); the summary on stdout stays.
        #[arg(short, long)]
        quiet: bool,
    },
    /// Neighbouring-train disturbances (thesis chapter 5) in a recording of the array still
    /// on a platform: the thesis's filter chain on one axis, transits found as
    /// array-coherent disturbances, their peak and decay across the array, noise floors.
    ///
    /// Writes DIR/neighbor-train.json, DIR/transits.csv and the plots of thesis Figures
    /// 5.2–5.8 as SVG (norm-unfiltered, spectrum-before/after, transit-N, peaks, decay).
    NeighborTrain {
        /// The recording.
        recording: PathBuf,
        /// Calibration to apply on load.
        #[arg(long, value_name = "calibration.json")]
        calibration: Option<PathBuf>,
        /// Axis analysed: x (along the track), y or z.
        #[arg(long, default_value = "x")]
        axis: String,
        /// Traction-current frequency, Hz [default: from the recording's array configuration].
        #[arg(long)]
        traction_hz: Option<f64>,
        /// Also write the data behind the figures as tables in DIR (norm: 1 s norms; spectra:
        /// before and after filtering; filtered: each transit's filtered axis, every sample),
        /// Hive-partitioned like `export`.
        #[arg(long, value_enum, value_name = "FORMAT")]
        export: Option<FormatArg>,
        /// Output folder.
        #[arg(short, long, default_value = "neighbor-train")]
        output: PathBuf,
        /// Replace the files of an output folder that holds anything (files this run does
        /// not write stay); without it such a folder is refused before any work.
        #[arg(long)]
        force: bool,
        /// Nothing on stderr but warnings, errors and a live view's address (no progress bar,
        /// no lines of what was written); the summary on stdout stays.
        #[arg(short, long)]
        quiet: bool,
    },
    /// The magnetic map of a track network (CONTRACT §8): every survey recording placed on
    /// the tracks of tracks.geojson by map matching its GNSS fixes over the track graph, and
    /// per track every sensor's field norm against along_m (0.25 m cells), averaged over the
    /// runs once each is shifted onto their mean place, with their run-to-run spread and how
    /// far the map may lie from the true places (its placement σ: from how the runs
    /// disagree, or where no two compare, from how long the IMU alone placed them). Writes
    /// MAPDIR/map.json and MAPDIR/track-NNN.f32. From recordings, from a dataset of
    /// `place` (--placed), or from what sql/map.sql computed on one (--cells).
    #[command(group(clap::ArgGroup::new("source").required(true).args(["recordings", "placed", "cells"])))]
    Map {
        /// The survey recordings.
        #[arg(num_args = 1..)]
        recordings: Vec<PathBuf>,
        /// A dataset of `msas-analyze place` (DATASET/placed/recording=NAME/…): the same map
        /// as from its recordings given in the order of their names.
        #[arg(long, value_name = "DATASET", conflicts_with_all = ["recordings", "cells", "calibration"])]
        placed: Option<PathBuf>,
        /// The output of sql/map.sql (run by DuckDB, DataFusion, Spark SQL or Trino on a
        /// dataset of `place`), as Parquet.
        #[arg(long, value_name = "CELLS.parquet", conflicts_with_all = ["recordings", "placed", "calibration"])]
        cells: Option<PathBuf>,
        /// The network: GeoJSON LineStrings with properties.id.
        #[arg(long, value_name = "tracks.geojson")]
        tracks: PathBuf,
        /// Calibration to apply on load.
        #[arg(long, value_name = "calibration.json")]
        calibration: Option<PathBuf>,
        /// The map folder.
        #[arg(short, long, value_name = "MAPDIR")]
        output: PathBuf,
        /// Replace the files of an output folder that holds anything (files this run does
        /// not write stay); without it such a folder is refused before any work.
        #[arg(long)]
        force: bool,
        /// Nothing on stderr but warnings, errors and a live view's address (no progress bar,
        /// no lines of what was written); the summary on stdout stays.
        #[arg(short, long)]
        quiet: bool,
    },
    /// Every survey recording's samples placed on the network (CONTRACT §11), as `map`
    /// places them, for a map built elsewhere: DATASET/placed/recording=NAME/part-0.parquet
    /// (track_id, along_m, direction, sensor, norm_ut, log_time_ns, track_cells,
    /// bridge_sigma_m) and DATASET/runs/recording=NAME/part-0.parquet (the run's fixes and
    /// sensors). `map --placed DATASET`, or sql/map.sql then `map --cells`, make the map.
    Place {
        /// The survey recordings, each a partition recording=NAME (its file name).
        #[arg(required = true, num_args = 1..)]
        recordings: Vec<PathBuf>,
        /// The network: GeoJSON LineStrings with properties.id.
        #[arg(long, value_name = "tracks.geojson")]
        tracks: PathBuf,
        /// Calibration to apply on load.
        #[arg(long, value_name = "calibration.json")]
        calibration: Option<PathBuf>,
        /// The dataset folder.
        #[arg(short, long, value_name = "DATASET")]
        output: PathBuf,
        /// Replace a recording already in the dataset (its partitions, as a whole); without
        /// it such a recording is refused before any work. Other recordings are never touched.
        #[arg(long)]
        force: bool,
        /// Nothing on stderr but warnings, errors and a live view's address (no progress bar,
        /// no lines of what was written); the summary on stdout stays.
        #[arg(short, long)]
        quiet: bool,
    },
    /// Track the train on a map (CONTRACT §8): a particle filter over track, position and
    /// speed, with the IMU, the magnetic signatures and GNSS where used; causal. Writes
    /// DIR/track.csv (every 0.1 s), DIR/track.json, DIR/track.mcap (/msas/localization,
    /// /msas/track), DIR/probabilities.csv and the plots.
    Track {
        /// The recording.
        recording: PathBuf,
        /// The map folder (msas-analyze map).
        #[arg(long, value_name = "MAPDIR")]
        map: PathBuf,
        /// Calibration to apply on load.
        #[arg(long, value_name = "calibration.json")]
        calibration: Option<PathBuf>,
        /// GNSS: all (where the recording has it) or none (a cold start, GNSS only to
        /// measure the error against).
        #[arg(long, default_value = "all", value_name = "all|none")]
        gnss: String,
        /// Withhold the GNSS of Unix seconds START-END from the filter (repeatable); the
        /// error against it is in track.json.
        #[arg(long, value_name = "START_S,END_S")]
        gnss_outage: Vec<String>,
        /// Particles.
        #[arg(long, default_value_t = 1000)]
        particles: usize,
        /// Seed of the filter's random numbers.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// The tracker's settings (TOML; keys left out keep their defaults, docs/tracker.toml
        /// lists them all); track.json records every setting used.
        #[arg(long, value_name = "tracker.toml")]
        config: Option<PathBuf>,
        /// Track from this time on only (Unix s): the filter starts there knowing nothing.
        #[arg(long, value_name = "UNIX_S")]
        from_s: Option<f64>,
        /// Track up to this time only (Unix s).
        #[arg(long, value_name = "UNIX_S")]
        to_s: Option<f64>,
        /// Serve the tracker's topics (/msas/localization, /msas/track) and the recording's
        /// /gnss/fix to Foxglove while it runs, over the Foxglove WebSocket protocol on
        /// ADDR:PORT (the loopback address unless another is given).
        #[arg(
            long,
            value_name = "ADDR:PORT",
            num_args = 0..=1,
            default_missing_value = msas_live::DEFAULT_ADDRESS
        )]
        foxglove: Option<String>,
        /// With --foxglove: the recording's pace times RATE (default 1: as it was driven; 0:
        /// as fast as the tracker goes).
        #[arg(long)]
        rate: Option<f64>,
        /// Output folder.
        #[arg(short, long, default_value = "track")]
        output: PathBuf,
        /// Replace the files of an output folder that holds anything (files this run does
        /// not write stay); without it such a folder is refused before any work.
        #[arg(long)]
        force: bool,
        /// Nothing on stderr but warnings, errors and a live view's address (no progress bar,
        /// no lines of what was written); the summary on stdout stays.
        #[arg(short, long)]
        quiet: bool,
    },
    /// A track network from OpenStreetMap (CONTRACT §11): the railway=rail ways of an
    /// .osm.pbf file joined into lines between switches, written as the tracks.geojson that
    /// map and track read (CONTRACT §8), each line's id the ways it is made of (w123+w456).
    Network {
        /// The OpenStreetMap extract (.osm.pbf, e.g. from Geofabrik, or cut with osmium).
        #[arg(long, value_name = "REGION.osm.pbf")]
        osm: PathBuf,
        /// Only the ways with a node inside this box, degrees: west,south,east,north.
        #[arg(long, value_name = "W,S,E,N")]
        bbox: Option<String>,
        /// The network file to write.
        #[arg(short, long, value_name = "tracks.geojson")]
        output: PathBuf,
        /// Replace the network file if it exists (without it an existing file is refused
        /// before any work).
        #[arg(long)]
        force: bool,
        /// Nothing on stderr but warnings and errors; the summary on stdout stays.
        #[arg(short, long)]
        quiet: bool,
    },
    /// Recordings as tables for pandas, MATLAB, DuckDB or Spark (CONTRACT §10): magnetic,
    /// imu, gnss_fix, gnss_velocity, nmea, diagnostics, log, can_raw, one file per table and
    /// recording, Hive-partitioned: DIR/TABLE/recording=NAME/part-0.parquet (NAME the file
    /// name without .mcap). Other recordings of the dataset are kept, so a fleet's exports are
    /// one dataset; a recording's files appear once all of them are complete.
    Export {
        /// The recordings.
        #[arg(required = true, num_args = 1..)]
        recordings: Vec<PathBuf>,
        /// File format.
        #[arg(long, value_enum, default_value = "parquet")]
        format: FormatArg,
        /// Only the topics matching these patterns (*, ?, [..]; comma-separated or repeated),
        /// e.g. '/msas/e0[1-3]/*,/gnss/*' [default: every topic].
        #[arg(long, value_delimiter = ',', value_name = "GLOB")]
        topics: Vec<String>,
        /// Adds x_cal_ut, y_cal_ut, z_cal_ut, norm_cal_ut to the magnetic table.
        #[arg(long, value_name = "calibration.json")]
        calibration: Option<PathBuf>,
        /// The dataset folder.
        #[arg(short, long, value_name = "DIR")]
        output: PathBuf,
        /// Replace a recording already in the dataset (its partitions, as a whole); without
        /// it such a recording is refused before any work. Other recordings are never touched.
        #[arg(long)]
        force: bool,
        /// Nothing on stderr but warnings, errors and a live view's address (no progress bar,
        /// no lines of what was written); the summary on stdout stays.
        #[arg(short, long)]
        quiet: bool,
    },
}

/// Table file formats.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum FormatArg {
    /// Apache Parquet (snappy).
    Parquet,
    /// CSV with a header line.
    Csv,
}

impl FormatArg {
    /// The table crate's format.
    pub fn format(self) -> msas_table::Format {
        match self {
            FormatArg::Parquet => msas_table::Format::Parquet,
            FormatArg::Csv => msas_table::Format::Csv,
        }
    }
}

pub fn parse_point(text: &str) -> Result<LatLon, String> {
    LatLon::parse(text).ok_or_else(|| format!("{text:?} is not LAT,LON in degrees"))
}
