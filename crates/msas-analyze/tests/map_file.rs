//! `map.json` is a file, not a promise: a map whose counts, indices, names or paths do not
//! hold is refused on loading with one line naming what is wrong, never a panic later in the
//! tracker.
#![allow(clippy::unwrap_used)]

use std::path::Path;

use msas_analyze::network::map::{Map, MapFile, MapTrack, CELL_M, FORMAT};
use msas_analyze::network::Network;

const TRACKS: &str = r#"{"type": "FeatureCollection", "features": [
  {"type": "Feature", "properties": {"id": "A"},
   "geometry": {"type": "LineString", "coordinates": [[13.0, 52.0], [13.001, 52.0]]}},
  {"type": "Feature", "properties": {"id": "B"},
   "geometry": {"type": "LineString", "coordinates": [[13.0, 52.0001], [13.0005, 52.0004]]}}
]}"#;

/// A small valid map of two tracks and two sensors, written into `dir`.
fn valid(dir: &Path) -> MapFile {
    let network = Network::from_geojson(TRACKS, "tracks.geojson").unwrap();
    let sensors = vec!["e01/pni".to_owned(), "e11/pni".to_owned()];
    let tracks = (network.tracks.iter().enumerate())
        .map(|(k, t)| {
            let cells = (t.length_m() / CELL_M).floor() as usize + 1;
            let file = format!("track-{k:03}.f32");
            let bytes: Vec<u8> = (0..cells * sensors.len() * 2)
                .flat_map(|i| (i as f32).to_le_bytes())
                .collect();
            std::fs::write(dir.join(&file), bytes).unwrap();
            MapTrack {
                id: t.id.clone(),
                length_m: t.length_m(),
                cells,
                file,
                runs: 2,
                covered: 1.0,
                placement_sigma_m: Vec::new(),
            }
        })
        .collect();
    MapFile {
        format: FORMAT.to_owned(),
        spacing_m: CELL_M,
        sensors,
        lateral_m: vec![-0.5, 0.5],
        tracks,
        runs: Vec::new(),
        calibration: None,
        network,
    }
}

fn load(dir: &Path, file: &MapFile) -> Result<Map, String> {
    std::fs::write(dir.join("map.json"), serde_json::to_string(file).unwrap()).unwrap();
    Map::load(dir).map_err(|e| e.to_string())
}

#[test]
fn a_valid_map_loads_with_its_values() {
    let dir = tempfile::tempdir().unwrap();
    let file = valid(dir.path());
    let map = load(dir.path(), &file).unwrap();
    assert_eq!(map.mean.len(), 2);
    assert_eq!(map.mean[0][..4], [0.0, 2.0, 4.0, 6.0]);
    assert_eq!(map.spread[0][..2], [1.0, 3.0]);
}

#[test]
fn every_broken_count_index_name_and_path_is_one_line_naming_it() {
    let dir = tempfile::tempdir().unwrap();
    let good = valid(dir.path());
    type Corruption = Box<dyn Fn(&mut MapFile)>;
    let cases: Vec<(&str, Corruption)> = vec![
        (
            "1 tracks with cells but 2 in the network",
            Box::new(|f| {
                f.tracks.pop();
            }),
        ),
        (
            "2 sensors but 1 lateral",
            Box::new(|f| {
                f.lateral_m.pop();
            }),
        ),
        (
            "\"e99/xyz\" is not a sensor name",
            Box::new(|f| f.sensors[0] = "e99/xyz".into()),
        ),
        ("cells", Box::new(|f| f.tracks[0].cells += 1)),
        (
            "not a file name inside the map folder",
            Box::new(|f| f.tracks[1].file = "../x.f32".into()),
        ),
        (
            "not a file name inside the map folder",
            Box::new(|f| f.tracks[1].file = "/etc/passwd".into()),
        ),
        (
            "has the place of the network's",
            Box::new(|f| f.tracks.swap(0, 1)),
        ),
        ("spacing_m", Box::new(|f| f.spacing_m = 0.0)),
        (
            "is not on the network",
            Box::new(|f| {
                let mut j = msas_analyze::network::Junction {
                    a: (0, 1.0),
                    b: (7, 2.0),
                };
                f.network.junctions.push(j);
                j.b = (1, 1e9);
                f.network.junctions.push(j);
            }),
        ),
        (
            "arc lengths",
            Box::new(|f| f.network.tracks[0].along_m.reverse()),
        ),
        (
            "a lateral position of 1000 m",
            Box::new(|f| f.lateral_m[1] = 1000.0),
        ),
        ("format", Box::new(|f| f.format = "msas-map 0".into())),
        (
            "placement_sigma_m is not",
            Box::new(|f| f.tracks[0].placement_sigma_m = vec![0.1; 3]),
        ),
        (
            "placement_sigma_m is not",
            Box::new(|f| {
                let steps = f.tracks[0].length_m as usize / 10 + 1;
                f.tracks[0].placement_sigma_m = vec![-1.0; steps];
            }),
        ),
    ];
    for (expect, corrupt) in cases {
        let mut file = good.clone();
        corrupt(&mut file);
        let e = load(dir.path(), &file).unwrap_err();
        assert!(e.contains(expect), "{expect:?} not in {e:?}");
        assert_eq!(e.lines().count(), 1, "{e}");
    }
    // A cell file cut short.
    let path = dir.path().join("track-001.f32");
    let bytes = std::fs::read(&path).unwrap();
    std::fs::write(&path, &bytes[..bytes.len() - 4]).unwrap();
    let e = load(dir.path(), &good).unwrap_err();
    assert!(e.contains("bytes") && e.contains("need"), "{e}");
}

#[test]
fn a_run_none_of_whose_fixes_lies_on_the_network_is_refused_by_map() {
    use msas_analyze::network::map::{build_map, MapOptions};
    let dir = tempfile::tempdir().unwrap();
    // The simulated car drive (near Munich) against two tracks in Berlin.
    let capture =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../testdata/sim/drive/capture.txt");
    let drive = dir.path().join("drive.mcap");
    msas_record::convert_file(&capture, &drive, &Default::default(), &mut |_| {}).unwrap();
    let tracks = dir.path().join("tracks.geojson");
    std::fs::write(&tracks, TRACKS).unwrap();
    let output = dir.path().join("map");
    let options = MapOptions {
        recordings: vec![drive],
        tracks,
        calibration: None,
        output: output.clone(),
        existing: msas_output::Existing::Refuse,
    };
    let e = build_map(&options, &|_, _| {}).unwrap_err().to_string();
    assert!(
        e.contains("drive.mcap: none of its") && e.contains("not a survey of this network"),
        "{e}"
    );
    assert!(!output.exists(), "no map written");
}
