//! Maps the way a fleet builds them (CONTRACT §11): `place` writes each survey recording's
//! samples placed on the network as a Hive-partitioned dataset, and `map --placed` builds
//! from it the map that `map REC…` builds from the recordings, byte for byte; a recording
//! already in the dataset is refused unless forced, and then only its own partitions change.
//! (`sql/map.sql` run by DuckDB and DataFusion on the same kind of dataset is checked by the
//! interoperability tests, `interop/test_map_sql.py`.)
#![allow(clippy::unwrap_used)]

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use msas_analyze::network::map::{build_map, build_map_placed, MapOptions};
use msas_analyze::network::place::{self, PlaceOptions};
use msas_analyze::network::Network;
use msas_output::Existing;
use msas_sim::network::{simulate_network, NetworkOptions};
use msas_sim::SimOptions;
use msas_table::TableReader;

mod common;

struct World {
    tracks: PathBuf,
    /// Every run's recording, by name: two survey runs over each route and a test run that
    /// stops and backs 650 m into the tunnel (samples against the track's direction).
    recordings: Vec<PathBuf>,
    dir: PathBuf,
}

/// An 800 m network with a 400 m tunnel the survey crossed without GNSS, simulated and
/// recorded once for every test.
fn world() -> &'static World {
    static WORLD: OnceLock<World> = OnceLock::new();
    WORLD.get_or_init(|| {
        let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("place-world");
        if dir.exists() {
            std::fs::remove_dir_all(&dir).unwrap();
        }
        std::fs::create_dir_all(&dir).unwrap();
        let options = NetworkOptions {
            length_m: 800.0,
            switch_m: 300.0,
            tunnel_m: (200.0, 600.0),
            survey_runs: 2,
            test_runs: 2,
            ..NetworkOptions::default()
        };
        let sim = dir.join("sim");
        let written =
            simulate_network(&options, &SimOptions::default(), &sim, &mut |_, _| {}).unwrap();
        let mut recordings = Vec::new();
        for (run, folder) in written.info.runs.iter().zip(&written.runs) {
            let mcap = dir.join(format!("{}.mcap", run.name));
            msas_record::convert_file(
                &folder.join("capture.txt"),
                &mcap,
                &Default::default(),
                &mut |_| {},
            )
            .unwrap();
            recordings.push(mcap);
        }
        recordings.sort();
        World {
            tracks: written.tracks.clone(),
            recordings,
            dir,
        }
    })
}

fn placed(
    world: &World,
    recordings: &[PathBuf],
    output: &Path,
    existing: Existing,
) -> place::PlaceReport {
    place::run(
        &PlaceOptions {
            recordings: recordings.to_vec(),
            tracks: world.tracks.clone(),
            calibration: None,
            output: output.to_owned(),
            existing,
        },
        &|_, _| {},
    )
    .unwrap()
}

#[test]
fn the_map_from_the_placed_dataset_equals_the_map_from_the_recordings_byte_for_byte() {
    let w = world();
    let dataset = w.dir.join("dataset-equal");
    let report = placed(w, &w.recordings, &dataset, Existing::Refuse);
    assert_eq!(report.recordings.len(), w.recordings.len());
    let from_recordings = w.dir.join("map-recordings");
    build_map(
        &MapOptions {
            recordings: w.recordings.clone(),
            tracks: w.tracks.clone(),
            calibration: None,
            output: from_recordings.clone(),
            existing: Existing::Replace,
        },
        &|_, _| {},
    )
    .unwrap();
    let from_dataset = w.dir.join("map-placed");
    let summary = build_map_placed(
        &dataset,
        &w.tracks,
        &from_dataset,
        Existing::Replace,
        &|_, _| {},
    )
    .unwrap();
    let (a, b) = (
        common::contents(&from_recordings),
        common::contents(&from_dataset),
    );
    assert_eq!(a.keys().collect::<Vec<_>>(), b.keys().collect::<Vec<_>>());
    for (name, bytes) in &a {
        assert!(bytes == &b[name], "{name} differs");
    }
    // The runs crossed the tunnel on the IMU alone, and the map says how far that may have
    // put it: a placement σ above the centimetres of GNSS in the tunnel's middle.
    let a_track = &summary.file.tracks[0];
    assert!(a_track.runs >= 3, "{}", a_track.runs);
    let middle = a_track.placement_sigma_at(400.0);
    assert!(middle > 0.05, "{middle}");

    // The rows are the samples as `map` placed them: on the network, each direction ±1, and
    // the test run's reversal against the track's direction.
    let network =
        Network::from_geojson(&std::fs::read_to_string(&w.tracks).unwrap(), "tracks").unwrap();
    let mut against = 0usize;
    for r in &report.recordings {
        let mut rows = 0u64;
        for batch in TableReader::open(&r.part).unwrap() {
            let batch = batch.unwrap();
            let track = batch.strs("track_id").unwrap();
            let along = batch.f64s("along_m").unwrap();
            let direction = batch.i64s("direction").unwrap();
            let time = batch.i64s("log_time_ns").unwrap();
            let norm = batch.f64s("norm_ut").unwrap();
            for i in 0..batch.rows() {
                let t = network
                    .tracks
                    .iter()
                    .find(|t| t.id == track.value(i))
                    .unwrap();
                assert!((-0.5..=t.length_m() + 0.5).contains(&along.value(i)));
                assert!(direction.value(i).abs() == 1);
                against += usize::from(direction.value(i) < 0);
                assert!(time.value(i) > 1_000_000_000_000_000_000);
                assert!((10.0..200.0).contains(&norm.value(i)), "{}", norm.value(i));
            }
            rows += batch.rows() as u64;
        }
        assert_eq!(rows, r.rows);
    }
    assert!(
        against > 10_000,
        "{against} samples against the track's direction"
    );
}

#[test]
fn a_recording_already_in_the_dataset_is_refused_and_forced_only_its_partitions_change() {
    let w = world();
    let dataset = w.dir.join("dataset-again");
    let (first, second) = (&w.recordings[0..1], &w.recordings[1..2]);
    placed(w, first, &dataset, Existing::Refuse);
    placed(w, second, &dataset, Existing::Refuse);
    let before = common::contents(&dataset);
    let err = place::run(
        &PlaceOptions {
            recordings: first.to_vec(),
            tracks: w.tracks.clone(),
            calibration: None,
            output: dataset.clone(),
            existing: Existing::Refuse,
        },
        &|_, _| {},
    )
    .expect_err("already placed");
    let name = first[0].file_stem().unwrap().to_string_lossy().into_owned();
    assert!(
        err.to_string().contains(&format!("recording={name}")),
        "{err}"
    );
    assert_eq!(
        common::contents(&dataset),
        before,
        "a refused place changed the dataset"
    );
    // Forced, the recording's partitions are written anew (the same bytes: placing is
    // deterministic) and the other recording's are not touched.
    let other = dataset.join("placed").join(format!(
        "recording={}",
        second[0].file_stem().unwrap().to_string_lossy()
    ));
    let modified = |p: &Path| {
        std::fs::metadata(p.join("part-0.parquet"))
            .unwrap()
            .modified()
            .unwrap()
    };
    let other_before = modified(&other);
    placed(w, first, &dataset, Existing::Replace);
    assert_eq!(common::contents(&dataset), before);
    assert_eq!(modified(&other), other_before);
    // No staging folder is left beside the dataset.
    let left: Vec<_> = std::fs::read_dir(&w.dir)
        .unwrap()
        .filter_map(|e| e.ok())
        .filter(|e| {
            let name = e.file_name().to_string_lossy().into_owned();
            name.contains("dataset-again") && name.contains("partial")
        })
        .collect();
    assert!(left.is_empty());
}

#[test]
fn a_folder_that_is_no_dataset_of_place_is_a_one_line_error() {
    let w = world();
    let empty = w.dir.join("not-a-dataset");
    std::fs::create_dir_all(empty.join("placed")).unwrap();
    let err = build_map_placed(
        &empty,
        &w.tracks,
        &w.dir.join("map-none"),
        Existing::Refuse,
        &|_, _| {},
    )
    .expect_err("no dataset");
    let text = err.to_string();
    assert!(
        text.contains("not a dataset of msas-analyze place"),
        "{text}"
    );
    assert!(!text.contains('\n'));
    assert!(!w.dir.join("map-none").exists());
}
