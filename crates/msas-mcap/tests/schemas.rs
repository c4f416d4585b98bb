//! Every message type serialises to JSON that its schema file accepts, and the schema files
//! reject what they should.
#![allow(clippy::unwrap_used)]

use msas_mcap::messages::*;
use msas_mcap::schemas::{self, SchemaDef};
use serde_json::{json, Value};

fn validator(schema: SchemaDef) -> jsonschema::Validator {
    let value: Value = serde_json::from_str(schema.json).unwrap();
    assert_eq!(value["title"], schema.name, "schema title is its name");
    jsonschema::validator_for(&value).unwrap()
}

#[track_caller]
fn accepts(schema: SchemaDef, message: &impl serde::Serialize) -> Value {
    let value = serde_json::to_value(message).unwrap();
    let v = validator(schema);
    let errors: Vec<String> = v.iter_errors(&value).map(|e| e.to_string()).collect();
    assert!(
        errors.is_empty(),
        "{} rejects {value}: {errors:?}",
        schema.name
    );
    value
}

#[track_caller]
fn rejects(schema: SchemaDef, value: Value) {
    assert!(
        !validator(schema).is_valid(&value),
        "{} accepts {value}",
        schema.name
    );
}

fn t() -> Timestamp {
    Timestamp::from_ns(1_565_006_400_005_000_000)
}

#[test]
fn magnetic_field() {
    let m = MagneticField::new(t(), 11, 199, [20.5, -3.25, -44.0], [779, -124, -1672]);
    let v = accepts(schemas::MAGNETIC_FIELD, &m);
    assert_eq!(
        v["timestamp"],
        json!({"sec": 1_565_006_400u64, "nsec": 5_000_000})
    );
    // The norm is written, √(20.5² + 3.25² + 44²) µT.
    let norm = v["norm"].as_f64().unwrap();
    assert!((norm - 48.649_897_224_97).abs() < 1e-9, "{norm}");
    // A message of a recording made before `norm` existed reads, its norm from the axes.
    let mut old = v.clone();
    old.as_object_mut().unwrap().remove("norm");
    let read: MagneticField = serde_json::from_value(old).unwrap();
    assert_eq!(read, m);
    let mut bad = v.clone();
    bad["raw"] = json!([1, 2]);
    rejects(schemas::MAGNETIC_FIELD, bad);
    let mut bad = v;
    bad.as_object_mut().unwrap().remove("x");
    rejects(schemas::MAGNETIC_FIELD, bad);
}

#[test]
fn acceleration_and_imu() {
    accepts(
        schemas::ACCELERATION,
        &Acceleration {
            timestamp: t(),
            element: 2,
            counter: 0,
            x: 0.1,
            y: -9.8,
            z: 0.0,
        },
    );
    let v3 = Vector3 {
        x: 1.0,
        y: 2.0,
        z: 3.0,
    };
    let mut imu = Imu {
        timestamp: t(),
        element: 6,
        counter: 3,
        accel: v3,
        gyro: None,
    };
    let v = accepts(schemas::IMU, &imu);
    // Without an angular rate the field is absent (Foxglove's JSON Schema support takes one
    // type per field, no null), and a message of an older recording with null reads the same.
    assert!(v.get("gyro").is_none(), "{v}");
    let mut old = v.clone();
    old["gyro"] = Value::Null;
    assert_eq!(serde_json::from_value::<Imu>(old).unwrap(), imu);
    imu.gyro = Some(v3);
    accepts(schemas::IMU, &imu);
    let mut bad = v;
    bad["gyro"] = json!({"x": 1});
    rejects(schemas::IMU, bad);
}

#[test]
fn gnss_messages() {
    let fix = LocationFix {
        timestamp: t(),
        frame_id: "gnss".into(),
        latitude: 52.3,
        longitude: 10.5,
        altitude: 75.0,
        position_covariance: [0.0; 9],
        position_covariance_type: covariance_type::UNKNOWN,
    };
    accepts(schemas::LOCATION_FIX, &fix);
    let v = accepts(
        schemas::GNSS_VELOCITY,
        &GnssVelocity {
            timestamp: t(),
            speed_mps: 10.0,
            course_deg: None,
        },
    );
    assert!(v.get("course_deg").is_none(), "{v}");
    let mut old = v.clone();
    old["course_deg"] = Value::Null;
    assert_eq!(
        serde_json::from_value::<GnssVelocity>(old)
            .unwrap()
            .course_deg,
        None
    );
    accepts(
        schemas::NMEA_SENTENCE,
        &NmeaSentence {
            timestamp: t(),
            sentence: "$GPTXT,01,01,02,hi*00".into(),
        },
    );
    let mut bad = serde_json::to_value(&fix).unwrap();
    bad["position_covariance_type"] = json!(7);
    rejects(schemas::LOCATION_FIX, bad);
}

#[test]
fn recorder_messages() {
    let v = accepts(
        schemas::CAN_FRAME,
        &CanFrame {
            timestamp: t(),
            id: 0x42B,
            extended: false,
            remote: false,
            dlc: 1,
            data: "01".into(),
        },
    );
    let mut bad = v;
    bad["data"] = json!("0G");
    rejects(schemas::CAN_FRAME, bad);
    accepts(
        schemas::RECORDER_DIAGNOSTICS,
        &RecorderDiagnostics {
            timestamp: t(),
            frames_decoded: 7000,
            ..Default::default()
        },
    );
    let log = accepts(schemas::LOG, &Log::new(5, LogLevel::Warning, "RST missed"));
    assert_eq!(log["level"], 3);
}

#[test]
fn the_default_array_matches_its_schema() {
    let config: Value = serde_json::from_str(schemas::ARRAY_DEFAULT_JSON).unwrap();
    let v = validator(schemas::ARRAY_CONFIG);
    assert!(v.is_valid(&config));
    let written = serde_json::to_value(msas_mcap::ArrayConfig::default()).unwrap();
    assert!(v.is_valid(&written));
}

#[test]
fn every_schema_is_listed_once() {
    let mut names: Vec<&str> = schemas::ALL.iter().map(|s| s.name).collect();
    names.sort_unstable();
    names.dedup();
    assert_eq!(names.len(), schemas::ALL.len());
    for s in schemas::ALL {
        validator(s);
    }
}

#[test]
fn the_trackers_estimate() {
    let estimate = TrackEstimate {
        timestamp: t(),
        track_id: "A".into(),
        along_m: 1203.5,
        speed_mps: 14.2,
        sigma_m: 0.4,
        status: "tracking".into(),
    };
    let v = accepts(schemas::TRACK_ESTIMATE, &estimate);
    assert_eq!(v["track_id"], "A");
    // Backing: a negative speed is a speed.
    let backing = TrackEstimate {
        speed_mps: -4.0,
        status: "standstill".into(),
        ..estimate.clone()
    };
    accepts(schemas::TRACK_ESTIMATE, &backing);
    // A status is one of the four.
    let mut bad = v.clone();
    bad["status"] = json!("sure");
    rejects(schemas::TRACK_ESTIMATE, bad);
    let mut bad = v.clone();
    bad.as_object_mut().unwrap().remove("status");
    rejects(schemas::TRACK_ESTIMATE, bad);
    // Not yet told: an empty ID, never a missing one.
    let mut bad = v.clone();
    bad.as_object_mut().unwrap().remove("track_id");
    rejects(schemas::TRACK_ESTIMATE, bad);
    let mut bad = v;
    bad["sigma_m"] = json!(-1.0);
    rejects(schemas::TRACK_ESTIMATE, bad);
}
