//! The magnetic map's format (CONTRACT §8), as `msas-analyze map` writes it and the tracker
//! reads it: `MAPDIR/map.json` names the tracks, the cell ([`CELL_M`]), the sensors and the
//! runs, and holds the network's geometry; `MAPDIR/track-NNN.f32` holds track NNN's cells:
//! per cell and sensor (in `map.json`'s order) the mean norm and the run-to-run spread of its
//! fine structure, µT, little-endian `f32`, NaN where no run passed. [`Map::load`] checks the
//! format's version ([`FORMAT`]), the network and every file's size before anything uses it.
//!
//! A run against a track's direction sees the track mirrored across the array: its element
//! at lateral `y` is mapped as the element at `−y` ([`mirrors`]).

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::network::Network;
use crate::sensors::SensorId;

/// Spacing of the map's cells along a track, m.
pub const CELL_M: f64 = 0.25;
/// Spacing of the placement σ along a track, m.
pub const PLACEMENT_STEP_M: f64 = 10.0;
/// The format written into `map.json`.
pub const FORMAT: &str = "msas-map 1";

/// One run in `map.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MapRun {
    /// The recording.
    pub recording: String,
    /// GNSS fixes, and how many were matched onto a track.
    pub fixes: usize,
    /// Matched fixes.
    pub matched_fixes: usize,
    /// Samples placed on the network (all sensors).
    pub samples_placed: u64,
    /// The tracks it covered, with the metres it covered of each.
    pub tracks: Vec<(String, f64)>,
}

/// One track in `map.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MapTrack {
    /// The track ID.
    pub id: String,
    /// Its length, m.
    pub length_m: f64,
    /// Cells.
    pub cells: usize,
    /// Its file in MAPDIR.
    pub file: String,
    /// Runs that passed over it.
    pub runs: usize,
    /// Share of its cells with data in every sensor, 0-1.
    pub covered: f64,
    /// How far the map's cells may lie from their true place, m: one value every
    /// [`PLACEMENT_STEP_M`] from the track's start ([`placement_sigma_m`]). Empty where
    /// fewer than two runs passed (and in maps of earlier versions): then unknown, taken as 0.
    #[serde(default)]
    pub placement_sigma_m: Vec<f64>,
}

impl MapTrack {
    /// The placement σ of the map at `along_m`, m (0 where unknown).
    pub fn placement_sigma_at(&self, along_m: f64) -> f64 {
        let k = (along_m / PLACEMENT_STEP_M).round();
        if k.is_nan() || k < 0.0 || self.placement_sigma_m.is_empty() {
            return 0.0;
        }
        let k = (k as usize).min(self.placement_sigma_m.len() - 1);
        self.placement_sigma_m[k]
    }
}

/// `map.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MapFile {
    /// [`FORMAT`].
    pub format: String,
    /// Cell spacing, m.
    pub spacing_m: f64,
    /// The sensors, `eNN/pni` …, in the order of the cells' values.
    pub sensors: Vec<String>,
    /// Lateral position of each sensor's element, m (right positive).
    pub lateral_m: Vec<f64>,
    /// The tracks.
    pub tracks: Vec<MapTrack>,
    /// The runs used.
    pub runs: Vec<MapRun>,
    /// The calibration applied, if any.
    pub calibration: Option<String>,
    /// The network (origin, tracks' geometry, switches).
    pub network: Network,
}

impl MapFile {
    /// Checks what the tracker relies on, so that no map file can make it fail later: the
    /// cell spacing, one parseable sensor name and lateral position per sensor, the tracks
    /// those of the network in its order, each with the cells its length needs and a file
    /// that is a plain name inside MAPDIR, and the network itself.
    pub fn check(&self) -> std::result::Result<(), String> {
        if self.spacing_m != CELL_M {
            return Err(format!(
                "spacing_m is {}, this version's maps have {CELL_M} m cells",
                self.spacing_m
            ));
        }
        if self.sensors.is_empty() {
            return Err("the map has no sensors".to_owned());
        }
        for name in &self.sensors {
            if SensorId::parse(name).is_none() {
                return Err(format!(
                    "sensor {name:?} is not a sensor name such as e01/pni"
                ));
            }
        }
        if self.lateral_m.len() != self.sensors.len() {
            return Err(format!(
                "{} sensors but {} lateral positions",
                self.sensors.len(),
                self.lateral_m.len()
            ));
        }
        if let Some(bad) = self
            .lateral_m
            .iter()
            .find(|v| !v.is_finite() || v.abs() > 100.0)
        {
            return Err(format!("a lateral position of {bad} m"));
        }
        self.network.check()?;
        if self.tracks.len() != self.network.tracks.len() {
            return Err(format!(
                "{} tracks with cells but {} in the network",
                self.tracks.len(),
                self.network.tracks.len()
            ));
        }
        for (t, line) in self.tracks.iter().zip(&self.network.tracks) {
            if t.id != line.id {
                return Err(format!(
                    "track {:?} has the place of the network's {:?}",
                    t.id, line.id
                ));
            }
            let cells = (line.length_m() / CELL_M).floor() as usize + 1;
            if t.cells != cells {
                return Err(format!(
                    "track {}: {} cells, its {:.2} m need {cells}",
                    t.id,
                    t.cells,
                    line.length_m()
                ));
            }
            let steps = (line.length_m() / PLACEMENT_STEP_M).floor() as usize + 1;
            let sane = t
                .placement_sigma_m
                .iter()
                .all(|v| v.is_finite() && (0.0..=1000.0).contains(v));
            if !(t.placement_sigma_m.is_empty() || t.placement_sigma_m.len() == steps) || !sane {
                return Err(format!(
                    "track {}: placement_sigma_m is not {steps} values of 0-1000 m",
                    t.id
                ));
            }
            let plain = Path::new(&t.file)
                .file_name()
                .is_some_and(|name| name == std::ffi::OsStr::new(&t.file));
            if !plain || t.file.starts_with('.') {
                return Err(format!(
                    "track {}: its file {:?} is not a file name inside the map folder",
                    t.id, t.file
                ));
            }
        }
        Ok(())
    }
}

/// A loaded map.
#[derive(Debug, Clone)]
pub struct Map {
    /// `map.json`.
    pub file: MapFile,
    /// Per track: cells × sensors mean norms, µT (NaN where none).
    pub mean: Vec<Vec<f32>>,
    /// The same layout: the run-to-run spread, µT.
    pub spread: Vec<Vec<f32>>,
}

impl Map {
    /// Loads `MAPDIR`.
    pub fn load(dir: &Path) -> Result<Self> {
        let json_path = dir.join("map.json");
        let text = std::fs::read_to_string(&json_path).map_err(|e| Error::io(&json_path, e))?;
        let mut file: MapFile = serde_json::from_str(&text).map_err(|e| {
            Error::Input(format!(
                "{}: not a map of msas-analyze map: {e}",
                json_path.display()
            ))
        })?;
        if file.format != FORMAT {
            return Err(Error::Input(format!(
                "{}: format {:?}, this version reads {FORMAT:?}",
                json_path.display(),
                file.format
            )));
        }
        file.check()
            .map_err(|what| Error::Input(format!("{}: {what}", json_path.display())))?;
        file.network.index();
        let sensors = file.sensors.len();
        let (mut mean, mut spread) = (Vec::new(), Vec::new());
        for t in &file.tracks {
            let path = dir.join(&t.file);
            let need = (t.cells.checked_mul(sensors))
                .and_then(|n| n.checked_mul(8))
                .ok_or_else(|| Error::Input(format!("{}: too many cells", json_path.display())))?;
            let size = std::fs::metadata(&path)
                .map_err(|e| Error::io(&path, e))?
                .len();
            if size != need as u64 {
                return Err(Error::Input(format!(
                    "{}: {size} bytes, {} cells of {sensors} sensors need {need}",
                    path.display(),
                    t.cells,
                )));
            }
            let bytes = std::fs::read(&path).map_err(|e| Error::io(&path, e))?;
            let values: Vec<f32> = bytes
                .chunks_exact(4)
                .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
                .collect();
            let (m, s): (Vec<f32>, Vec<f32>) = values
                .chunks_exact(2)
                .map(|pair| (pair[0], pair[1]))
                .unzip();
            mean.push(m);
            spread.push(s);
        }
        Ok(Map { file, mean, spread })
    }

    /// The map's sensors ([`Map::load`] checked that every name parses).
    pub fn sensor_ids(&self) -> Result<Vec<SensorId>> {
        (self.file.sensors.iter())
            .map(|k| {
                SensorId::parse(k)
                    .ok_or_else(|| Error::Input(format!("map sensor {k:?} is not a sensor name")))
            })
            .collect()
    }

    /// For each map sensor, the one mounted where it would be with the array turned round
    /// ([`mirrors`]): it measures that sensor's field when the train runs against the
    /// track's direction.
    pub fn mirror(&self) -> Result<Vec<Option<usize>>> {
        Ok(mirrors(&self.sensor_ids()?, &self.file.lateral_m))
    }
}

/// For each sensor, the one of the same family mounted where it would be with the array
/// turned round (the lateral offset of the other sign, within 2 cm), if the array has it.
pub fn mirrors(sensors: &[SensorId], lateral: &[f64]) -> Vec<Option<usize>> {
    (0..sensors.len())
        .map(|i| {
            (0..sensors.len()).find(|&j| {
                sensors[j].family == sensors[i].family && (lateral[j] + lateral[i]).abs() < 0.02
            })
        })
        .collect()
}
