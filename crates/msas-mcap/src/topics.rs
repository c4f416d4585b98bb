//! Topic names of an MSAS recording (CONTRACT §5), in one place.

/// GNSS position fixes, `foxglove.LocationFix`.
pub const GNSS_FIX: &str = "/gnss/fix";
/// GNSS speed and course over ground, `msas.GnssVelocity`.
pub const GNSS_VELOCITY: &str = "/gnss/velocity";
/// Every NMEA sentence with a valid checksum, `msas.NmeaSentence`.
pub const GNSS_NMEA: &str = "/gnss/nmea";
/// CAN frames that were not decoded, `msas.CanFrame`.
pub const CAN_RAW: &str = "/msas/can/raw";
/// Cumulative recorder statistics, `msas.RecorderDiagnostics`.
pub const DIAGNOSTICS: &str = "/msas/diagnostics";
/// Human-readable warnings, `foxglove.Log`.
pub const LOG: &str = "/msas/log";
/// The tracker's position estimate (`foxglove.LocationFix`, written by `msas-analyze track`).
pub const LOCALIZATION: &str = "/msas/localization";
/// The tracker's track estimate (`msas.TrackEstimate`).
pub const TRACK: &str = "/msas/track";
/// The tracker's topics with their schemas, as `track.mcap` has them.
pub const TRACKER: [(&str, crate::schemas::SchemaDef); 2] = [
    (LOCALIZATION, crate::schemas::LOCATION_FIX),
    (TRACK, crate::schemas::TRACK_ESTIMATE),
];

/// The per-element sensor streams of the array.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum SensorKind {
    /// PNI RM3100 magnetometer, `msas.MagneticField`.
    Pni,
    /// Kionix KMX62 magnetometer, `msas.MagneticField`.
    Kmx,
    /// Kionix KMX62 accelerometer, `msas.Acceleration`.
    KmxAcc,
    /// Xsens MTi-1 inertial unit, `msas.Imu`.
    Imu,
}

impl SensorKind {
    /// All kinds, in topic order.
    pub const ALL: [SensorKind; 4] = [
        SensorKind::Pni,
        SensorKind::Kmx,
        SensorKind::KmxAcc,
        SensorKind::Imu,
    ];

    /// The last component of the topic name (`pni`, `kmx`, `kmx_acc`, `imu`).
    pub fn suffix(self) -> &'static str {
        match self {
            SensorKind::Pni => "pni",
            SensorKind::Kmx => "kmx",
            SensorKind::KmxAcc => "kmx_acc",
            SensorKind::Imu => "imu",
        }
    }

    /// The schema name of this kind's messages.
    pub fn schema_name(self) -> &'static str {
        match self {
            SensorKind::Pni | SensorKind::Kmx => crate::schemas::MAGNETIC_FIELD.name,
            SensorKind::KmxAcc => crate::schemas::ACCELERATION.name,
            SensorKind::Imu => crate::schemas::IMU.name,
        }
    }
}

/// The topic of one element's sensor stream: `/msas/eNN/<kind>`.
///
/// ```
/// use msas_mcap::topics::{sensor_topic, SensorKind};
/// assert_eq!(sensor_topic(3, SensorKind::Pni), "/msas/e03/pni");
/// assert_eq!(sensor_topic(11, SensorKind::KmxAcc), "/msas/e11/kmx_acc");
/// ```
pub fn sensor_topic(element: u8, kind: SensorKind) -> String {
    format!("/msas/e{element:02}/{}", kind.suffix())
}

/// The sensor key used in `calibration.json` and in results: `eNN/pni` or `eNN/kmx`.
pub fn sensor_key(element: u8, kind: SensorKind) -> String {
    format!("e{element:02}/{}", kind.suffix())
}

/// Parses a sensor topic back into its element and kind; `None` for any other topic.
///
/// ```
/// use msas_mcap::topics::{parse_sensor_topic, SensorKind};
/// assert_eq!(parse_sensor_topic("/msas/e06/imu"), Some((6, SensorKind::Imu)));
/// assert_eq!(parse_sensor_topic("/gnss/fix"), None);
/// ```
pub fn parse_sensor_topic(topic: &str) -> Option<(u8, SensorKind)> {
    let rest = topic.strip_prefix("/msas/e")?;
    let (number, suffix) = rest.split_once('/')?;
    if number.len() != 2 || !number.bytes().all(|b| b.is_ascii_digit()) {
        return None;
    }
    let element: u8 = number.parse().ok()?;
    let kind = SensorKind::ALL.into_iter().find(|k| k.suffix() == suffix)?;
    Some((element, kind))
}
