//! Calibration of a simulated session recovers the simulator's true A and b, and bad inputs
//! give the documented errors.
#![allow(clippy::unwrap_used)]

use std::path::{Path, PathBuf};

use msas_analyze::calibrate::fit::Method;
use msas_analyze::calibrate::{run, CalibrateOptions, CalibrateReport};
use msas_sim::calibration::CalibrationOptions;
use msas_sim::truth::Truth;
use msas_sim::{simulate_to_dir, Scenario, SimOptions};

struct Session {
    _dir: tempfile::TempDir,
    mcap: PathBuf,
    poses: PathBuf,
    truth: Truth,
    out: PathBuf,
}

/// A session in the linear world (uniform field, linear sensors without drift): what the fit
/// must recover exactly.
fn session(poses: usize) -> Session {
    session_in(
        CalibrationOptions {
            poses,
            still_s: 1.5,
            turn_s: 0.5,
            world: msas_sim::calibration::SessionWorld::IDEAL,
        },
        1,
    )
}

fn session_in(scenario: CalibrationOptions, seed: u64) -> Session {
    let dir = tempfile::tempdir().unwrap();
    let scenario = Scenario::Calibration(scenario);
    let sim = SimOptions {
        seed,
        ..SimOptions::default()
    };
    let (written, truth) = simulate_to_dir(&scenario, &sim, dir.path()).unwrap();
    let mcap = dir.path().join("calibration.mcap");
    msas_record::convert_file(
        &written.capture,
        &mcap,
        &msas_record::ConvertFileOptions::default(),
        &mut |_| {},
    )
    .unwrap();
    Session {
        out: dir.path().join("out/calibration.json"),
        poses: written.poses.unwrap(),
        mcap,
        truth,
        _dir: dir,
    }
}

fn options(s: &Session, reference: Option<&Path>, method: Method) -> CalibrateOptions {
    CalibrateOptions {
        recording: s.mcap.clone(),
        reference: reference.map(Path::to_path_buf),
        method,
        readings_per_pose: 100,
        field_ut: None,
        draws: 5,
        output: s.out.clone(),
        keep_worse: false,
        existing: msas_output::Existing::Replace,
    }
}

fn calibrate(s: &Session, reference: Option<&Path>, method: Method) -> CalibrateReport {
    run(&options(s, reference, method), &mut |_, _| {}).unwrap()
}

/// Bounds on the recovered parameters: ten times the standard error of a fit over 24 poses
/// of 100 averaged readings (σ/√100 per axis: 0.002 µT PNI, 0.05 µT KMX; the fluxgate adds
/// 0.003 µT), so a correct fit passes and a wrong one cannot.
fn bounds(family: &str) -> (f64, f64) {
    match family {
        "pni" => (1e-3, 0.05),
        _ => (1e-2, 0.5),
    }
}

#[test]
fn the_reference_fit_recovers_the_true_distortion_of_every_sensor() {
    let s = session(24);
    let report = calibrate(&s, Some(&s.poses), Method::Reference);
    assert_eq!(report.sensors.len(), 22);
    for r in &report.sensors {
        let key = r.id.key();
        let truth = &s.truth.sensors[&key];
        let (a_bound, b_bound) = bounds(r.id.family.name());
        for i in 0..3 {
            for j in 0..3 {
                let e = (r.a[i][j] - truth.a[i][j]).abs();
                assert!(e < a_bound, "{key} A[{i}][{j}] off by {e}");
            }
            let e = (r.b[i] - truth.b[i]).abs();
            assert!(e < b_bound, "{key} b[{i}] off by {e} µT");
        }
        assert_eq!(r.poses_used, 24);
        // At or below the thesis's figures after calibration: 1.8 µT PNI, 2.9 µT KMX.
        let thesis = if r.id.family.name() == "pni" {
            1.8
        } else {
            2.9
        };
        assert!(
            r.norm_error_after_max_ut <= thesis,
            "{key}: {}",
            r.norm_error_after_max_ut
        );
        assert!(r.norm_error_before_max_ut > r.norm_error_after_max_ut * 10.0);
        assert!(r.leave_one_out_max_ut.unwrap() < thesis);
    }
    // The poses analysis falls with the number of poses, as Table 3.1 does.
    let first = &report.poses_analysis[1].max_error_ut["kmx"];
    let last = &report.poses_analysis.last().unwrap().max_error_ut["kmx"];
    assert_eq!(report.poses_analysis[1].poses, 4);
    assert!(first > last, "{first} > {last}");
    for f in &report.written {
        assert!(f.exists(), "{}", f.display());
    }
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&s.out).unwrap()).unwrap();
    assert_eq!(json["sensors"]["e11/kmx"]["A"].as_array().unwrap().len(), 3);
    // The file is what every other command loads.
    let loaded = msas_analyze::core::calfile::CalibrationFile::load(&s.out).unwrap();
    assert_eq!(loaded.sensors.len(), 22);
}

#[test]
fn without_a_reference_the_ellipsoid_finds_the_offsets_from_still_periods() {
    let s = session(24);
    let report = calibrate(&s, None, Method::Ellipsoid);
    assert_eq!(report.poses.len(), 24, "still periods found");
    for r in &report.sensors {
        let key = r.id.key();
        let truth = &s.truth.sensors[&key];
        // The ellipsoid's centre is where the sensor reads when the true field is zero:
        // m₀ = −A⁻¹ b. Compare centres; A's rotation part is not observable from norms.
        let centre = |a: [[f64; 3]; 3], b: [f64; 3]| {
            let m = nalgebra::Matrix3::from_fn(|i, j| a[i][j]);
            let c = -(m.try_inverse().unwrap() * nalgebra::Vector3::from(b));
            [c[0], c[1], c[2]]
        };
        let (got, want) = (centre(r.a, r.b), centre(truth.a, truth.b));
        let (_, b_bound) = bounds(r.id.family.name());
        for k in 0..3 {
            assert!(
                (got[k] - want[k]).abs() < 2.0 * b_bound,
                "{key} centre {got:?} vs {want:?}"
            );
        }
        let thesis = if r.id.family.name() == "pni" {
            1.8
        } else {
            2.9
        };
        assert!(r.norm_error_after_max_ut < thesis, "{key}");
    }
}

#[test]
fn the_ellipsoid_is_compared_with_the_reference_fit_on_the_same_data() {
    let s = session(24);
    let report = calibrate(&s, Some(&s.poses), Method::Ellipsoid);
    for r in &report.sensors {
        let c = r.compared_with.as_ref().unwrap();
        assert_eq!((r.method, c.method), ("ellipsoid", "reference"));
        assert!(r.norm_error_after_max_ut < 2.9 && c.norm_error_max_ut < 2.9);
    }
    assert!(msas_analyze::calibrate::table(&report)
        .contains("ellipsoid (no reference) against the reference fit"));
}

#[track_caller]
/// The thesis's session (chapter 3), over three seeds of the default session world (the
/// site's gradient, the sensors' nonlinearity and drift): after calibration the largest norm
/// error is of the order the thesis reports (PNI ±1.8 µT, KMX ±2.9 µT: bands 0.5-3 and 1-5 µT),
/// the KMX's above the PNI's, and it falls with the number of poses (Table 3.1). The linear
/// world on the same seed leaves almost nothing.
#[test]
fn the_default_session_leaves_the_thesis_residuals_over_three_seeds() {
    for seed in [1, 2, 3] {
        let s = session_in(CalibrationOptions::default(), seed);
        let report = calibrate(&s, Some(&s.poses), Method::Reference);
        let worst = |family: &str| {
            (report.sensors.iter())
                .filter(|r| r.id.key().ends_with(family))
                .map(|r| r.norm_error_after_max_ut)
                .fold(0.0, f64::max)
        };
        let (pni, kmx) = (worst("pni"), worst("kmx"));
        assert!((0.5..=3.0).contains(&pni), "seed {seed}: PNI {pni} µT");
        assert!((1.0..=5.0).contains(&kmx), "seed {seed}: KMX {kmx} µT");
        assert!(kmx > pni, "seed {seed}: KMX {kmx} vs PNI {pni}");
        let at = |poses: usize, family: &str| {
            (report.poses_analysis.iter())
                .find(|r| r.poses == poses)
                .map(|r| r.max_error_ut[family])
                .unwrap_or_else(|| panic!("no row for {poses} poses"))
        };
        for family in ["pni", "kmx"] {
            assert!(
                at(5, family) > at(11, family) && at(11, family) > at(42, family),
                "seed {seed} {family}"
            );
        }
    }
    let ideal = session_in(
        CalibrationOptions {
            world: msas_sim::calibration::SessionWorld::IDEAL,
            ..CalibrationOptions::default()
        },
        1,
    );
    let report = calibrate(&ideal, Some(&ideal.poses), Method::Reference);
    for r in &report.sensors {
        assert!(
            r.norm_error_after_max_ut < 0.3,
            "{} {}",
            r.id.key(),
            r.norm_error_after_max_ut
        );
    }
}

fn fails(s: &Session, poses_csv: &str, expect: &str) {
    let path = s.out.with_file_name("poses.csv");
    std::fs::create_dir_all(path.parent().unwrap()).unwrap();
    std::fs::write(&path, poses_csv).unwrap();
    let err = run(&options(s, Some(&path), Method::Reference), &mut |_, _| {})
        .unwrap_err()
        .to_string();
    assert!(err.contains(expect), "{err:?} does not say {expect:?}");
    assert!(!s.out.exists(), "nothing written on error");
}

#[test]
fn bad_references_give_the_documented_errors() {
    let s = session(5);
    let csv = std::fs::read_to_string(&s.poses).unwrap();
    let lines: Vec<&str> = csv.lines().collect();
    fails(&s, &lines[..4].join("\n"), "at least 4 independent poses");
    fails(
        &s,
        "time,x,y,z\n1,2,3,4\n",
        "header must be unix_time_s,x_ut,y_ut,z_ut",
    );
    fails(
        &s,
        "unix_time_s,x_ut,y_ut,z_ut\n1,2,3\n",
        ":2: expected four numbers",
    );
    fails(
        &s,
        "unix_time_s,x_ut,y_ut,z_ut\n100,20,0,43\n200,0,20,43\n300,-20,0,43\n400,0,-20,43\n",
        "no reference pose matched",
    );
    let err = run(&options(&s, None, Method::Reference), &mut |_, _| {})
        .unwrap_err()
        .to_string();
    assert!(err.contains("needs --reference"), "{err}");
}

/// A recording built in memory: element 1's PNI turning about Z only (coplanar attitudes),
/// element 2's PNI with data only before the poses.
#[test]
fn coplanar_attitudes_and_a_sensor_without_data_are_errors() {
    use msas_mcap::messages::{MagneticField, Timestamp};
    use msas_mcap::{schemas, RecordingWriter, WriterOptions};
    let dir = tempfile::tempdir().unwrap();
    let write = |name: &str, silent_second: bool| {
        let path = dir.path().join(name);
        let mut w = RecordingWriter::new(
            std::fs::File::create(&path).unwrap(),
            "test",
            WriterOptions::default(),
        )
        .unwrap();
        let e1 = w.channel("/msas/e01/pni", schemas::MAGNETIC_FIELD).unwrap();
        let e2 = w.channel("/msas/e02/pni", schemas::MAGNETIC_FIELD).unwrap();
        let mut csv = String::from("unix_time_s,x_ut,y_ut,z_ut\n");
        let t0 = 1_565_006_400u64;
        for pose in 0..8u64 {
            let angle = pose as f64 * 0.7;
            let field = if silent_second {
                // Spread over the sphere: element 1 calibrates, element 2 is the problem.
                let z = -1.0 + 2.0 * (pose as f64 + 0.5) / 8.0;
                let r = (1.0 - z * z).sqrt();
                [48.0 * r * angle.cos(), 48.0 * r * angle.sin(), 48.0 * z]
            } else {
                [20.0 * angle.cos(), 20.0 * angle.sin(), 43.6]
            };
            for k in 0..400u64 {
                let t = (t0 + pose * 2) * 1_000_000_000 + k * 5_000_000;
                let m = MagneticField::new(Timestamp::from_ns(t), 1, k as u16, field, [0; 3]);
                w.write(e1, t, t, &m).unwrap();
                if !silent_second || pose == 0 && k < 10 {
                    w.write(
                        e2,
                        t,
                        t,
                        &MagneticField {
                            element: 2,
                            ..m.clone()
                        },
                    )
                    .unwrap();
                }
            }
            csv += &format!(
                "{}.0,{},{},{}\n",
                t0 + pose * 2 + 1,
                field[0],
                field[1],
                field[2]
            );
        }
        w.finish().unwrap();
        std::fs::write(dir.path().join("poses.csv"), csv).unwrap();
        path
    };
    let opts = |recording: PathBuf| CalibrateOptions {
        recording,
        reference: Some(dir.path().join("poses.csv")),
        method: Method::Reference,
        readings_per_pose: 100,
        field_ut: None,
        draws: 2,
        output: dir.path().join("calibration.json"),
        keep_worse: false,
        existing: msas_output::Existing::Replace,
    };
    let err = run(&opts(write("planar.mcap", false)), &mut |_, _| {})
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("sensor e01/pni: degenerate poses") && err.contains("coplanar"),
        "{err}"
    );
    let err = run(&opts(write("silent.mcap", true)), &mut |_, _| {})
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("sensor e02/pni has no data at the poses"),
        "{err}"
    );
}
