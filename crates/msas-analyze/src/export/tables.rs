//! The tables of an export (CONTRACT §10): which topic goes into which table, the columns of
//! each, and one message turned into one row.

use msas_mcap::messages::{
    Acceleration, CanFrame, GnssVelocity, Imu, LocationFix, Log, MagneticField, NmeaSentence,
    RecorderDiagnostics,
};
use msas_mcap::topics::{self, parse_sensor_topic, SensorKind};
use msas_table::{Column, Kind, TableWriter, Value};

use crate::core::calfile::SensorCalibration;
use crate::error::{Error, Result};

/// One table of an export.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Table {
    /// Every magnetometer sample, PNI and KMX: `/msas/eNN/pni`, `/msas/eNN/kmx`.
    Magnetic,
    /// Every inertial sample: the KMX62 accelerometers (`/msas/eNN/kmx_acc`, `sensor` =
    /// `kmx`) and the Xsens (`/msas/eNN/imu`, `sensor` = `xsens`).
    Imu,
    /// `/gnss/fix`.
    GnssFix,
    /// `/gnss/velocity`.
    GnssVelocity,
    /// `/gnss/nmea`.
    Nmea,
    /// `/msas/diagnostics`.
    Diagnostics,
    /// `/msas/log`.
    Log,
    /// `/msas/can/raw`.
    CanRaw,
}

impl Table {
    /// Every table, in the order of the summary.
    pub const ALL: [Table; 8] = [
        Table::Magnetic,
        Table::Imu,
        Table::GnssFix,
        Table::GnssVelocity,
        Table::Nmea,
        Table::Diagnostics,
        Table::Log,
        Table::CanRaw,
    ];

    /// The table's folder name.
    pub fn name(self) -> &'static str {
        match self {
            Table::Magnetic => "magnetic",
            Table::Imu => "imu",
            Table::GnssFix => "gnss_fix",
            Table::GnssVelocity => "gnss_velocity",
            Table::Nmea => "nmea",
            Table::Diagnostics => "diagnostics",
            Table::Log => "log",
            Table::CanRaw => "can_raw",
        }
    }

    /// The table a topic's messages go into; `None` for a topic no table holds.
    pub fn of_topic(topic: &str) -> Option<Table> {
        if let Some((_, kind)) = parse_sensor_topic(topic) {
            return Some(match kind {
                SensorKind::Pni | SensorKind::Kmx => Table::Magnetic,
                SensorKind::KmxAcc | SensorKind::Imu => Table::Imu,
            });
        }
        Some(match topic {
            topics::GNSS_FIX => Table::GnssFix,
            topics::GNSS_VELOCITY => Table::GnssVelocity,
            topics::GNSS_NMEA => Table::Nmea,
            topics::DIAGNOSTICS => Table::Diagnostics,
            topics::LOG => Table::Log,
            topics::CAN_RAW => Table::CanRaw,
            _ => return None,
        })
    }

    /// The columns; `calibrated` adds the calibrated field to `magnetic`.
    pub fn columns(self, calibrated: bool) -> Vec<Column> {
        let c = Column::new;
        let mut columns = vec![c("log_time_ns", Kind::I64)];
        match self {
            Table::Magnetic => {
                columns.extend([
                    c("element", Kind::U8),
                    c("family", Kind::Str),
                    c("counter", Kind::U16),
                    c("x_ut", Kind::F64),
                    c("y_ut", Kind::F64),
                    c("z_ut", Kind::F64),
                    c("norm_ut", Kind::F64),
                    c("x_counts", Kind::I64),
                    c("y_counts", Kind::I64),
                    c("z_counts", Kind::I64),
                ]);
                if calibrated {
                    columns.extend([
                        c("x_cal_ut", Kind::F64),
                        c("y_cal_ut", Kind::F64),
                        c("z_cal_ut", Kind::F64),
                        c("norm_cal_ut", Kind::F64),
                    ]);
                }
            }
            Table::Imu => columns.extend([
                c("element", Kind::U8),
                c("sensor", Kind::Str),
                c("counter", Kind::U16),
                c("accel_x_mps2", Kind::F64),
                c("accel_y_mps2", Kind::F64),
                c("accel_z_mps2", Kind::F64),
                c("gyro_x_radps", Kind::OptF64),
                c("gyro_y_radps", Kind::OptF64),
                c("gyro_z_radps", Kind::OptF64),
            ]),
            Table::GnssFix => columns.extend([
                c("latitude_deg", Kind::F64),
                c("longitude_deg", Kind::F64),
                c("altitude_m", Kind::F64),
                c("position_covariance_type", Kind::U8),
                c("east_variance_m2", Kind::F64),
                c("north_variance_m2", Kind::F64),
                c("up_variance_m2", Kind::F64),
            ]),
            Table::GnssVelocity => {
                columns.extend([c("speed_mps", Kind::F64), c("course_deg", Kind::OptF64)])
            }
            Table::Nmea => {
                columns.extend([c("publish_time_ns", Kind::I64), c("sentence", Kind::Str)])
            }
            Table::Diagnostics => columns.extend([
                c("frames_decoded", Kind::U64),
                c("frames_raw", Kind::U64),
                c("lines_rejected", Kind::U64),
                c("nmea_checksum_errors", Kind::U64),
                c("incomplete_samples", Kind::U64),
                c("counter_gaps", Kind::U64),
                c("missed_rst", Kind::U64),
                c("samples_lost", Kind::U64),
                c("samples_lost_by_sensor", Kind::Str),
            ]),
            Table::Log => columns.extend([
                c("level", Kind::U8),
                c("name", Kind::Str),
                c("message", Kind::Str),
            ]),
            Table::CanRaw => columns.extend([
                c("publish_time_ns", Kind::I64),
                c("id", Kind::U32),
                c("extended", Kind::Bool),
                c("remote", Kind::Bool),
                c("dlc", Kind::U8),
                c("data_hex", Kind::Str),
            ]),
        }
        columns
    }
}

/// A topic as the exporter reads it: the table, and for sensor topics the element and family
/// (or sensor) name, with the calibration of a magnetometer when one is applied.
#[derive(Debug, Clone)]
pub struct Source {
    /// The table.
    pub table: Table,
    /// Element, for sensor topics.
    pub element: u8,
    /// `pni`, `kmx` (magnetic) or `kmx`, `xsens` (imu).
    pub label: &'static str,
    /// Whether `/msas/eNN/imu` (the Xsens) rather than `kmx_acc`.
    pub xsens: bool,
    /// Applied to a magnetometer's field for the calibrated columns.
    pub calibration: Option<SensorCalibration>,
}

impl Source {
    /// The source of a topic; `None` for a topic no table holds.
    pub fn of_topic(topic: &str) -> Option<Source> {
        let table = Table::of_topic(topic)?;
        let (element, kind) = parse_sensor_topic(topic).unwrap_or((0, SensorKind::Pni));
        let (label, xsens) = match (table, kind) {
            (Table::Magnetic, SensorKind::Pni) => ("pni", false),
            (Table::Magnetic, _) => ("kmx", false),
            (Table::Imu, SensorKind::Imu) => ("xsens", true),
            (Table::Imu, _) => ("kmx", false),
            _ => ("", false),
        };
        Some(Source {
            table,
            element,
            label,
            xsens,
            calibration: None,
        })
    }
}

fn time(ns: u64, what: &str) -> Result<i64> {
    i64::try_from(ns).map_err(|_| Error::Data(format!("{what}: log time {ns} ns is past 2262")))
}

fn decode<'a, T: serde::Deserialize<'a>>(
    data: &'a [u8],
    topic: &str,
    log_time_ns: u64,
) -> Result<T> {
    serde_json::from_slice(data).map_err(|e| {
        Error::Data(format!(
            "message on {topic} at {log_time_ns} ns is not its schema: {e}"
        ))
    })
}

fn norm(v: [f64; 3]) -> f64 {
    (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()
}

/// Appends the row of one message to its table.
pub fn append(
    writer: &mut TableWriter,
    source: &Source,
    topic: &str,
    log_time_ns: u64,
    publish_time_ns: u64,
    data: &[u8],
) -> Result<()> {
    let t = Value::I64(time(log_time_ns, topic)?);
    let row_error = |e: msas_table::Error| Error::Data(e.to_string());
    match source.table {
        Table::Magnetic => {
            let m: MagneticField = decode(data, topic, log_time_ns)?;
            let b = m.field_ut();
            let mut row = [
                t,
                Value::U8(m.element),
                Value::Str(source.label),
                Value::U16(m.counter),
                Value::F64(m.x),
                Value::F64(m.y),
                Value::F64(m.z),
                Value::F64(norm(b)),
                Value::I64(i64::from(m.raw[0])),
                Value::I64(i64::from(m.raw[1])),
                Value::I64(i64::from(m.raw[2])),
                t,
                t,
                t,
                t,
            ];
            let mut n = 11;
            if let Some(c) = &source.calibration {
                let cal = c.apply(b);
                row[11..].copy_from_slice(&[
                    Value::F64(cal[0]),
                    Value::F64(cal[1]),
                    Value::F64(cal[2]),
                    Value::F64(norm(cal)),
                ]);
                n = 15;
            }
            writer.append(&row[..n]).map_err(row_error)
        }
        Table::Imu => {
            let (element, counter, accel, gyro) = if source.xsens {
                let m: Imu = decode(data, topic, log_time_ns)?;
                (
                    m.element,
                    m.counter,
                    [m.accel.x, m.accel.y, m.accel.z],
                    m.gyro,
                )
            } else {
                let m: Acceleration = decode(data, topic, log_time_ns)?;
                (m.element, m.counter, [m.x, m.y, m.z], None)
            };
            writer
                .append(&[
                    t,
                    Value::U8(element),
                    Value::Str(source.label),
                    Value::U16(counter),
                    Value::F64(accel[0]),
                    Value::F64(accel[1]),
                    Value::F64(accel[2]),
                    Value::OptF64(gyro.map(|g| g.x)),
                    Value::OptF64(gyro.map(|g| g.y)),
                    Value::OptF64(gyro.map(|g| g.z)),
                ])
                .map_err(row_error)
        }
        Table::GnssFix => {
            let m: LocationFix = decode(data, topic, log_time_ns)?;
            writer
                .append(&[
                    t,
                    Value::F64(m.latitude),
                    Value::F64(m.longitude),
                    Value::F64(m.altitude),
                    Value::U8(m.position_covariance_type),
                    Value::F64(m.position_covariance[0]),
                    Value::F64(m.position_covariance[4]),
                    Value::F64(m.position_covariance[8]),
                ])
                .map_err(row_error)
        }
        Table::GnssVelocity => {
            let m: GnssVelocity = decode(data, topic, log_time_ns)?;
            writer
                .append(&[t, Value::F64(m.speed_mps), Value::OptF64(m.course_deg)])
                .map_err(row_error)
        }
        Table::Nmea => {
            let m: NmeaSentence = decode(data, topic, log_time_ns)?;
            writer
                .append(&[
                    t,
                    Value::I64(time(publish_time_ns, topic)?),
                    Value::Str(&m.sentence),
                ])
                .map_err(row_error)
        }
        Table::Diagnostics => {
            let m: RecorderDiagnostics = decode(data, topic, log_time_ns)?;
            let by_sensor = serde_json::to_string(&m.samples_lost_by_sensor)
                .map_err(|e| Error::Data(e.to_string()))?;
            writer
                .append(&[
                    t,
                    Value::U64(m.frames_decoded),
                    Value::U64(m.frames_raw),
                    Value::U64(m.lines_rejected),
                    Value::U64(m.nmea_checksum_errors),
                    Value::U64(m.incomplete_samples),
                    Value::U64(m.counter_gaps),
                    Value::U64(m.missed_rst),
                    Value::U64(m.samples_lost),
                    Value::Str(&by_sensor),
                ])
                .map_err(row_error)
        }
        Table::Log => {
            let m: Log = decode(data, topic, log_time_ns)?;
            writer
                .append(&[
                    t,
                    Value::U8(m.level),
                    Value::Str(&m.name),
                    Value::Str(&m.message),
                ])
                .map_err(row_error)
        }
        Table::CanRaw => {
            let m: CanFrame = decode(data, topic, log_time_ns)?;
            writer
                .append(&[
                    t,
                    Value::I64(time(publish_time_ns, topic)?),
                    Value::U32(m.id),
                    Value::Bool(m.extended),
                    Value::Bool(m.remote),
                    Value::U8(m.dlc),
                    Value::Str(&m.data),
                ])
                .map_err(row_error)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_topic_of_a_recording_has_its_table() {
        for (topic, table, label) in [
            ("/msas/e01/pni", Table::Magnetic, "pni"),
            ("/msas/e11/kmx", Table::Magnetic, "kmx"),
            ("/msas/e03/kmx_acc", Table::Imu, "kmx"),
            ("/msas/e06/imu", Table::Imu, "xsens"),
            ("/gnss/fix", Table::GnssFix, ""),
            ("/gnss/velocity", Table::GnssVelocity, ""),
            ("/gnss/nmea", Table::Nmea, ""),
            ("/msas/diagnostics", Table::Diagnostics, ""),
            ("/msas/log", Table::Log, ""),
            ("/msas/can/raw", Table::CanRaw, ""),
        ] {
            let source = Source::of_topic(topic).expect(topic);
            assert_eq!((source.table, source.label), (table, label), "{topic}");
        }
        assert!(Source::of_topic("/other").is_none());
    }

    #[test]
    fn calibrated_columns_come_only_with_a_calibration() {
        let names = |c: bool| -> Vec<String> {
            Table::Magnetic
                .columns(c)
                .into_iter()
                .map(|c| c.name)
                .collect()
        };
        assert!(!names(false).iter().any(|n| n.contains("cal")));
        assert_eq!(
            &names(true)[11..],
            ["x_cal_ut", "y_cal_ut", "z_cal_ut", "norm_cal_ut"]
        );
    }
}
