//! The JSON Schemas of every message type, embedded from the workspace's `schemas/` folder.
//!
//! Schema encoding is `jsonschema` and message encoding `json` (CONTRACT §5), which Foxglove
//! reads with no setup. `foxglove.LocationFix` and `foxglove.Log` are Foxglove's published
//! schemas, unchanged, so the Map and Log panels recognise the topics.

/// A schema as written into the MCAP file.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SchemaDef {
    /// Schema name, e.g. `msas.MagneticField`.
    pub name: &'static str,
    /// The JSON Schema text.
    pub json: &'static str,
}

/// MCAP schema encoding of every schema here.
pub const SCHEMA_ENCODING: &str = "jsonschema";
/// MCAP message encoding of every channel here.
pub const MESSAGE_ENCODING: &str = "json";

macro_rules! schema {
    ($(#[$doc:meta])* $const:ident, $name:literal) => {
        $(#[$doc])*
        pub const $const: SchemaDef = SchemaDef {
            name: $name,
            json: include_str!(concat!("../../../schemas/", $name, ".json")),
        };
    };
}

schema!(
    /// One magnetometer sample.
    MAGNETIC_FIELD,
    "msas.MagneticField"
);
schema!(
    /// One KMX62 accelerometer sample.
    ACCELERATION,
    "msas.Acceleration"
);
schema!(
    /// One Xsens sample.
    IMU,
    "msas.Imu"
);
schema!(
    /// GNSS speed and course.
    GNSS_VELOCITY,
    "msas.GnssVelocity"
);
schema!(
    /// One raw NMEA sentence.
    NMEA_SENTENCE,
    "msas.NmeaSentence"
);
schema!(
    /// One undecoded CAN frame.
    CAN_FRAME,
    "msas.CanFrame"
);
schema!(
    /// Cumulative recorder statistics.
    RECORDER_DIAGNOSTICS,
    "msas.RecorderDiagnostics"
);
schema!(
    /// Foxglove's GNSS fix, as published.
    LOCATION_FIX,
    "foxglove.LocationFix"
);
schema!(
    /// Foxglove's log message, as published.
    LOG,
    "foxglove.Log"
);

schema!(
    /// The tracker's estimate.
    TRACK_ESTIMATE,
    "msas.TrackEstimate"
);

/// Every schema this crate knows.
pub const ALL: [SchemaDef; 10] = [
    MAGNETIC_FIELD,
    ACCELERATION,
    IMU,
    GNSS_VELOCITY,
    NMEA_SENTENCE,
    CAN_FRAME,
    RECORDER_DIAGNOSTICS,
    LOCATION_FIX,
    LOG,
    TRACK_ESTIMATE,
];

/// The JSON Schema of the array configuration file (`--array`).
pub const ARRAY_CONFIG: SchemaDef = SchemaDef {
    name: "msas.ArrayConfig",
    json: include_str!("../../../schemas/msas.ArrayConfig.json"),
};

/// The default array configuration (11 elements, −1 m to +1 m), as shipped.
pub const ARRAY_DEFAULT_JSON: &str = include_str!("../../../schemas/array.default.json");
