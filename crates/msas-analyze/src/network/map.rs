//! The magnetic map of a track network (`msas-analyze map`, CONTRACT §8): every survey
//! recording placed on the network from its GNSS ([`super::placement`]), and per track the
//! field norm of every sensor (low-pass filtered per axis as the tracker filters it,
//! [`super::field`]) against `along_m` in cells of [`CELL_M`], averaged over all the
//! runs over it, with the run-to-run spread of its fine structure (the norm minus its 25 m
//! moving mean) as the map's uncertainty.
//!
//! A run against a track's direction sees the track mirrored across the array: its element
//! at lateral `y` is mapped as the element at `−y` (skipped when the array has none there).
//!
//! `MAPDIR/map.json` names the tracks, the cell, the sensors and the runs, and holds the
//! network's geometry; `MAPDIR/track-NNN.f32` holds track NNN's cells: per cell and sensor
//! (in `map.json`'s order) the mean norm and its spread, µT, little-endian `f32`, NaN where no
//! run passed.

use std::io::{Read, Seek, SeekFrom, Write};
use std::path::PathBuf;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;

use super::field::FieldFilter;
use super::placement::{Motion, Timeline};
use super::Network;
use crate::core::calfile::CalibrationFile;
use crate::core::kinds::SensorId;
use crate::core::output::OutputDir;
use crate::core::samples::{open_recording, require_magnetometers, SampleDecoder};
use crate::core::spill::SpillQueue;
use crate::error::{Error, Result};
use msas_table::Array as _;
pub use msas_track::map::{
    mirrors, Map, MapFile, MapRun, MapTrack, CELL_M, FORMAT, PLACEMENT_STEP_M,
};

/// Length of the stretch over which one run's fine structure is aligned with the others', m.
const ALIGN_WINDOW_M: f64 = 40.0;
/// The largest shift the alignment tries, m.
const ALIGN_MAX_SHIFT_M: f64 = 6.0;
/// How much the placement σ that [`super::placement::Timeline::imu_sigma_m`] models weighs
/// beside the runs' measured disagreement, in runs: with two runs aligned in a tunnel the
/// measured variance rests on one difference (a χ² of one degree of freedom: a third of the
/// time under a tenth of the truth), and survey runs that entered from the same portal at
/// the same pace err alike; with ten, the measurement speaks.
const MODEL_WEIGHT_RUNS: f64 = 2.0;
/// The placement variance is averaged over this many metres either side (with two runs a
/// single window's estimate rests on one difference).
const PLACEMENT_SMOOTH_M: f64 = 60.0;
/// Length of the moving mean that the spread is taken around, m.
const DETAIL_M: f64 = 25.0;
/// Gaps in a run's cells up to this long are interpolated, m.
const FILL_M: f64 = 2.0;
/// The map-matching's GNSS position noise, m (1 σ).
pub const GNSS_SIGMA_M: f64 = 1.0;
/// A fix farther than this from every track is not on the network, m (the tracker's
/// `GNSS_OFF_NETWORK_M`).
pub const ON_NETWORK_M: f64 = 30.0;

/// What `map` is asked.
#[derive(Debug, Clone)]
pub struct MapOptions {
    /// The survey recordings.
    pub recordings: Vec<PathBuf>,
    /// `tracks.geojson`.
    pub tracks: PathBuf,
    /// Calibration to apply.
    pub calibration: Option<PathBuf>,
    /// Output folder.
    pub output: PathBuf,
    /// What to do when the output exists already (`--force`: replace it).
    pub existing: msas_output::Existing,
}

/// What `map` did.
#[derive(Debug, Clone)]
pub struct MapSummary {
    /// `map.json`.
    pub file: MapFile,
    /// Warnings (a recording that matched nothing, a track no run covered).
    pub warnings: Vec<String>,
}

/// What fixes a map's layout: the network, the sensors whose cells it holds (those of the
/// first recording, in its order), where their elements sit across the array, and so which
/// element a run against a track's direction maps each onto.
#[derive(Debug, Clone)]
pub struct Layout {
    /// The network.
    pub network: Network,
    /// The map's sensors, in the order of the cells' values.
    pub sensors: Vec<SensorId>,
    /// Each sensor's lateral position, m (right positive).
    pub lateral_m: Vec<f64>,
    mirror: Vec<Option<usize>>,
    pni: Vec<bool>,
    /// Cells per track.
    cells: Vec<usize>,
}

impl Layout {
    /// The layout of a map of `network` with these sensors.
    pub fn new(network: Network, sensors: Vec<SensorId>, lateral_m: Vec<f64>) -> Self {
        let mirror = mirrors(&sensors, &lateral_m);
        let pni = sensors
            .iter()
            .map(|s| s.family == crate::core::kinds::Family::Pni)
            .collect();
        let cells = network
            .tracks
            .iter()
            .map(|t| (t.length_m() / CELL_M).floor() as usize + 1)
            .collect();
        Layout {
            network,
            sensors,
            lateral_m,
            mirror,
            pni,
            cells,
        }
    }

    /// The map sensor a sample of `sensor` counts for, run in `direction` (+1 along the
    /// track, −1 against it: the element across the array), None where the map has none.
    pub fn map_sensor(&self, sensor: SensorId, direction: f64) -> Option<usize> {
        let own = self.sensors.iter().position(|&s| s == sensor)?;
        if direction > 0.0 {
            Some(own)
        } else {
            self.mirror[own]
        }
    }
}

/// One sample placed on the network: what `place` writes per row and `map` sums per cell.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlacedSample {
    /// Track index in the network.
    pub track: usize,
    /// Arc length, m.
    pub along_m: f64,
    /// +1 when the run went along the track's direction, −1 against it.
    pub direction: f64,
    /// The sensor that measured it.
    pub sensor: SensorId,
    /// The norm of its low-pass filtered field, µT.
    pub norm_ut: f64,
    /// Its time, dated by the filter's centre, ns.
    pub log_time_ns: u64,
    /// How far the IMU alone may have misplaced it where the run had no GNSS, m (None where
    /// it was not bridged, [`super::placement::Timeline::imu_sigma_m`]).
    pub imu_sigma_m: Option<f64>,
}

/// What one placed recording says of itself besides its samples.
#[derive(Debug, Clone, PartialEq)]
pub struct PlacedRun {
    /// The recording, as given.
    pub recording: String,
    /// Its GNSS fixes.
    pub fixes: usize,
    /// Those matched onto a track.
    pub matched_fixes: usize,
    /// Its magnetometers, in the recording's order.
    pub sensors: Vec<SensorId>,
    /// Their lateral positions, m.
    pub lateral_m: Vec<f64>,
}

/// The sensors' lateral positions from the recording's array configuration (the default
/// array's when it has none).
pub(crate) fn lateral_positions(
    recording: &mut msas_mcap::Recording,
    sensors: &[SensorId],
) -> Result<Vec<f64>> {
    let config = recording.array_config()?.unwrap_or_default();
    Ok(sensors
        .iter()
        .map(|s| config.lateral_position_m(s.element).unwrap_or(f64::NAN))
        .collect())
}

/// Places one survey recording on `network` (its GNSS fixes map-matched over the track
/// graph, [`super::placement`]) and hands every sample's filtered norm, placed, to `emit` in
/// time order. A recording none of whose fixes lies on the network is refused.
pub fn place_recording(
    network: &Network,
    tracks_name: &str,
    path: &std::path::Path,
    calibration: Option<&CalibrationFile>,
    scratch_dir: &std::path::Path,
    emit: &mut dyn FnMut(&PlacedSample),
) -> Result<PlacedRun> {
    let mut recording = open_recording(path)?;
    let here = require_magnetometers(&recording, path)?;
    let lateral_m = lateral_positions(&mut recording, &here)?;
    // The same low-pass as the tracker's, at every sample: the traction current out before
    // the norm, each norm dated by its filter's centre.
    let array = recording.array_config()?.unwrap_or_default();
    let mut field = FieldFilter::new(here.len(), &array, 1)?;
    // One pass over the motion's topics and the magnetometers' (each chunk decompressed
    // once): the filtered norms wait in a queue until the whole run's GNSS has placed it.
    let mut decoder = SampleDecoder::new(&here, calibration);
    let mut topics = decoder.topics().to_vec();
    topics.extend(Motion::topics(&recording));
    let refs: Vec<&str> = topics.iter().map(String::as_str).collect();
    let mut motion = Motion::default();
    let mut norms = SpillQueue::new(scratch_dir);
    let mut messages = recording.raw_messages(&refs)?;
    while let Some(m) = messages.next_raw()? {
        match decoder.sensor_of(&m) {
            Some(i) => {
                let b = decoder.field(path, i, &m)?;
                if let Some((t, norm)) = field.push(i, m.log_time_ns, b) {
                    // At most a few dozen sensors: their numbers fit.
                    norms.push((t, i as u16, norm))?;
                }
            }
            None => motion.take(path, &m)?,
        }
    }
    drop(messages);
    // A run none of whose fixes lies on the network is not a survey of it: refused, rather
    // than placed on the nearest track it never drove.
    let on_network = (motion.fixes.iter())
        .filter(|(_, f)| network.nearest_track_m(network.to_plane(*f)) <= ON_NETWORK_M)
        .count();
    if on_network == 0 {
        return Err(Error::Input(format!(
            "{}: none of its {} GNSS fixes lies within {ON_NETWORK_M} m of a track of \
             {tracks_name}: not a survey of this network",
            path.display(),
            motion.fixes.len(),
        )));
    }
    let timeline = Timeline::new(network, &motion, GNSS_SIGMA_M);
    norms.drain(&mut |(t, i, norm)| {
        let Some(at) = timeline.at(t) else {
            return;
        };
        emit(&PlacedSample {
            track: at.track,
            along_m: at.along_m,
            direction: at.dir,
            sensor: here[usize::from(i)],
            norm_ut: norm,
            log_time_ns: t,
            imu_sigma_m: timeline.imu_sigma_m(t),
        });
    })?;
    Ok(PlacedRun {
        recording: path.display().to_string(),
        fixes: motion.fixes.len(),
        matched_fixes: timeline.matched.len(),
        sensors: here,
        lateral_m,
    })
}

/// One run's cells on one track: sum and count per cell and sensor.
struct RunCells {
    sum: Vec<f64>,
    count: Vec<u32>,
}

/// One run's placed samples summed per track, cell and map sensor: only for the tracks it
/// passed (a run covers a few of a large network's tracks), so that what a run in flight
/// holds is its own length's, not the network's.
struct RunCollector {
    /// Per track the run passed, its cells, and per placement step the largest σ of the
    /// run's placement by the IMU.
    run: Vec<Option<(RunCells, Vec<f32>)>>,
    placed: u64,
}

impl RunCollector {
    fn new(layout: &Layout) -> Self {
        RunCollector {
            run: (0..layout.cells.len()).map(|_| None).collect(),
            placed: 0,
        }
    }

    fn add(&mut self, layout: &Layout, p: &PlacedSample) {
        let Some(sensor) = layout.map_sensor(p.sensor, p.direction) else {
            return;
        };
        let n_sensors = layout.sensors.len();
        let cell = (p.along_m / CELL_M).round() as usize;
        let Some(slot) = self.run.get_mut(p.track) else {
            return;
        };
        let (track, bridged) = slot.get_or_insert_with(|| {
            let cells = layout.cells[p.track];
            let steps = (layout.network.tracks[p.track].length_m() / PLACEMENT_STEP_M).floor();
            (
                RunCells {
                    sum: vec![0.0; cells * n_sensors],
                    count: vec![0; cells * n_sensors],
                },
                vec![f32::NAN; steps as usize + 1],
            )
        });
        if cell * n_sensors >= track.sum.len() {
            return;
        }
        let slot = cell * n_sensors + sensor;
        track.sum[slot] += p.norm_ut;
        track.count[slot] += 1;
        self.placed += 1;
        if sensor == 0 {
            let step = (p.along_m / PLACEMENT_STEP_M).round().max(0.0) as usize;
            if let (Some(b), Some(g)) = (bridged.get_mut(step), p.imu_sigma_m) {
                *b = if b.is_nan() {
                    g as f32
                } else {
                    b.max(g as f32)
                };
            }
        }
    }
}

/// The map's accumulators for one track.
struct TrackSums {
    /// Σ of the runs' cell means.
    mean: Vec<f64>,
    /// Σ and Σ² of the runs' fine structure.
    detail: Vec<f64>,
    detail2: Vec<f64>,
    /// Runs per cell and sensor.
    runs: Vec<u32>,
}

/// Where a run's data of one track wait in the scratch file (little-endian f32): the cells
/// (from, to) its filled profiles cover and their offset (every sensor's over those cells),
/// and the offsets of its fine structure summed over the PNI sensors (every cell of the
/// track, NaN where any is missing: what the placement σ aligns) and of its bridged σ (every
/// placement step).
#[derive(Debug, Clone, Copy)]
struct Spilled {
    lo: usize,
    hi: usize,
    profiles: u64,
    align: u64,
    bridged: u64,
}

/// What the runs leave until every run is in, in a scratch file beside the map (removed
/// when dropped), so that memory does not grow with the hours mapped: per track, where each
/// run's data wait ([`Spilled`]).
///
/// Each entry carries its run's number: the runs are taken in that order whichever thread
/// placed them first, so that a map is the same bit for bit from the same runs.
struct Pending {
    spilled: Vec<Vec<(usize, Spilled)>>,
    scratch: std::fs::File,
    end: u64,
    runs_over: Vec<usize>,
    runs: Vec<(usize, MapRun)>,
}

/// Appends `values` to `bytes` as little-endian f32.
fn put_f32s(bytes: &mut Vec<u8>, values: impl IntoIterator<Item = f32>) {
    for v in values {
        bytes.extend_from_slice(&v.to_le_bytes());
    }
}

/// `count` little-endian f32 at `offset` of the scratch file.
fn read_f32s(scratch: &mut std::fs::File, offset: u64, count: usize) -> Result<Vec<f32>> {
    let mut bytes = vec![0u8; count * 4];
    scratch
        .seek(SeekFrom::Start(offset))
        .and_then(|_| scratch.read_exact(&mut bytes))
        .map_err(|e| Error::Data(format!("the map's scratch file: {e}")))?;
    Ok(bytes
        .chunks_exact(4)
        .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
        .collect())
}

/// Builds a map from runs handed to it one at a time (by any number of threads).
struct MapBuilder<'a> {
    layout: &'a Layout,
    pending: Mutex<Pending>,
    /// Where scratch files go: beside the map.
    scratch_dir: PathBuf,
}

impl<'a> MapBuilder<'a> {
    fn scratch_dir(&self) -> &std::path::Path {
        &self.scratch_dir
    }

    fn new(layout: &'a Layout, output: &std::path::Path) -> Result<Self> {
        let scratch_dir = match output.parent() {
            Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
            _ => PathBuf::from("."),
        };
        let scratch =
            tempfile::tempfile_in(&scratch_dir).map_err(|e| Error::io(&scratch_dir, e))?;
        let tracks = layout.cells.len();
        Ok(MapBuilder {
            layout,
            scratch_dir: scratch_dir.clone(),
            pending: Mutex::new(Pending {
                spilled: vec![Vec::new(); tracks],
                scratch,
                end: 0,
                runs_over: vec![0; tracks],
                runs: Vec::new(),
            }),
        })
    }

    /// Adds run number `k` (its place in the map's list of runs).
    fn add_run(&self, k: usize, collector: RunCollector, run: &PlacedRun) -> Result<()> {
        let layout = self.layout;
        let n_sensors = layout.sensors.len();
        let RunCollector {
            run: cells_of,
            placed,
        } = collector;
        let mut pending = self
            .pending
            .lock()
            .map_err(|_| Error::Data("a map thread failed".into()))?;
        let pending = &mut *pending;
        let mut covered = Vec::new();
        for (t, passed_track) in cells_of.iter().enumerate() {
            let Some((cells_run, bridged)) = passed_track else {
                continue;
            };
            let n_cells = layout.cells[t];
            let mut any = 0usize;
            let mut align = vec![0f32; n_cells];
            // The cells the run passed (gaps are filled only between them).
            let passed = |c: &usize| {
                cells_run.count[c * n_sensors..(c + 1) * n_sensors]
                    .iter()
                    .any(|&k| k > 0)
            };
            let lo = (0..n_cells).find(passed).unwrap_or(0);
            let hi = (lo..n_cells).rev().find(passed).map_or(lo, |c| c + 1);
            let mut bytes = Vec::with_capacity((hi - lo) * n_sensors * 4);
            for (s, &is_pni) in layout.pni.iter().enumerate() {
                let profile: Vec<f64> = (0..n_cells)
                    .map(|c| {
                        let slot = c * n_sensors + s;
                        if cells_run.count[slot] > 0 {
                            cells_run.sum[slot] / f64::from(cells_run.count[slot])
                        } else {
                            f64::NAN
                        }
                    })
                    .collect();
                let profile = fill_gaps(&profile, (FILL_M / CELL_M) as usize);
                let detail = detail(&profile, (DETAIL_M / CELL_M) as usize);
                if is_pni {
                    for (a, d) in align.iter_mut().zip(&detail) {
                        *a += *d as f32;
                    }
                }
                let with = (0..n_cells)
                    .filter(|&c| profile[c].is_finite() && detail[c].is_finite())
                    .count();
                any = any.max(with);
                put_f32s(&mut bytes, profile[lo..hi].iter().map(|v| *v as f32));
            }
            if any > 0 {
                // The run's data wait on disk until every run is in: where it goes in the
                // map depends on the others (co-registration).
                let at = pending.end;
                let align_at = at + bytes.len() as u64;
                put_f32s(&mut bytes, align);
                let bridged_at = at + bytes.len() as u64;
                put_f32s(&mut bytes, bridged.iter().copied());
                pending
                    .scratch
                    .write_all(&bytes)
                    .map_err(|e| Error::Data(format!("the map's scratch file: {e}")))?;
                pending.spilled[t].push((
                    k,
                    Spilled {
                        lo,
                        hi,
                        profiles: at,
                        align: align_at,
                        bridged: bridged_at,
                    },
                ));
                pending.end += bytes.len() as u64;
                pending.runs_over[t] += 1;
                covered.push((layout.network.tracks[t].id.clone(), any as f64 * CELL_M));
            }
        }
        pending.runs.push((
            k,
            MapRun {
                recording: run.recording.clone(),
                fixes: run.fixes,
                matched_fixes: run.matched_fixes,
                samples_placed: placed,
                tracks: covered,
            },
        ));
        Ok(())
    }

    /// Co-registers the runs, averages them and writes `MAPDIR`.
    fn finish(
        self,
        output: &std::path::Path,
        existing: msas_output::Existing,
        calibration: Option<String>,
    ) -> Result<MapSummary> {
        let layout = self.layout;
        let n_sensors = layout.sensors.len();
        let Pending {
            spilled,
            mut scratch,
            runs_over,
            mut runs,
            ..
        } = self
            .pending
            .into_inner()
            .map_err(|_| Error::Data("a map thread failed".into()))?;
        let spilled: Vec<Vec<Spilled>> = (spilled.into_iter())
            .map(|mut per_run| {
                per_run.sort_by_key(|(k, _)| *k);
                per_run.into_iter().map(|(_, v)| v).collect()
            })
            .collect();
        runs.sort_by_key(|(k, _)| *k);
        let runs: Vec<MapRun> = runs.into_iter().map(|(_, r)| r).collect();
        let mut out = OutputDir::create(output, existing)?;
        let mut tracks = Vec::new();
        // One track at a time: its runs read back, co-registered, averaged and written.
        for (t, spilled) in spilled.iter().enumerate() {
            let n_cells = layout.cells[t];
            let length_m = layout.network.tracks[t].length_m();
            let steps = (length_m / PLACEMENT_STEP_M).floor() as usize + 1;
            let mut profiles = Vec::with_capacity(spilled.len());
            let mut bridges = Vec::with_capacity(spilled.len());
            for sp in spilled {
                profiles.push(read_f32s(&mut scratch, sp.align, n_cells)?);
                bridges.push(read_f32s(&mut scratch, sp.bridged, steps)?);
            }
            // Each run's shift against the others: what co-registers the runs and what the
            // placement σ is measured from.
            let run_shifts = run_shifts_m(&profiles, length_m);
            drop(profiles);
            let shifts = co_registration_m(&run_shifts);
            let mut acc = TrackSums {
                mean: vec![0.0; n_cells * n_sensors],
                detail: vec![0.0; n_cells * n_sensors],
                detail2: vec![0.0; n_cells * n_sensors],
                runs: vec![0; n_cells * n_sensors],
            };
            for (sp, shift_m) in spilled.iter().zip(&shifts) {
                let (lo, hi) = (sp.lo, sp.hi);
                let values = read_f32s(&mut scratch, sp.profiles, (hi - lo) * n_sensors)?;
                for s in 0..n_sensors {
                    let mut profile = vec![f32::NAN; n_cells];
                    profile[lo..hi].copy_from_slice(&values[s * (hi - lo)..(s + 1) * (hi - lo)]);
                    let profile = shifted(&profile, shift_m);
                    let detail = detail(&profile, (DETAIL_M / CELL_M) as usize);
                    for c in 0..n_cells {
                        if profile[c].is_finite() && detail[c].is_finite() {
                            let slot = c * n_sensors + s;
                            acc.mean[slot] += profile[c];
                            acc.detail[slot] += detail[c];
                            acc.detail2[slot] += detail[c] * detail[c];
                            acc.runs[slot] += 1;
                        }
                    }
                }
            }
            let mut cells = Vec::with_capacity(n_cells * n_sensors);
            for slot in 0..n_cells * n_sensors {
                let n = f64::from(acc.runs[slot]);
                cells.push(if n > 0.0 {
                    let m = acc.detail[slot] / n;
                    let var = (acc.detail2[slot] / n - m * m).max(0.0) * n / (n - 1.0).max(1.0);
                    (
                        acc.mean[slot] / n,
                        if n >= 2.0 { var.sqrt() } else { f64::NAN },
                    )
                } else {
                    (f64::NAN, f64::NAN)
                });
            }
            drop(acc);
            let placement = placement_sigma_m(&run_shifts, &bridges, length_m);
            tracks.push(write_track(
                &mut out,
                layout,
                t,
                &cells,
                runs_over[t],
                placement,
            )?);
        }
        finish_map(out, layout, tracks, runs, calibration)
    }
}

/// Writes track `t`'s cells (per cell and sensor the mean and spread, µT, NaN where no run
/// passed) as `track-NNN.f32`, and says what `map.json` holds of it.
fn write_track(
    out: &mut OutputDir,
    layout: &Layout,
    t: usize,
    cells: &[(f64, f64)],
    runs: usize,
    placement_sigma_m: Vec<f64>,
) -> Result<MapTrack> {
    let n_sensors = layout.sensors.len();
    let n_cells = layout.cells[t];
    let mut bytes = Vec::with_capacity(n_cells * n_sensors * 8);
    for (mean, spread) in cells {
        bytes.extend_from_slice(&(*mean as f32).to_le_bytes());
        bytes.extend_from_slice(&(*spread as f32).to_le_bytes());
    }
    let full = cells
        .chunks(n_sensors.max(1))
        .filter(|c| c.iter().all(|(m, _)| !m.is_nan()))
        .count();
    let file = format!("track-{t:03}.f32");
    out.write_bytes(&file, &bytes)?;
    Ok(MapTrack {
        id: layout.network.tracks[t].id.clone(),
        length_m: layout.network.tracks[t].length_m(),
        cells: n_cells,
        file,
        runs,
        covered: full as f64 / n_cells.max(1) as f64,
        placement_sigma_m,
    })
}

/// Writes `map.json` and closes `MAPDIR`, with the warnings of runs and tracks that the map
/// lacks.
fn finish_map(
    mut out: OutputDir,
    layout: &Layout,
    tracks: Vec<MapTrack>,
    runs: Vec<MapRun>,
    calibration: Option<String>,
) -> Result<MapSummary> {
    let mut warnings = Vec::new();
    for r in &runs {
        if r.matched_fixes == 0 {
            warnings.push(format!(
                "{}: none of its {} GNSS fixes lies within {} m of a track: not in the map",
                r.recording,
                r.fixes,
                super::placement::CANDIDATE_M
            ));
        }
    }
    for t in &tracks {
        if t.runs == 0 {
            warnings.push(format!(
                "track {}: no run passed over it; it has no signature",
                t.id
            ));
        }
    }
    let file = MapFile {
        format: FORMAT.to_owned(),
        spacing_m: CELL_M,
        sensors: layout.sensors.iter().map(|s| s.key()).collect(),
        lateral_m: layout.lateral_m.clone(),
        tracks,
        runs,
        calibration,
        network: layout.network.clone(),
    };
    let json = serde_json::to_string(&file).map_err(|e| Error::Data(e.to_string()))?;
    out.write("map.json", &(json + "\n"))?;
    out.finish()?;
    Ok(MapSummary { file, warnings })
}

/// Reads and checks `tracks.geojson`.
pub fn read_network(tracks: &std::path::Path) -> Result<Network> {
    let text = std::fs::read_to_string(tracks).map_err(|e| Error::io(tracks, e))?;
    Ok(Network::from_geojson(&text, &tracks.display().to_string())?)
}

/// Runs `work` on two threads (every core of the machines the analyses are sized for), the
/// first error kept.
pub(crate) fn on_two_threads(work: &(dyn Fn() -> Result<()> + Sync)) -> Result<()> {
    let (a, b) = std::thread::scope(|scope| {
        let other = scope.spawn(work);
        let a = work();
        let b = other
            .join()
            .unwrap_or_else(|_| Err(Error::Data("a worker thread panicked".to_owned())));
        (a, b)
    });
    a.and(b)
}

/// Builds the map; `progress(recordings done, of)`.
pub fn build_map(
    options: &MapOptions,
    progress: &(dyn Fn(usize, usize) + Sync),
) -> Result<MapSummary> {
    msas_output::check(&options.output, options.existing)?;
    let network = read_network(&options.tracks)?;
    if options.recordings.is_empty() {
        return Err(Error::Input("no survey recordings given".to_owned()));
    }
    // The sensors and array of the first recording fix the map's layout.
    let mut first = open_recording(&options.recordings[0])?;
    let sensors = require_magnetometers(&first, &options.recordings[0])?;
    let lateral = lateral_positions(&mut first, &sensors)?;
    drop(first);
    let calibration = CalibrationFile::load_checked(options.calibration.as_deref(), &sensors)?;
    let layout = Layout::new(network, sensors, lateral);
    let builder = MapBuilder::new(&layout, &options.output)?;
    let next = AtomicUsize::new(0);
    let done = AtomicUsize::new(0);
    let total = options.recordings.len();
    let tracks_name = options.tracks.display().to_string();
    on_two_threads(&|| loop {
        let k = next.fetch_add(1, Ordering::Relaxed);
        let Some(path) = options.recordings.get(k) else {
            return Ok(());
        };
        let mut collector = RunCollector::new(&layout);
        let run = place_recording(
            &layout.network,
            &tracks_name,
            path,
            calibration.as_ref(),
            builder.scratch_dir(),
            &mut |p| collector.add(&layout, p),
        )?;
        builder.add_run(k, collector, &run)?;
        progress(done.fetch_add(1, Ordering::Relaxed) + 1, total);
    })?;
    builder.finish(
        &options.output,
        options.existing,
        options
            .calibration
            .as_ref()
            .map(|p| p.display().to_string()),
    )
}

/// The partitions of table `table` in `dataset` (`DATASET/TABLE/recording=NAME`), by name.
fn partitions(dataset: &std::path::Path, table: &str) -> Result<Vec<(String, PathBuf)>> {
    let dir = dataset.join(table);
    let entries = std::fs::read_dir(&dir).map_err(|e| {
        Error::Input(format!(
            "{}: {e}: not a dataset of msas-analyze place",
            dir.display()
        ))
    })?;
    let mut out = Vec::new();
    for entry in entries {
        let entry = entry.map_err(|e| Error::io(&dir, e))?;
        let name = entry.file_name().to_string_lossy().into_owned();
        if let Some(recording) = name.strip_prefix("recording=") {
            if entry.path().is_dir() {
                out.push((recording.to_owned(), entry.path()));
            }
        }
    }
    out.sort();
    if out.is_empty() {
        return Err(Error::Input(format!(
            "{} holds no recording=NAME partition: not a dataset of msas-analyze place",
            dir.display()
        )));
    }
    Ok(out)
}

/// A partition's Parquet part files, in their order (`part-0`, `part-1`, …).
fn part_files(partition: &std::path::Path) -> Result<Vec<PathBuf>> {
    let mut parts = Vec::new();
    for entry in std::fs::read_dir(partition).map_err(|e| Error::io(partition, e))? {
        let path = entry.map_err(|e| Error::io(partition, e))?.path();
        let number = (path.file_name().and_then(|n| n.to_str()))
            .and_then(|n| n.strip_prefix("part-"))
            .and_then(|n| n.strip_suffix(".parquet"))
            .and_then(|n| n.parse::<u64>().ok());
        if let Some(n) = number {
            parts.push((n, path));
        }
    }
    parts.sort();
    if parts.is_empty() {
        return Err(Error::Input(format!(
            "{}: no part-N.parquet in it",
            partition.display()
        )));
    }
    Ok(parts.into_iter().map(|(_, p)| p).collect())
}

fn table_error(e: msas_table::Error) -> Error {
    Error::Input(e.to_string())
}

/// A sensor's name as the map's tables hold it.
fn sensor_named(key: &str, file: &std::path::Path) -> Result<SensorId> {
    SensorId::parse(key).ok_or_else(|| {
        Error::Input(format!(
            "{}: {key:?} is not a sensor name such as e01/pni",
            file.display()
        ))
    })
}

/// One placed recording's run table: its facts and its sensors, with the calibration named.
fn read_placed_run(partition: &std::path::Path) -> Result<(PlacedRun, Option<String>)> {
    let mut run = PlacedRun {
        recording: String::new(),
        fixes: 0,
        matched_fixes: 0,
        sensors: Vec::new(),
        lateral_m: Vec::new(),
    };
    let mut calibration = None;
    let mut sensors = Vec::new();
    for file in part_files(partition)? {
        for batch in msas_table::TableReader::open(&file).map_err(table_error)? {
            let batch = batch.map_err(table_error)?;
            let path = batch.strs("path").map_err(table_error)?;
            let fixes = batch.i64s("fixes").map_err(table_error)?;
            let matched = batch.i64s("matched_fixes").map_err(table_error)?;
            let cal = batch.strs("calibration").map_err(table_error)?;
            let sensor = batch.strs("sensor").map_err(table_error)?;
            let index = batch.i64s("sensor_index").map_err(table_error)?;
            let lateral = batch.f64s("lateral_m").map_err(table_error)?;
            for i in 0..batch.rows() {
                run.recording = path.value(i).to_owned();
                run.fixes = fixes.value(i).max(0) as usize;
                run.matched_fixes = matched.value(i).max(0) as usize;
                calibration = Some(cal.value(i).to_owned()).filter(|c| !c.is_empty());
                let lateral = if lateral.is_null(i) {
                    f64::NAN
                } else {
                    lateral.value(i)
                };
                sensors.push((
                    index.value(i),
                    sensor_named(sensor.value(i), &file)?,
                    lateral,
                ));
            }
        }
    }
    sensors.sort_by_key(|(i, _, _)| *i);
    if sensors.is_empty() {
        return Err(Error::Input(format!(
            "{}: no sensor in its run table",
            partition.display()
        )));
    }
    run.sensors = sensors.iter().map(|(_, s, _)| *s).collect();
    run.lateral_m = sensors.iter().map(|(_, _, l)| *l).collect();
    Ok((run, calibration))
}

/// The map from a dataset of `place` (CONTRACT §11): the same map as [`build_map`] of the
/// same recordings given in the order of their names; `progress(recordings done, of)`.
pub fn build_map_placed(
    dataset: &std::path::Path,
    tracks: &std::path::Path,
    output: &std::path::Path,
    existing: msas_output::Existing,
    progress: &(dyn Fn(usize, usize) + Sync),
) -> Result<MapSummary> {
    msas_output::check(output, existing)?;
    let network = read_network(tracks)?;
    let placed = partitions(dataset, super::place::PLACED)?;
    let mut runs = Vec::new();
    for (name, _) in &placed {
        let partition = dataset
            .join(super::place::RUNS)
            .join(format!("recording={name}"));
        runs.push(read_placed_run(&partition)?);
    }
    // The first recording fixes the map's layout, as in `map REC…`.
    let (first, calibration) = (runs[0].0.clone(), runs[0].1.clone());
    let layout = Layout::new(network, first.sensors, first.lateral_m);
    let track_index: std::collections::HashMap<&str, usize> = (layout.network.tracks.iter())
        .enumerate()
        .map(|(i, t)| (t.id.as_str(), i))
        .collect();
    let builder = MapBuilder::new(&layout, output)?;
    let next = AtomicUsize::new(0);
    let done = AtomicUsize::new(0);
    on_two_threads(&|| loop {
        let k = next.fetch_add(1, Ordering::Relaxed);
        let (Some((_, partition)), Some((run, _))) = (placed.get(k), runs.get(k)) else {
            return Ok(());
        };
        let mut collector = RunCollector::new(&layout);
        // The sensors' names, parsed once each.
        let mut known: Vec<(String, SensorId)> = Vec::new();
        for file in part_files(partition)? {
            for batch in msas_table::TableReader::open(&file).map_err(table_error)? {
                let batch = batch.map_err(table_error)?;
                let track = batch.strs("track_id").map_err(table_error)?;
                let along = batch.f64s("along_m").map_err(table_error)?;
                let direction = batch.i64s("direction").map_err(table_error)?;
                let sensor = batch.strs("sensor").map_err(table_error)?;
                let norm = batch.f64s("norm_ut").map_err(table_error)?;
                let time = batch.i64s("log_time_ns").map_err(table_error)?;
                let bridge = batch.f64s("bridge_sigma_m").map_err(table_error)?;
                for i in 0..batch.rows() {
                    let id = track.value(i);
                    let t = *track_index.get(id).ok_or_else(|| {
                        Error::Input(format!(
                            "{}: track {id:?} is not in {}: placed on another network",
                            file.display(),
                            tracks.display()
                        ))
                    })?;
                    let key = sensor.value(i);
                    let s = match known.iter().find(|(k, _)| k == key) {
                        Some((_, s)) => *s,
                        None => {
                            let s = sensor_named(key, &file)?;
                            known.push((key.to_owned(), s));
                            s
                        }
                    };
                    collector.add(
                        &layout,
                        &PlacedSample {
                            track: t,
                            along_m: along.value(i),
                            direction: direction.value(i) as f64,
                            sensor: s,
                            norm_ut: norm.value(i),
                            log_time_ns: time.value(i).max(0) as u64,
                            imu_sigma_m: (!bridge.is_null(i)).then(|| bridge.value(i)),
                        },
                    );
                }
            }
        }
        builder.add_run(k, collector, run)?;
        progress(done.fetch_add(1, Ordering::Relaxed) + 1, placed.len());
    })?;
    builder.finish(output, existing, calibration)
}

/// The map from the output of `sql/map.sql` run on a dataset of `place` (CONTRACT §11):
/// rows of kind `sensor` (the map's sensors: `cell` their order, `value` their lateral
/// position), `cell` (per track, cell and sensor the mean, spread and runs), `step` (per
/// track and placement step its σ in `value`) and `run` (per run and track it covered,
/// `value` the metres; the run's facts beside).
pub fn build_map_cells(
    cells: &std::path::Path,
    tracks: &std::path::Path,
    output: &std::path::Path,
    existing: msas_output::Existing,
) -> Result<MapSummary> {
    msas_output::check(output, existing)?;
    let network = read_network(tracks)?;
    let track_index: std::collections::HashMap<String, usize> = (network.tracks.iter())
        .enumerate()
        .map(|(i, t)| (t.id.clone(), i))
        .collect();
    let track_of = |id: &str, file: &std::path::Path| {
        track_index.get(id).copied().ok_or_else(|| {
            Error::Input(format!(
                "{}: track {id:?} is not in {}: a map of another network",
                file.display(),
                tracks.display()
            ))
        })
    };
    let mut sensors: Vec<(i64, SensorId, f64)> = Vec::new();
    // Per track: (cell, sensor name, mean, spread, runs); placement steps; runs over it.
    let mut values: Vec<Vec<(usize, String, f64, f64)>> = vec![Vec::new(); network.tracks.len()];
    let mut steps: Vec<Vec<(usize, f64)>> = vec![Vec::new(); network.tracks.len()];
    let mut runs_over = vec![0usize; network.tracks.len()];
    // Per run (by its partition name): the run and the tracks it covered.
    let mut runs: std::collections::BTreeMap<String, (MapRun, Vec<(usize, f64)>)> =
        std::collections::BTreeMap::new();
    let mut calibration: Option<(String, String)> = None;
    for batch in msas_table::TableReader::open(cells).map_err(table_error)? {
        let batch = batch.map_err(table_error)?;
        let kind = batch.strs("kind").map_err(table_error)?;
        let track = batch.strs("track_id").map_err(table_error)?;
        let cell = batch.i64s("cell").map_err(table_error)?;
        let sensor = batch.strs("sensor").map_err(table_error)?;
        let mean = batch.f64s("mean_ut").map_err(table_error)?;
        let spread = batch.f64s("spread_ut").map_err(table_error)?;
        let value = batch.f64s("value").map_err(table_error)?;
        let recording = batch.strs("recording").map_err(table_error)?;
        let path = batch.strs("path").map_err(table_error)?;
        let fixes = batch.i64s("fixes").map_err(table_error)?;
        let matched = batch.i64s("matched_fixes").map_err(table_error)?;
        let samples = batch.i64s("samples_placed").map_err(table_error)?;
        let cal = batch.strs("calibration").map_err(table_error)?;
        let opt = |a: &msas_table::Float64Array, i: usize| {
            if a.is_null(i) {
                f64::NAN
            } else {
                a.value(i)
            }
        };
        let missing = |what: &str, i: usize| {
            Error::Input(format!(
                "{}: a row of kind {} without {what}",
                cells.display(),
                kind.value(i)
            ))
        };
        for i in 0..batch.rows() {
            let need = |a: &dyn msas_table::Array, what: &str| {
                if a.is_null(i) {
                    Err(missing(what, i))
                } else {
                    Ok(())
                }
            };
            match kind.value(i) {
                "sensor" => {
                    need(&sensor, "sensor")?;
                    need(&cell, "cell")?;
                    let s = sensor_named(sensor.value(i), cells)?;
                    sensors.push((cell.value(i), s, opt(&value, i)));
                }
                "cell" => {
                    need(&track, "track_id")?;
                    need(&cell, "cell")?;
                    need(&sensor, "sensor")?;
                    let t = track_of(track.value(i), cells)?;
                    let c = usize::try_from(cell.value(i)).map_err(|_| missing("a cell ≥ 0", i))?;
                    values[t].push((
                        c,
                        sensor.value(i).to_owned(),
                        opt(&mean, i),
                        opt(&spread, i),
                    ));
                }
                "step" => {
                    need(&track, "track_id")?;
                    need(&cell, "cell")?;
                    let t = track_of(track.value(i), cells)?;
                    let k = usize::try_from(cell.value(i)).map_err(|_| missing("a step ≥ 0", i))?;
                    steps[t].push((k, opt(&value, i)));
                }
                "run" => {
                    need(&recording, "recording")?;
                    let entry = runs
                        .entry(recording.value(i).to_owned())
                        .or_insert_with(|| {
                            (
                                MapRun {
                                    recording: path.value(i).to_owned(),
                                    fixes: fixes.value(i).max(0) as usize,
                                    matched_fixes: matched.value(i).max(0) as usize,
                                    samples_placed: samples.value(i).max(0) as u64,
                                    tracks: Vec::new(),
                                },
                                Vec::new(),
                            )
                        });
                    if calibration.is_none()
                        || calibration
                            .as_ref()
                            .is_some_and(|(r, _)| r.as_str() > recording.value(i))
                    {
                        calibration =
                            Some((recording.value(i).to_owned(), cal.value(i).to_owned()));
                    }
                    if !track.is_null(i) {
                        let t = track_of(track.value(i), cells)?;
                        entry.1.push((t, opt(&value, i)));
                        runs_over[t] += 1;
                    }
                }
                other => {
                    return Err(Error::Input(format!(
                        "{}: a row of kind {other:?}: not the output of sql/map.sql",
                        cells.display()
                    )))
                }
            }
        }
    }
    sensors.sort_by_key(|(k, _, _)| *k);
    if sensors.is_empty() {
        return Err(Error::Input(format!(
            "{}: no rows of kind sensor: not the output of sql/map.sql",
            cells.display()
        )));
    }
    let layout = Layout::new(
        network,
        sensors.iter().map(|(_, s, _)| *s).collect(),
        sensors.iter().map(|(_, _, l)| *l).collect(),
    );
    let keys: Vec<String> = layout.sensors.iter().map(|s| s.key()).collect();
    let n_sensors = keys.len();
    let mut out = OutputDir::create(output, existing)?;
    let mut tracks_out = Vec::new();
    for t in 0..layout.network.tracks.len() {
        let n_cells = layout.cells[t];
        let mut grid = vec![(f64::NAN, f64::NAN); n_cells * n_sensors];
        for (c, key, mean, spread) in &values[t] {
            let s = keys.iter().position(|k| k == key).ok_or_else(|| {
                Error::Input(format!(
                    "{}: sensor {key} has cells but is not among the rows of kind sensor",
                    cells.display()
                ))
            })?;
            if *c >= n_cells {
                return Err(Error::Input(format!(
                    "{}: cell {c} of track {} beyond its {n_cells} cells",
                    cells.display(),
                    layout.network.tracks[t].id
                )));
            }
            grid[c * n_sensors + s] = (*mean, *spread);
        }
        let n_steps = (layout.network.tracks[t].length_m() / PLACEMENT_STEP_M).floor() as usize + 1;
        let mut placement = vec![0.0; n_steps];
        for &(k, v) in &steps[t] {
            if let Some(p) = placement.get_mut(k) {
                *p = if v.is_finite() { v } else { 0.0 };
            }
        }
        tracks_out.push(write_track(
            &mut out,
            &layout,
            t,
            &grid,
            runs_over[t],
            placement,
        )?);
    }
    let runs: Vec<MapRun> = runs
        .into_values()
        .map(|(mut run, mut covered)| {
            covered.sort_by_key(|(t, _)| *t);
            run.tracks = covered
                .into_iter()
                .map(|(t, m)| (layout.network.tracks[t].id.clone(), m))
                .collect();
            run
        })
        .collect();
    let calibration = calibration.map(|(_, c)| c).filter(|c| !c.is_empty());
    finish_map(out, &layout, tracks_out, runs, calibration)
}

/// Each run's misplacement against the mean of the others, m, every [`PLACEMENT_STEP_M`]
/// (`[run][step]`, None where it cannot be told): its fine structure `profiles[r]` (per
/// cell) shifted over ±[`ALIGN_MAX_SHIFT_M`] to fit the others' over [`ALIGN_WINDOW_M`], the
/// least squared difference refined between cells by a parabola. A shift `s` says the run's
/// content at `x` is the others' at `x + s`.
pub fn run_shifts_m(profiles: &[Vec<f32>], length_m: f64) -> Vec<Vec<Option<f64>>> {
    let steps = (length_m / PLACEMENT_STEP_M).floor() as usize + 1;
    let mut out = vec![vec![None; steps]; profiles.len()];
    if profiles.len() < 2 {
        return out;
    }
    let cells = profiles.iter().map(Vec::len).min().unwrap_or(0);
    let half = (ALIGN_WINDOW_M / 2.0 / CELL_M) as isize;
    let max_shift = (ALIGN_MAX_SHIFT_M / CELL_M) as isize;
    // Per cell, the sum and count of the runs' finite values: a run's leave-one-out
    // reference is then (sum − its own) / (count − 1), not a pass over every other run.
    let (mut total, mut finite) = (vec![0.0f64; cells], vec![0usize; cells]);
    for p in profiles {
        for (c, v) in p.iter().take(cells).enumerate() {
            if v.is_finite() {
                total[c] += f64::from(*v);
                finite[c] += 1;
            }
        }
    }
    for k in 0..steps {
        let centre = (k as f64 * PLACEMENT_STEP_M / CELL_M).round() as isize;
        let (from, to) = (centre - half, centre + half);
        if from - max_shift < 0 || to + max_shift >= cells as isize {
            continue;
        }
        for (run, shifts) in profiles.iter().zip(out.iter_mut()) {
            let others = |c: isize| -> f64 {
                let c = c as usize;
                let own = f64::from(run[c]);
                let (s, m) = if own.is_finite() {
                    (total[c] - own, finite[c] - 1)
                } else {
                    (total[c], finite[c])
                };
                if m == 0 {
                    f64::NAN
                } else {
                    s / m as f64
                }
            };
            let reference: Vec<f64> = (from - max_shift..=to + max_shift).map(others).collect();
            let own: Vec<f64> = (from..=to).map(|c| f64::from(run[c as usize])).collect();
            if own.iter().chain(&reference).any(|v| !v.is_finite()) {
                continue;
            }
            // Squared difference at every whole-cell shift, then a parabola through the
            // least and its neighbours for the fraction of a cell.
            let cost: Vec<f64> = (0..=2 * max_shift as usize)
                .map(|d| {
                    own.iter()
                        .zip(&reference[d..])
                        .map(|(a, b)| (a - b) * (a - b))
                        .sum()
                })
                .collect();
            let best = (0..cost.len())
                .min_by(|&a, &b| cost[a].total_cmp(&cost[b]))
                .unwrap_or(0);
            if best == 0 || best == cost.len() - 1 {
                // At the edge of the search: no fit, or a shift larger than any placement.
                continue;
            }
            let (a, b, c) = (cost[best - 1], cost[best], cost[best + 1]);
            let curvature = a - 2.0 * b + c;
            let fraction = if curvature > 0.0 {
                0.5 * (a - c) / curvature
            } else {
                0.0
            };
            shifts[k] = Some((best as f64 + fraction - max_shift as f64) * CELL_M);
        }
    }
    out
}

/// The mean of `values` over ±[`PLACEMENT_SMOOTH_M`] of every step (None where none is
/// known there).
fn smooth_steps(values: &[Option<f64>]) -> Vec<Option<f64>> {
    let reach = (PLACEMENT_SMOOTH_M / PLACEMENT_STEP_M).round() as usize;
    (0..values.len())
        .map(|k| {
            let window = k.saturating_sub(reach)..(k + reach + 1).min(values.len());
            let (v, m) = values[window]
                .iter()
                .flatten()
                .fold((0.0, 0usize), |(v, m), x| (v + x, m + 1));
            (m > 0).then(|| v / m as f64)
        })
        .collect()
}

/// How far a track's map may lie from the true places, m, every [`PLACEMENT_STEP_M`]. Two
/// estimates of the variance of each run's place, σ_run², are pooled:
/// * measured: each run's misplacement against the others ([`run_shifts_m`]), `s_r`; runs
///   placed with independent errors give E[s_r²] = σ_run² · n/(n − 1), with n − 1 degrees
///   of freedom;
/// * modelled: each run's σ from how the IMU alone placed it there
///   (`imu_sigma_m[r][step]`, [`super::placement::Timeline::imu_sigma_m`]; NaN where run r
///   did not pass), worth [`MODEL_WEIGHT_RUNS`] degrees of freedom;
///
/// (runs that disagree more than the model says are believed as they are), and the map, the
/// mean of the n runs, lies σ_run/√n from the truth. Where the survey had GNSS both are
/// centimetres; in a tunnel, decimetres.
pub fn placement_sigma_m(
    shifts: &[Vec<Option<f64>>],
    imu_sigma_m: &[Vec<f32>],
    length_m: f64,
) -> Vec<f64> {
    let steps = (length_m / PLACEMENT_STEP_M).floor() as usize + 1;
    // Per step, the measured variance of one run's place, σ_run² from E[s²] = σ_run² n/(n
    // − 1), and how many runs it rests on.
    let measured: Vec<Option<(f64, f64)>> = (0..steps)
        .map(|k| {
            let (s2, m) = shifts
                .iter()
                .filter_map(|run| run.get(k).copied().flatten())
                .fold((0.0, 0usize), |(s2, m), s| (s2 + s * s, m + 1));
            (m >= 2).then(|| {
                let runs = m as f64;
                (s2 / runs * (runs - 1.0) / runs, runs)
            })
        })
        .collect();
    let smoothed = smooth_steps(&measured.iter().map(|m| m.map(|m| m.0)).collect::<Vec<_>>());
    let smoothed_runs = smooth_steps(&measured.iter().map(|m| m.map(|m| m.1)).collect::<Vec<_>>());
    (0..steps)
        .map(|k| {
            // The model: the mean variance of the runs that passed here.
            let (v2, n) = imu_sigma_m
                .iter()
                .filter_map(|run| run.get(k).copied().filter(|g| g.is_finite()))
                .fold((0.0, 0usize), |(v2, n), g| (v2 + f64::from(g * g), n + 1));
            let modelled = (n > 0).then(|| v2 / n as f64);
            let variance = match (modelled, smoothed[k], smoothed_runs[k]) {
                (Some(model), Some(data), Some(runs)) => {
                    let dof = runs - 1.0;
                    let pooled =
                        (MODEL_WEIGHT_RUNS * model + dof * data) / (MODEL_WEIGHT_RUNS + dof);
                    // Runs that disagree more than the model says are believed.
                    pooled.max(data) / runs
                }
                (_, Some(data), Some(runs)) => data / runs,
                (Some(model), _, _) => model / n as f64,
                (None, _, _) => 0.0,
            };
            variance.sqrt()
        })
        .collect()
}

/// The shift that brings each run onto the mean of all, m, every [`PLACEMENT_STEP_M`]
/// (`[run][step]`, 0 where it cannot be told): a run misplaced by `x_r` lies `x_r − x̄ =
/// −s_r (n − 1)/n` from the runs' mean, `s_r` its shift against the others
/// ([`run_shifts_m`]), smoothed over ±[`PLACEMENT_SMOOTH_M`] as the placement σ is. Runs
/// the survey placed by the IMU through a tunnel disagree by metres there; averaged where
/// they lie, their fine structure would blur, and a test run's field would match its
/// smeared mean hardly better than anywhere else. Their mean place is kept: the shifts of
/// the runs at a step sum to zero.
pub fn co_registration_m(shifts: &[Vec<Option<f64>>]) -> Vec<Vec<f64>> {
    let steps = shifts.first().map_or(0, Vec::len);
    let aligned: Vec<usize> = (0..steps)
        .map(|k| shifts.iter().filter(|run| run[k].is_some()).count())
        .collect();
    shifts
        .iter()
        .map(|run| {
            let to_mean: Vec<Option<f64>> = run
                .iter()
                .zip(&aligned)
                .map(|(s, &m)| {
                    s.filter(|_| m >= 2)
                        .map(|s| s * (m as f64 - 1.0) / m as f64)
                })
                .collect();
            smooth_steps(&to_mean)
                .into_iter()
                .map(|s| s.unwrap_or(0.0))
                .collect()
        })
        .collect()
}

/// `profile` (cells from the track's start) with its content moved by `shift_m[step]` (interpolated
/// between steps): the value at a cell is the profile's `shift` behind it, linearly
/// interpolated between cells; NaN where that lies outside.
fn shifted(profile: &[f32], shift_m: &[f64]) -> Vec<f64> {
    let step_cells = PLACEMENT_STEP_M / CELL_M;
    (0..profile.len())
        .map(|i| {
            let k = i as f64 / step_cells;
            let k0 = (k.floor() as usize).min(shift_m.len().saturating_sub(1));
            let k1 = (k0 + 1).min(shift_m.len().saturating_sub(1));
            let f = (k - k0 as f64).clamp(0.0, 1.0);
            let shift = shift_m.get(k0).map_or(0.0, |a| {
                a + f * (shift_m.get(k1).copied().unwrap_or(*a) - a)
            });
            if shift == 0.0 {
                return f64::from(profile[i]);
            }
            let from = i as f64 - shift / CELL_M;
            let j = from.floor();
            if j < 0.0 || j + 1.0 >= profile.len() as f64 {
                return f64::NAN;
            }
            let (j, g) = (j as usize, from - j);
            f64::from(profile[j]) * (1.0 - g) + f64::from(profile[j + 1]) * g
        })
        .collect()
}

/// Gaps of NaN up to `max` cells long between two values, linearly interpolated.
fn fill_gaps(profile: &[f64], max: usize) -> Vec<f64> {
    let mut out = profile.to_vec();
    let mut last: Option<usize> = None;
    for i in 0..out.len() {
        if !out[i].is_finite() {
            continue;
        }
        if let Some(l) = last {
            let gap = i - l - 1;
            if gap > 0 && gap <= max {
                for k in l + 1..i {
                    let f = (k - l) as f64 / (i - l) as f64;
                    out[k] = out[l] + f * (out[i] - out[l]);
                }
            }
        }
        last = Some(i);
    }
    out
}

/// The profile minus its centred moving mean over `width` cells: NaN where that window holds
/// a NaN; at the ends of the profile the window is cut short (a crossover is shorter than
/// one window).
fn detail(profile: &[f64], width: usize) -> Vec<f64> {
    let half = width / 2;
    let n = profile.len();
    let mut prefix = vec![0.0; n + 1];
    let mut valid = vec![0usize; n + 1];
    for i in 0..n {
        let ok = profile[i].is_finite();
        prefix[i + 1] = prefix[i] + if ok { profile[i] } else { 0.0 };
        valid[i + 1] = valid[i] + usize::from(ok);
    }
    (0..n)
        .map(|i| {
            let (lo, hi) = (i.saturating_sub(half), (i + half + 1).min(n));
            let count = valid[hi] - valid[lo];
            if !profile[i].is_finite() || count < (hi - lo) {
                return f64::NAN;
            }
            profile[i] - (prefix[hi] - prefix[lo]) / count as f64
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// One run's profile of a field with fine structure on every metre scale, over
    /// `length_m`, misplaced by `shift_m`.
    fn run_of_field(length_m: f64, shift_m: f64) -> Vec<f32> {
        let field = |x: f64| (x / 1.7).sin() + 0.6 * (x / 4.3).cos() + 0.3 * (x / 0.9).sin();
        let cells = (length_m / CELL_M) as usize + 1;
        (0..cells)
            .map(|c| field(c as f64 * CELL_M + shift_m) as f32)
            .collect()
    }

    #[test]
    fn two_runs_half_a_metre_apart_put_the_map_a_quarter_metre_from_either() {
        // A field with fine structure on every metre scale, and two runs of it: one where
        // it is, one misplaced by 0.5 m. The map, their mean, lies 0.25 m from each, and a
        // third run that agrees with the first cannot make the mean's σ larger.
        let length_m = 400.0;
        let run = |shift_m: f64| run_of_field(length_m, shift_m);
        // On GNSS the IMU placed nothing: the model says 0.
        let on_gnss = vec![0.0f32; 41];
        let two = placement_sigma_m(
            &run_shifts_m(&[run(0.0), run(0.5)], length_m),
            &[on_gnss.clone(), on_gnss.clone()],
            length_m,
        );
        assert_eq!(two.len(), 41);
        let middle = two[20];
        assert!((middle - 0.25).abs() < 0.02, "{middle}");
        let agreeing = placement_sigma_m(
            &run_shifts_m(&[run(0.0), run(0.0)], length_m),
            &[on_gnss.clone(), on_gnss],
            length_m,
        );
        assert!(agreeing[20] < 0.01, "{}", agreeing[20]);
        // One run, placed by the IMU alone with σ 1 m in the middle of a tunnel: no second
        // run to tell, so the model's 1 m.
        let tunnel = vec![1.0f32; 41];
        let one = placement_sigma_m(
            &run_shifts_m(&[run(0.0)], length_m),
            std::slice::from_ref(&tunnel),
            length_m,
        );
        assert!((one[20] - 1.0).abs() < 1e-6, "{}", one[20]);
        // Two runs there that happen to agree: one difference is no proof that both are
        // right, and the model keeps two thirds of its variance (2 of 3 degrees of freedom),
        // shared by the two runs' mean.
        let lucky = placement_sigma_m(
            &run_shifts_m(&[run(0.0), run(0.0)], length_m),
            &[tunnel.clone(), tunnel],
            length_m,
        );
        let expected = (2.0f64 / 3.0 / 2.0).sqrt();
        assert!(
            (lucky[20] - expected).abs() < 0.01,
            "{} against {expected}",
            lucky[20]
        );
    }

    #[test]
    fn runs_a_few_metres_apart_are_brought_onto_their_mean_place() {
        // Two runs of one field, the second misplaced by 3 m (more than a cell's blur can
        // hide): each is moved by half of it towards the other, and the moved profiles
        // agree where the first alone would have been 3 m off.
        let length_m = 400.0;
        let run = |shift_m: f64| run_of_field(length_m, shift_m);
        let runs = [run(0.0), run(3.0)];
        let shifts = co_registration_m(&run_shifts_m(&runs, length_m));
        // The first run's content at x is the second's at x − 3 m: it moves back 1.5 m and
        // the second forward 1.5 m, and both meet half-way.
        assert!((shifts[0][20] + 1.5).abs() < 0.05, "{}", shifts[0][20]);
        assert!((shifts[1][20] - 1.5).abs() < 0.05, "{}", shifts[1][20]);
        let a = shifted(&runs[0], &shifts[0]);
        let b = shifted(&runs[1], &shifts[1]);
        let c = (200.0 / CELL_M) as usize;
        let apart: f64 = (c - 40..c + 40).map(|i| (a[i] - b[i]).abs()).sum::<f64>() / 80.0;
        let before: f64 = (c - 40..c + 40)
            .map(|i| f64::from(runs[0][i] - runs[1][i]).abs())
            .sum::<f64>()
            / 80.0;
        assert!(apart < 0.05 * before, "{apart} against {before}");
    }

    #[test]
    fn short_gaps_are_filled_and_long_ones_kept() {
        let nan = f64::NAN;
        let out = fill_gaps(&[1.0, nan, 3.0, nan, nan, nan, 7.0], 2);
        assert_eq!(out[1], 2.0);
        assert!(out[3].is_nan() && out[5].is_nan());
    }

    #[test]
    fn the_detail_of_a_ramp_is_zero_and_a_gap_blanks_its_window() {
        let mut ramp: Vec<f64> = (0..50).map(|i| 0.5 * i as f64).collect();
        let d = detail(&ramp, 11);
        assert!(d[5..45].iter().all(|x| x.abs() < 1e-9), "{d:?}");
        // At the ends the window is cut short: still a value.
        assert!(d[0].is_finite() && d[49].is_finite());
        ramp[25] = f64::NAN;
        let d = detail(&ramp, 11);
        assert!(d[20..=30].iter().all(|x| x.is_nan()), "{d:?}");
        assert!(d[19].is_finite() && d[31].is_finite());
    }
}
