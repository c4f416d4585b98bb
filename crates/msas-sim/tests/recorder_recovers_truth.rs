//! msas-record converts every scenario and recovers the truth: every sample that was sent and
//! not lost is in the recording with its exact counts at its exact time, and the recorder's
//! counts of faults are the simulator's.
#![allow(clippy::unwrap_used)]

use std::collections::{BTreeMap, BTreeSet};

use msas_mcap::messages::{Imu, MagneticField};
use msas_mcap::Recording;
use msas_record::{convert_file, ConvertFileOptions};
use msas_sim::calibration::CalibrationOptions;
use msas_sim::capture::{ElementReading, Faults};
use msas_sim::drive::DriveOptions;
use msas_sim::station::StationOptions;
use msas_sim::truth::Truth;
use msas_sim::{simulate, Scenario, SimOptions};
use msas_wire::can::msg;

/// (topic, sample index) → raw counts.
type Expected = BTreeMap<(String, u64), [i32; 3]>;

fn run(scenario: Scenario, faults: Faults) -> (Truth, Expected, Expected, msas_record::Report) {
    let dir = tempfile::tempdir().unwrap();
    let capture = dir.path().join("capture.txt");
    let options = SimOptions {
        seed: 7,
        faults,
        ..SimOptions::default()
    };
    let mut sent: Vec<(u64, Vec<ElementReading>)> = Vec::new();
    let out = simulate(
        &scenario,
        &options,
        std::fs::File::create(&capture).unwrap(),
        &mut |i, r| sent.push((i, r.to_vec())),
    )
    .unwrap();
    let truth = out.truth;
    let lost: BTreeSet<(u64, u8, u8)> = truth
        .faults
        .dropped_frames
        .iter()
        .chain(&truth.faults.corrupted_frames)
        .map(|f| (f.index, f.element, f.msg))
        .collect();
    let ok = |i: u64, e: u8, msgs: &[u8]| msgs.iter().all(|m| !lost.contains(&(i, e, *m)));
    let mut expected = Expected::new();
    let mut imu = Expected::new();
    for (i, readings) in &sent {
        for r in readings {
            if let (Some(p), true) = (r.pni, ok(*i, r.element, &[msg::PNI_XY, msg::PNI_Z])) {
                expected.insert((format!("/msas/e{:02}/pni", r.element), *i), p);
            }
            if let (Some(k), true) = (r.kmx, ok(*i, r.element, &[msg::KMX_MAG])) {
                expected.insert(
                    (format!("/msas/e{:02}/kmx", r.element), *i),
                    k.map(i32::from),
                );
            }
            let halves = [msg::XSENS_ACC_A, msg::XSENS_ACC_B];
            if let (Some(a), true) = (r.xsens_accel, ok(*i, r.element, &halves)) {
                imu.insert(
                    (format!("/msas/e{:02}/imu", r.element), *i),
                    a.map(|v| v.to_bits() as i32),
                );
            }
        }
    }
    let output = dir.path().join("out.mcap");
    let report = convert_file(
        &capture,
        &output,
        &ConvertFileOptions::default(),
        &mut |_| {},
    )
    .unwrap();
    let recording = Recording::open(&output).unwrap();
    let start = truth.start_unix_ns;
    let index = |t: u64| {
        assert_eq!((t - start) % 5_000_000, 0, "off the 5 ms grid");
        (t - start) / 5_000_000
    };
    let mut got = Expected::new();
    let topics: Vec<String> = recording
        .topics()
        .into_iter()
        .map(|t| t.topic)
        .filter(|t| t.ends_with("/pni") || t.ends_with("/kmx"))
        .collect();
    for topic in &topics {
        for m in recording.messages::<MagneticField>(&[topic]).unwrap() {
            let m = m.unwrap();
            got.insert((topic.clone(), index(m.log_time_ns)), m.message.raw);
        }
    }
    assert_eq!(got.len(), expected.len(), "number of magnetometer samples");
    assert!(got == expected, "every magnetometer sample, value and time");
    let mut got_imu = Expected::new();
    for m in recording.messages::<Imu>(&["/msas/e06/imu"]).unwrap() {
        let m = m.unwrap();
        let a = [m.message.accel.x, m.message.accel.y, m.message.accel.z];
        got_imu.insert(
            ("/msas/e06/imu".to_owned(), index(m.log_time_ns)),
            a.map(|v| (v as f32).to_bits() as i32),
        );
    }
    assert!(got_imu == imu, "every Xsens sample");
    (truth, expected, got, report)
}

fn small_drive() -> Scenario {
    Scenario::Drive(DriveOptions {
        runs: 1,
        route_length_m: 40.0,
        ..DriveOptions::default()
    })
}

#[test]
fn a_clean_drive_is_recovered_sample_for_sample() {
    let (truth, expected, _, report) = run(small_drive(), Faults::default());
    assert_eq!(expected.len() as u64, truth.samples * 22);
    assert_eq!(report.counters.lines_rejected(), 0);
    assert_eq!(report.topic_counts["/gnss/fix"], truth.samples / 200);
}

#[test]
fn a_station_stay_and_a_calibration_session_are_recovered() {
    run(
        Scenario::Station(StationOptions {
            duration_s: 6,
            trains: 1,
            ..StationOptions::default()
        }),
        Faults::default(),
    );
    run(
        Scenario::Calibration(CalibrationOptions {
            poses: 3,
            still_s: 1.0,
            turn_s: 1.0,
            ..CalibrationOptions::default()
        }),
        Faults::default(),
    );
}

#[test]
fn with_every_fault_the_recorder_counts_what_the_simulator_did() {
    let faults = Faults::parse("drop=0.002,missed-rst=2,corrupt=0.003,gnss-outage=4+5").unwrap();
    let (truth, expected, _, report) = run(small_drive(), faults);
    let f = &truth.faults;
    // Every sample the faults cost is counted against its sensor.
    let mut lost_by_sensor = BTreeMap::new();
    for e in 1..=11u8 {
        for suffix in ["pni", "kmx"] {
            let topic = format!("/msas/e{e:02}/{suffix}");
            let kept = expected.keys().filter(|(t, _)| *t == topic).count() as u64;
            lost_by_sensor.insert(format!("e{e:02}/{suffix}"), truth.samples - kept);
        }
    }
    assert!(lost_by_sensor.values().sum::<u64>() > 100);
    let magnetometers: BTreeMap<String, u64> = (report.counters.samples_lost.iter())
        .filter(|(sensor, _)| !sensor.ends_with("/imu"))
        .map(|(sensor, n)| (sensor.clone(), *n))
        .collect();
    assert_eq!(magnetometers, lost_by_sensor);
    assert!(!f.dropped_frames.is_empty() && !f.damaged_lines.is_empty());
    assert_eq!(f.missed_rst_s.len(), 2);
    assert_eq!(report.counters.missed_rst, 2);
    for reason in msas_wire::reject::Reject::ALL {
        assert_eq!(
            report.rejected(reason),
            f.expected_rejects.get(reason.name()).copied().unwrap_or(0),
            "{}",
            reason.name()
        );
    }
    assert_eq!(
        report.topic_counts["/gnss/fix"],
        truth.samples / 200 - 5,
        "no fix during the outage"
    );
}

#[test]
fn gnss_fixes_are_within_a_metre_of_the_truth_at_the_pps() {
    gnss_against_truth(msas_sim::world::World::ideal(false), 0.15, 0.0..0.05);
    // The default world's receiver lags, has a scale error and more noise: its speed is
    // further from the truth, as a u-blox M8's is.
    gnss_against_truth(msas_sim::world::World::CAR, 0.6, 0.06..0.25);
}

/// Simulates a short drive in `world` and records it: every fix within a metre of the
/// truth, every speed within `max_speed_error_mps`, their RMS error within `rms_mps`.
fn gnss_against_truth(
    world: msas_sim::world::World,
    max_speed_error_mps: f64,
    rms_mps: std::ops::Range<f64>,
) {
    use msas_mcap::messages::{GnssVelocity, LocationFix};
    let dir = tempfile::tempdir().unwrap();
    let (written, truth) = msas_sim::simulate_to_dir(
        &Scenario::Drive(DriveOptions {
            runs: 1,
            route_length_m: 60.0,
            world,
            ..DriveOptions::default()
        }),
        &SimOptions::default(),
        dir.path(),
    )
    .unwrap();
    let output = dir.path().join("out.mcap");
    convert_file(
        &written.capture,
        &output,
        &ConvertFileOptions::default(),
        &mut |_| {},
    )
    .unwrap();
    let recording = Recording::open(&output).unwrap();
    let pps = truth.drive.unwrap().pps;
    let fixes: Vec<_> = recording
        .messages::<LocationFix>(&["/gnss/fix"])
        .unwrap()
        .map(|m| m.unwrap())
        .collect();
    assert_eq!(fixes.len(), pps.len());
    for (fix, truth) in fixes.iter().zip(&pps) {
        assert_eq!(fix.log_time_ns, truth.utc_s as u64 * 1_000_000_000);
        let [east_m, north_m] = msas_geo::LocalPlane::new(truth.lat, truth.lon)
            .to_plane(fix.message.latitude, fix.message.longitude);
        let error_m = north_m.hypot(east_m);
        assert!(error_m < 1.0, "fix error {error_m} m at {}", truth.utc_s);
    }
    let speeds: Vec<_> = recording
        .messages::<GnssVelocity>(&["/gnss/velocity"])
        .unwrap()
        .map(|m| m.unwrap().message.speed_mps)
        .collect();
    assert_eq!(speeds.len(), pps.len(), "one velocity a second");
    let mut squares = 0.0;
    for (v, truth) in speeds.iter().zip(&pps) {
        assert!(
            (v - truth.speed_mps).abs() < max_speed_error_mps,
            "speed {v} vs {}",
            truth.speed_mps
        );
        squares += (v - truth.speed_mps).powi(2);
    }
    let rms = (squares / speeds.len() as f64).sqrt();
    assert!(
        rms_mps.contains(&rms),
        "speed error RMS {rms} m/s, not in {rms_mps:?}"
    );
}

/// The PNI µT of a small drive simulated and recorded with `array`, by (topic, log time).
fn pni_ut(array: &msas_mcap::ArrayConfig) -> BTreeMap<(String, u64), [f64; 3]> {
    let dir = tempfile::tempdir().unwrap();
    let capture = dir.path().join("capture.txt");
    let options = SimOptions {
        seed: 11,
        array: array.clone(),
        ..SimOptions::default()
    };
    simulate(
        &small_drive(),
        &options,
        std::fs::File::create(&capture).unwrap(),
        &mut |_, _| {},
    )
    .unwrap();
    let output = dir.path().join("out.mcap");
    let convert = ConvertFileOptions {
        array: Some(array.clone()),
        ..ConvertFileOptions::default()
    };
    convert_file(&capture, &output, &convert, &mut |_| {}).unwrap();
    let recording = Recording::open(&output).unwrap();
    let topics: Vec<String> = (1..=array.elements)
        .map(|e| format!("/msas/e{e:02}/pni"))
        .collect();
    let topics: Vec<&str> = topics.iter().map(String::as_str).collect();
    recording
        .messages::<MagneticField>(&topics)
        .unwrap()
        .map(|m| {
            let m = m.unwrap();
            let v = &m.message;
            ((m.topic.to_string(), m.log_time_ns), [v.x, v.y, v.z])
        })
        .collect()
}

#[test]
fn a_changed_sensor_scale_in_the_array_file_decodes_to_the_same_field() {
    let default = msas_mcap::ArrayConfig::default();
    let mut coarse = default.clone();
    // The RM3100 at cycle count 200 counts 75 per µT instead of 38; the KMX62 at ±2400 µT.
    coarse.scales.pni_mag_ut_per_count = 1.0 / 75.0;
    coarse.scales.kmx_mag_ut_per_count = 2400.0 / 32768.0;
    let (a, b) = (pni_ut(&default), pni_ut(&coarse));
    assert_eq!(a.len(), b.len());
    assert!(!a.is_empty());
    // Same seed, same field and noise: the two differ by the rounding to counts alone.
    let tolerance_ut = 0.5 / 38.0 + 0.5 / 75.0 + 1e-9;
    for (key, va) in &a {
        let vb = b[key];
        for axis in 0..3 {
            assert!(
                (va[axis] - vb[axis]).abs() <= tolerance_ut,
                "{key:?} axis {axis}: {} µT with 1/38, {} µT with 1/75",
                va[axis],
                vb[axis]
            );
        }
    }
}
