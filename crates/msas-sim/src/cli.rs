//! The command line, as a clap definition: the binary parses it, and `cargo xtask` makes
//! shell completions and man pages from it.
#![allow(missing_docs)]

use std::path::PathBuf;

use clap::{Parser, Subcommand};

/// Simulate the Magnetic Sensor Array System: write the controller's serial capture
/// (DIR/capture.txt, ready for msas-record), the ground truth (DIR/truth.json) and, for a
/// calibration session, the reference fluxgate readings (DIR/poses.csv).
///
/// Exit status: 0 written; 1 an error (one line says what); 2 a usage error (unknown option,
/// missing value).
#[derive(Debug, Parser)]
#[command(name = "msas-sim", version, about, long_about)]
pub struct Cli {
    #[command(subcommand)]
    pub scenario: Command,
    /// Seed of every random choice; the same seed gives the same bytes.
    #[arg(long, default_value_t = 1, global = true)]
    pub seed: u64,
    /// Faults: drop=RATE,missed-rst=N,corrupt=RATE,kinds=hex+truncate+merge+garbage+checksum+overlong,gnss-outage=START+LEN
    #[arg(long, default_value = "", global = true)]
    pub faults: String,
    /// Array configuration (JSON) [default: the shipped 11-element array].
    #[arg(long, global = true)]
    pub array: Option<PathBuf>,
    /// Output folder.
    #[arg(short, long, global = true, default_value = "sim")]
    pub output: PathBuf,
    /// Write into an output folder that is not empty (its files are replaced).
    #[arg(long, global = true)]
    pub force: bool,
    /// Nothing on stderr but warnings and errors (no progress, no summary).
    #[arg(short, long, global = true)]
    pub quiet: bool,
}

#[derive(Debug, Subcommand)]
pub enum Command {
    /// Runs over a route (thesis chapter 4): start to end, back, again.
    Drive {
        /// Runs from start to end.
        #[arg(long, default_value_t = 10)]
        runs: u32,
        /// Route length, m.
        #[arg(long, default_value_t = 360.0)]
        length_m: f64,
        /// Vehicle: car, train, or walk (a person walking the sensors at 0.5-0.9 m/s: give
        /// a short --length-m, 30-60 m).
        #[arg(long, default_value = "car")]
        vehicle: String,
        /// The magnetometers that send, comma-separated: `e06/pni` one sensor, `e06` both of
        /// an element, `pni` a family [default: all]. The IMU sends when its element does.
        #[arg(long, value_name = "LIST")]
        sensors: Option<String>,
        /// The route forks after about 130 m; every third run takes the branch.
        #[arg(long)]
        fork: bool,
        /// Trains on a neighbouring track 4 m to the right, one per run from run 2 on: every
        /// other one comes the other way, the others run the same way slowly and are
        /// overtaken.
        #[arg(long, default_value_t = 0)]
        passing_trains: u32,
        /// The kind world: runs within 0.15 m of each other, exact GNSS speed but for
        /// 0.03 m/s noise, no interference, no traffic (the knobs below still apply).
        #[arg(long)]
        ideal: bool,
        /// Spread (1 σ) of a run's lateral offset, m [default: 0.18 car, lane-keeping
        /// studies' 0.15-0.35 m and thesis §4.2.1; 0.01 train, bound to its track].
        #[arg(long, value_name = "M")]
        lateral_spread_m: Option<f64>,
        /// Spread (1 σ) of a run's GNSS speed scale error [default: 0.0015, 0.015 m/s at
        /// 10 m/s, within the u-blox M8's 0.05 m/s velocity accuracy (datasheet)].
        #[arg(long, value_name = "FRACTION")]
        speed_scale_sigma: Option<f64>,
        /// Lag of the GNSS speed behind the true speed, s [default: 0.2, the M8's navigation
        /// filter at 1 Hz (assumed)].
        #[arg(long, value_name = "S")]
        speed_latency_s: Option<f64>,
        /// Noise (1 σ) of the GNSS speed, m/s [default: 0.05, the M8's velocity accuracy
        /// (datasheet)].
        #[arg(long, value_name = "MPS")]
        speed_noise_mps: Option<f64>,
        /// RMS per axis of the environment's time-varying interference, µT, periods 0.3-20 s,
        /// mostly common to the array [default: 0.08, urban magnetic noise (assumed)].
        #[arg(long, value_name = "UT")]
        interference_ut: Option<f64>,
        /// Cars met in the other lane, per km driven [default: 8 car, a quiet road; thesis
        /// §4.2.1 names passing vehicles; 0 train].
        #[arg(long, value_name = "N")]
        vehicles_per_km: Option<f64>,
        /// RMS per axis of what each PNI alone sees, slowly varying (time constant 0.5 s: the
        /// pole's vibration, the car's currents, flicker noise), µT [default: 0.2, fitted to
        /// the thesis's single-sensor vs fused accuracy, §4.3].
        #[arg(long, value_name = "UT")]
        pni_drift_ut: Option<f64>,
        /// The same for each KMX62, µT [default: 0.35, fitted so that the KMX falls below the
        /// PNI as in thesis §4.3].
        #[arg(long, value_name = "UT")]
        kmx_drift_ut: Option<f64>,
    },
    /// The array still on a platform between two tracks (thesis chapter 5).
    Station {
        /// Length of the recording, s.
        #[arg(long, default_value_t = 1500)]
        duration_s: u64,
        /// Neighbouring trains passing.
        #[arg(long, default_value_t = 4)]
        trains: usize,
        /// RMS per axis of the environment's time-varying interference, µT (periods 0.3-20 s,
        /// mostly common to the array: stray currents, signalling, traffic; the default is
        /// fitted so that the filtered PNI floor is the thesis's 0.05 µT, §5.2; 0 is a quiet
        /// platform).
        #[arg(long, default_value_t = 0.09, value_name = "UT")]
        interference_ut: f64,
    },
    /// A railway network: tracks A and B side by side, a crossover X from A to B inside a
    /// tunnel without GNSS; survey runs (survey-grade GNSS) over every route and test runs
    /// (an ordinary receiver) through the tunnel. Writes DIR/tracks.geojson,
    /// DIR/network.json and one folder per run (DIR/survey-NN/, DIR/test-NN/: capture.txt,
    /// truth.json with the track and along_m every 0.1 s).
    Network {
        /// Length of tracks A and B, m.
        #[arg(long, default_value_t = 2500.0)]
        length_m: f64,
        /// Distance between the centre lines of A and B, m.
        #[arg(long, default_value_t = 4.0)]
        spacing_m: f64,
        /// Where the crossover leaves A, m along A.
        #[arg(long, default_value_t = 1200.0)]
        switch_m: f64,
        /// Length of the crossover, m.
        #[arg(long, default_value_t = 40.0)]
        crossover_m: f64,
        /// The tunnel (no GNSS), from and to in m along A.
        #[arg(long, default_value = "600,1900", value_name = "FROM,TO")]
        tunnel_m: String,
        /// A station throat: a second crossover Y from B back to A, its switch on B this far
        /// beyond the one where X joins B, m ("none": the one crossover).
        #[arg(long, default_value = "20", value_name = "M|none")]
        throat_m: String,
        /// Survey runs per route (A, B, A-X-B and, with a throat, B-Y-A).
        #[arg(long, default_value_t = 2)]
        survey_runs: u32,
        /// Test runs, in turn A-X-B, A, B-Y-A (A-X-B without a throat), B.
        #[arg(long, default_value_t = 4)]
        test_runs: u32,
        /// Range of the cruising speed, m/s.
        #[arg(long, default_value = "12,20", value_name = "LOW,HIGH")]
        speed_mps: String,
        /// How long each test run stops inside the tunnel, s, drawn from LOW-HIGH ("none": no
        /// stop).
        #[arg(long, default_value = "30,120", value_name = "LOW,HIGH|none")]
        stop_s: String,
        /// How far every second test run backs into the tunnel after stopping beyond its
        /// east portal, m ("none": no reversal).
        #[arg(long, default_value = "650", value_name = "M|none")]
        reversal_m: String,
        /// The trains' AC traction current, A, from standing to full load, at the array
        /// configuration's traction frequency ("none", and in the --ideal world: no traction
        /// field).
        #[arg(long, default_value = "200,1000", value_name = "LOW,HIGH|none")]
        traction_a: String,
        /// A DC line instead (1.5 or 3 kV): the trains' current, A, from standing to full
        /// load, steady, 80 % of it back in the rails (e.g. 1000,4000); replaces the AC
        /// traction.
        #[arg(long, default_value = "none", value_name = "LOW,HIGH|none")]
        dc_traction_a: String,
        /// The test runs' receiver: σ of its position error per axis, m, drawn per run from
        /// LOW-HIGH, correlated over 30-120 s, up to three times worse 100-300 m before a
        /// portal, no fix for 2-8 s after leaving the tunnel ("none": 0.25 m, white).
        #[arg(long, default_value = "1.5,3", value_name = "LOW,HIGH|none")]
        receiver_sigma_m: String,
        /// The line's steepest gradient, ‰: stretches of 300-800 m, each within ±this
        /// ("none": level).
        #[arg(long, default_value = "12.5", value_name = "PERMILLE|none")]
        grade_permille: String,
        /// The car body's lateral play, m, drawn per run from LOW-HIGH, with the wheelsets'
        /// hunting (±5 mm at 8-16 m) ("none": rigid, on the track's centre).
        #[arg(long, default_value = "0.02,0.04", value_name = "LOW,HIGH|none")]
        play_m: String,
        /// The car body's roll, degrees, drawn per run from LOW-HIGH ("none": level).
        #[arg(long, default_value = "1,2", value_name = "LOW,HIGH|none")]
        roll_deg: String,
        /// Who drives the survey runs: "other" (a measuring car: its own field and wheelset
        /// remanence, the array 2-5 cm higher and up to 2 cm aside; the test train's wheels
        /// worn by up to 4 cm) or "same" (the test train, new wheels).
        #[arg(long, default_value = "other", value_name = "other|same")]
        survey_vehicle: String,
        /// Trains passing on the other track during each test run.
        #[arg(long, default_value_t = 2, value_name = "N")]
        passing_trains: u32,
        /// Write tracks.geojson without the rails' heights (plane coordinates only, as
        /// OpenStreetMap's): a tracker must then learn the gradient from its IMU.
        #[arg(long)]
        no_heights: bool,
        /// The kind world: no interference, no sensor drift, exact GNSS speed but for noise;
        /// no traction, grade, play, roll, passing trains, other survey vehicle or ordinary
        /// receiver.
        #[arg(long)]
        ideal: bool,
    },
    /// A railway region at a real network's size: a double-track main line, two
    /// double-track branches (flat junctions), three single-track branches, stations every
    /// 4.5-6 km (a throat of two crossovers 20 m apart at each end and a passing loop),
    /// tunnels between stations; or any tracks.geojson (--tracks). Survey runs over every
    /// track, test runs over random routes through the switches, each with two stops.
    /// Writes DIR/tracks.geojson, DIR/region.json and one folder per run (as `network`).
    Region {
        /// Total length of track to generate, km.
        #[arg(long, default_value_t = 300.0)]
        km: f64,
        /// Drive over this network (CONTRACT §8 GeoJSON, e.g. from `msas-analyze network
        /// --osm`) instead of a generated one; no tunnels.
        #[arg(long, value_name = "FILE")]
        tracks: Option<std::path::PathBuf>,
        /// Passes of survey runs over every track.
        #[arg(long, default_value_t = 1)]
        survey_runs: u32,
        /// Test runs over random routes.
        #[arg(long, default_value_t = 20)]
        test_runs: u32,
        /// Length of each test run's route, km, drawn from LOW-HIGH.
        #[arg(long, default_value = "3,6", value_name = "LOW,HIGH")]
        test_km: String,
        /// Range of the test runs' cruising speed, m/s.
        #[arg(long, default_value = "10,35", value_name = "LOW,HIGH")]
        speed_mps: String,
        /// Range of the survey runs' cruising speed, m/s.
        #[arg(long, default_value = "25,35", value_name = "LOW,HIGH")]
        survey_speed_mps: String,
        /// How long each of a test run's two stops lasts, s, drawn from LOW-HIGH ("none": no
        /// stop).
        #[arg(long, default_value = "30,90", value_name = "LOW,HIGH|none")]
        stop_s: String,
        /// Write only DIR/region.json (tracks, switches, tunnels, survey routes) and
        /// DIR/tracks.geojson: no run is simulated.
        #[arg(long)]
        plan: bool,
        /// The kind world (as `network --ideal`).
        #[arg(long)]
        ideal: bool,
    },
    /// Still poses in an undisturbed field with a reference fluxgate (thesis chapter 3).
    Calibration {
        /// Number of poses.
        #[arg(long, default_value_t = 42)]
        poses: usize,
        /// Still time per pose, s.
        #[arg(long, default_value_t = 3.0)]
        still_s: f64,
        /// Turning time between poses, s.
        #[arg(long, default_value_t = 2.0)]
        turn_s: f64,
        /// The linear world: a uniform field, linear sensors without drift, so that a linear
        /// calibration undoes everything.
        #[arg(long)]
        ideal: bool,
        /// The site's field gradient, µT/m: the elements, up to 1 m from the reference
        /// fluxgate, see another field than it [default: 1.2, a yard or parking area
        /// (assumed); besides it the sensors' nonlinearity, 0.4 % PNI and 3 % KMX at 48 µT
        /// (within the datasheets' 0.5 % and ±1 % FS), and offset drift, 0.05 and 0.6 µT/min
        /// (assumed)].
        #[arg(long, value_name = "UT_PER_M")]
        gradient_ut_per_m: Option<f64>,
    },
}
