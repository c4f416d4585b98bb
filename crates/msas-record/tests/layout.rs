//! The shipped Foxglove layout (`foxglove/msas.layout.json`) is a well-formed layout whose
//! every panel shows a topic and field that a recording of the default array has.
#![allow(clippy::unwrap_used)]

use std::collections::BTreeSet;

use msas_mcap::schemas;
use msas_sim::capture::Faults;
use msas_sim::drive::DriveOptions;
use msas_sim::{simulate_to_dir, Scenario, SimOptions};
use serde_json::Value;

fn layout() -> Value {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../foxglove/msas.layout.json"
    );
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

/// The panel ids at the leaves of the split tree.
fn leaves(node: &Value, out: &mut Vec<String>) {
    match node {
        Value::String(id) => out.push(id.clone()),
        Value::Object(split) => {
            assert!(
                matches!(split["direction"].as_str(), Some("row" | "column")),
                "{split:?}"
            );
            let share = split["splitPercentage"].as_f64().unwrap();
            assert!((0.0..=100.0).contains(&share));
            leaves(&split["first"], out);
            leaves(&split["second"], out);
        }
        other => panic!("not a layout node: {other}"),
    }
}

/// Whether `field` (`x`, `accel.x`) is a property path of the JSON schema `schema`.
fn has_field(schema: &Value, field: &str) -> bool {
    let mut node = schema;
    for part in field.split('.') {
        let variants: Vec<&Value> = match node.get("oneOf").and_then(Value::as_array) {
            Some(v) => v.iter().collect(),
            None => vec![node],
        };
        match variants
            .iter()
            .find_map(|v| v.get("properties").and_then(|p| p.get(part)))
        {
            Some(next) => node = next,
            None => return false,
        }
    }
    true
}

#[test]
fn every_panel_shows_a_topic_and_field_the_recording_has() {
    let layout = layout();
    let config = layout["configById"].as_object().unwrap();
    let mut ids = Vec::new();
    leaves(&layout["layout"], &mut ids);
    let placed: BTreeSet<&str> = ids.iter().map(String::as_str).collect();
    let configured: BTreeSet<&str> = config.keys().map(String::as_str).collect();
    assert_eq!(
        placed, configured,
        "every panel placed once, every placed one configured"
    );
    assert_eq!(ids.len(), placed.len());
    // (panel type, message paths it shows)
    let mut paths: Vec<String> = Vec::new();
    for (id, panel) in config {
        let (kind, _) = id.split_once('!').unwrap();
        assert!(
            panel["foxglovePanelTitle"]
                .as_str()
                .is_some_and(|t| !t.is_empty()),
            "{id}: a title"
        );
        // The panel types as Foxglove registers them (the Map is `map`; an unknown type is an
        // empty "Unknown panel type" box).
        match kind {
            "Plot" => {
                let series = panel["paths"].as_array().unwrap();
                assert!(!series.is_empty(), "{id}");
                paths.extend(
                    series
                        .iter()
                        .map(|s| s["value"].as_str().unwrap().to_owned()),
                );
            }
            "map" => {
                paths.push(panel["followTopic"].as_str().unwrap().to_owned());
                paths.extend(panel["topicColors"].as_object().unwrap().keys().cloned());
            }
            "RawMessages" => paths.push(panel["topicPath"].as_str().unwrap().to_owned()),
            "RosOut" => paths.push(panel["topicToRender"].as_str().unwrap().to_owned()),
            other => panic!("{id}: a panel type the layout should not hold: {other}"),
        }
    }
    // The norm of all 11 elements of each family, the axes, the IMU, GNSS, diagnostics, log.
    for family in ["pni", "kmx"] {
        for e in 1..=11 {
            let norm = format!("/msas/e{e:02}/{family}.norm");
            assert!(paths.contains(&norm), "{norm}");
        }
    }
    for must in [
        "/gnss/fix",
        "/msas/localization",
        "/msas/diagnostics",
        "/msas/log",
        "/msas/e06/imu.accel.x",
    ] {
        assert!(paths.iter().any(|p| p == must), "{must}");
    }
    // A recording of the default array with events enough for a log.
    let dir = tempfile::tempdir().unwrap();
    let scenario = Scenario::Drive(DriveOptions {
        runs: 1,
        route_length_m: 30.0,
        ..DriveOptions::default()
    });
    let sim = SimOptions {
        faults: Faults {
            missed_rst: 1,
            gnss_outages: vec![(5, 5)],
            ..Faults::default()
        },
        ..SimOptions::default()
    };
    let (written, _) = simulate_to_dir(&scenario, &sim, dir.path()).unwrap();
    let mcap = dir.path().join("drive.mcap");
    msas_record::convert_file(&written.capture, &mcap, &Default::default(), &mut |_| {}).unwrap();
    let recording = msas_mcap::Recording::open(&mcap).unwrap();
    // A topic is the recording's, or one the tracker writes (`track.mcap`, CONTRACT §8).
    let mut topics: Vec<(String, String)> = recording
        .topics()
        .iter()
        .map(|t| (t.topic.clone(), t.schema.clone()))
        .collect();
    topics.extend(
        msas_mcap::topics::TRACKER
            .iter()
            .map(|(topic, schema)| ((*topic).to_owned(), schema.name.to_owned())),
    );
    for path in &paths {
        let (topic, field) = match path.find('.') {
            Some(i) => (&path[..i], Some(&path[i + 1..])),
            None => (path.as_str(), None),
        };
        let (_, schema) = topics
            .iter()
            .find(|(t, _)| t == topic)
            .unwrap_or_else(|| panic!("{path}: neither the recording nor the tracker has {topic}"));
        if let Some(field) = field {
            let def = schemas::ALL.iter().find(|s| s.name == *schema).unwrap();
            let schema: Value = serde_json::from_str(def.json).unwrap();
            assert!(
                has_field(&schema, field),
                "{path}: no {field} in {}",
                def.name
            );
        }
    }
}
