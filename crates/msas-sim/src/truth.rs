//! `truth.json`: what a test needs to know about a simulated capture.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use crate::array::SensorTruth;
use crate::capture::FaultTruth;

/// The ground truth of one simulated capture.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Truth {
    /// `drive`, `station` or `calibration`.
    pub scenario: String,
    /// The seed.
    pub seed: u64,
    /// `msas-sim <version>`.
    pub generator: String,
    /// UTC of the first sample (a PPS), ns.
    pub start_unix_ns: u64,
    /// Time between samples, ns.
    pub sample_period_ns: u64,
    /// Samples (SYNC pulses) in the capture.
    pub samples: u64,
    /// Every magnetometer's calibration and noise.
    pub sensors: BTreeMap<String, SensorTruth>,
    /// The local Earth field's intensity, µT.
    pub earth_field_ut: f64,
    /// What the faults did.
    pub faults: FaultTruth,
    /// Drive scenario.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub drive: Option<DriveTruth>,
    /// Station scenario.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub station: Option<StationTruth>,
    /// Calibration scenario.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub calibration: Option<CalibrationTruth>,
    /// Network scenario: the train's track and place.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub network: Option<NetworkTruth>,
}

/// A point on the Earth.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct LatLon {
    /// Degrees north.
    pub lat: f64,
    /// Degrees east.
    pub lon: f64,
}

/// One path of the route.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PathTruth {
    /// Where the path starts.
    pub start: LatLon,
    /// Where it ends.
    pub end: LatLon,
    /// Its length, m.
    pub length_m: f64,
}

/// One passage from the start to the end of a path.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunTruth {
    /// Run number, from 1.
    pub run: u32,
    /// Index of the path in `paths`.
    pub path: usize,
    /// First sample of the passage.
    pub start_index: u64,
    /// Last sample of the passage.
    pub end_index: u64,
    /// Lateral offset of the vehicle from the path centre, m (right positive).
    pub lateral_offset_m: f64,
    /// Mean speed, m/s.
    pub mean_speed_mps: f64,
}

/// Per-sample truth, column-wise (one value per SYNC pulse).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct SampleTruth {
    /// Run number, 0 when the sample is not part of a run (standing, driving back).
    pub run: Vec<u32>,
    /// Path index.
    pub path: Vec<u8>,
    /// Position along the path, m (mm resolution).
    pub s_m: Vec<f32>,
    /// Speed, m/s.
    pub speed_mps: Vec<f32>,
}

/// Truth of a drive.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DriveTruth {
    /// `car` or `train`.
    pub vehicle: String,
    /// The paths of the route (two when it forks).
    pub paths: Vec<PathTruth>,
    /// The runs, start to end, in order; passages back are not runs.
    pub runs: Vec<RunTruth>,
    /// Where the array was at every sample.
    pub samples: SampleTruth,
    /// The true (noise-free) position and speed of the array at every PPS.
    pub pps: Vec<PpsTruth>,
    /// Trains on the neighbouring track that passed the vehicle (or that it overtook).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub passing: Vec<PassingTruth>,
}

/// A train on the neighbouring track passing the vehicle during a run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PassingTruth {
    /// The run it disturbed.
    pub run: u32,
    /// First and last time some wheelset was within 10 m along the track of the array, Unix s.
    pub start_unix_s: f64,
    /// See `start_unix_s`.
    pub end_unix_s: f64,
    /// Where along the run's path the array was meanwhile, m.
    pub from_s_m: f64,
    /// See `from_s_m`.
    pub to_s_m: f64,
    /// `right` (element 11's side) or `left`.
    pub side: String,
    /// The element nearest to its track.
    pub nearest_element: u8,
    /// Its speed, m/s.
    pub speed_mps: f64,
    /// Whether it ran the vehicle's way (overtaken) rather than toward it.
    pub same_direction: bool,
    /// Largest magnitude of its noise-free field at every element, µT.
    pub peak_ut: Vec<f64>,
}

/// Where the array truly was at one PPS (what a perfect receiver would report).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PpsTruth {
    /// UTC second.
    pub utc_s: i64,
    /// Latitude, degrees.
    pub lat: f64,
    /// Longitude, degrees.
    pub lon: f64,
    /// Speed over ground, m/s.
    pub speed_mps: f64,
}

/// One neighbouring train passing the platform.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TransitTruth {
    /// When the train's noise-free field at the nearest element, through the thesis's filter
    /// chain (`msas_dsp::neighbor_train_chain`), first reaches 5 % of its largest value, Unix s.
    pub start_unix_s: f64,
    /// When it last does, Unix s.
    pub end_unix_s: f64,
    /// `left` (track on element 1's side) or `right`.
    pub side: String,
    /// The element nearest the train.
    pub nearest_element: u8,
    /// Whether it stopped in front of the array.
    pub stopped: bool,
    /// Speed while passing, m/s.
    pub speed_mps: f64,
    /// Peak |ΔB_x| of the train's field at each element, µT (noise-free, unfiltered).
    pub peak_ut: Vec<f64>,
    /// `peak_ut` over its value at the nearest element.
    pub normalized: Vec<f64>,
    /// Peak |ΔB_x| of the train's noise-free field through the thesis's filter chain at each
    /// element, µT: what the 1–5 Hz analysis can see.
    pub band_peak_ut: Vec<f64>,
    /// `band_peak_ut` over its value at the nearest element.
    pub band_normalized: Vec<f64>,
}

/// Truth of a station stay.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StationTruth {
    /// Traction-current fundamental, Hz.
    pub traction_hz: f64,
    /// Harmonics present (1 = fundamental).
    pub harmonics: Vec<u32>,
    /// Distance of each track centre from the array centre, m.
    pub track_offset_m: f64,
    /// The transits, in time order.
    pub transits: Vec<TransitTruth>,
    /// White noise of one sample, µT, per family.
    pub noise_ut: BTreeMap<String, f64>,
    /// The noise floor outside transits after the thesis's filter chain, µT, per family: the
    /// currents' filtered residual and the sensors' noise through the same filters.
    pub noise_floor_ut: BTreeMap<String, f64>,
}

/// One static pose of the calibration session.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PoseTruth {
    /// Start of the still period, Unix s.
    pub start_unix_s: f64,
    /// End of the still period, Unix s.
    pub end_unix_s: f64,
    /// The true field in the array frame, µT (what a perfect sensor reads).
    pub field_ut: [f64; 3],
}

/// Truth of a calibration session.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CalibrationTruth {
    /// The poses, in order.
    pub poses: Vec<PoseTruth>,
    /// Reference fluxgate noise, µT.
    pub reference_noise_ut: f64,
}

/// The train's place, every 0.1 s of a run (in `truth.json`).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct NetworkTruth {
    /// The run's route (`A-X-B`).
    pub route: String,
    /// `survey` or `test`.
    pub kind: String,
    /// Time of each row, Unix s.
    pub unix_time_s: Vec<f64>,
    /// The track of each row.
    pub track_id: Vec<String>,
    /// Position along that track, m.
    pub along_m: Vec<f64>,
    /// Speed, m/s.
    pub speed_mps: Vec<f64>,
    /// Whether the row is in the tunnel (no GNSS).
    pub in_tunnel: Vec<bool>,
    /// When the train passes the switch (leaves A for the crossover, or passes the point on
    /// A or B level with it), Unix s.
    pub switch_unix_s: Option<f64>,
}

impl NetworkTruth {
    /// Distance travelled at each row since the first, m (the speed's magnitude integrated:
    /// a reversal adds to it).
    pub fn travelled_m(&self) -> Vec<f64> {
        let mut travelled = 0.0;
        (0..self.unix_time_s.len())
            .map(|i| {
                if i > 0 {
                    travelled +=
                        self.speed_mps[i].abs() * (self.unix_time_s[i] - self.unix_time_s[i - 1]);
                }
                travelled
            })
            .collect()
    }

    /// How far the train had travelled when it passed the switch, m.
    pub fn switch_travelled_m(&self) -> Option<f64> {
        let at = self.switch_unix_s?;
        let i = self.unix_time_s.iter().position(|&t| t >= at)?;
        self.travelled_m().get(i).copied()
    }
}
