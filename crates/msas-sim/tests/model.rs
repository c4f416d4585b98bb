//! The model has the figures the thesis reports: sensor noise, the size and spatial spectrum of
//! the road's magnetic signature, partly independent signatures across the pole, traction
//! currents that dominate Y and Z at the station, and a neighbouring train's decay across the
//! array.
#![allow(clippy::unwrap_used)]

use msas_mcap::ArrayConfig;
use msas_sim::array::SimArray;
use msas_sim::calibration::CalibrationOptions;
use msas_sim::capture::ElementReading;
use msas_sim::drive::{Drive, DriveOptions};
use msas_sim::station::StationOptions;
use msas_sim::{simulate, Scenario, SimOptions};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rustfft::{num_complex::Complex, FftPlanner};

fn std_dev(v: &[f64]) -> f64 {
    let mean = v.iter().sum::<f64>() / v.len() as f64;
    (v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / v.len() as f64).sqrt()
}

fn correlation(a: &[f64], b: &[f64]) -> f64 {
    let (ma, mb) = (
        a.iter().sum::<f64>() / a.len() as f64,
        b.iter().sum::<f64>() / b.len() as f64,
    );
    let cov: f64 = a.iter().zip(b).map(|(x, y)| (x - ma) * (y - mb)).sum();
    cov / (std_dev(a) * std_dev(b) * a.len() as f64)
}

/// Keeps spatial periods between `short_m` and `long_m` (ideal FFT band-pass).
fn band(signal: &[f64], step_m: f64, short_m: f64, long_m: f64) -> Vec<f64> {
    let n = signal.len();
    let mean = signal.iter().sum::<f64>() / n as f64;
    let mut data: Vec<Complex<f64>> = signal.iter().map(|v| Complex::new(v - mean, 0.0)).collect();
    let mut planner = FftPlanner::new();
    planner.plan_fft_forward(n).process(&mut data);
    for (k, c) in data.iter_mut().enumerate() {
        let k = k.min(n - k) as f64;
        let period = if k == 0.0 {
            f64::INFINITY
        } else {
            n as f64 * step_m / k
        };
        if !(short_m..=long_m).contains(&period) {
            *c = Complex::new(0.0, 0.0);
        }
    }
    planner.plan_fft_inverse(n).process(&mut data);
    data.iter().map(|c| c.re / n as f64).collect()
}

fn drive() -> Drive {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let array = SimArray::new(&ArrayConfig::default(), &mut rng);
    Drive::new(
        &DriveOptions::default(),
        array,
        200,
        1_565_006_400,
        &mut rng,
    )
}

#[test]
fn the_road_signature_varies_by_a_few_microtesla_at_periods_of_metres_to_tens_of_metres() {
    let d = drive();
    let step = 0.1;
    for lateral in [-1.0, 0.0, 1.0] {
        let sig = drive().true_signature(0, lateral, step);
        let s = std_dev(&sig);
        assert!((0.5..6.0).contains(&s), "std {s} µT at lateral {lateral}");
        let in_band = std_dev(&band(&sig, step, 3.0, 50.0));
        assert!(in_band / s > 0.6, "share in 3–50 m: {}", in_band / s);
        let range = sig.iter().cloned().fold(f64::MIN, f64::max)
            - sig.iter().cloned().fold(f64::MAX, f64::min);
        assert!((2.0..40.0).contains(&range), "range {range} µT");
    }
    let _ = d;
}

#[test]
fn signatures_across_the_pole_are_partly_independent() {
    let d = drive();
    let step = 0.1;
    let sig = |lateral: f64| band(&d.true_signature(0, lateral, step), step, 5.0, 25.0);
    let (left, next, right) = (sig(-1.0), sig(-0.8), sig(1.0));
    let adjacent = correlation(&left, &next);
    let across = correlation(&left, &right);
    assert!(adjacent > 0.6, "adjacent elements correlate {adjacent}");
    assert!(across < 0.7, "the ends of the pole correlate {across}");
}

fn collect(scenario: Scenario) -> (msas_sim::Output, Vec<Vec<ElementReading>>) {
    let mut readings = Vec::new();
    let out = simulate(
        &scenario,
        &SimOptions::default(),
        std::io::sink(),
        &mut |_, r| readings.push(r.to_vec()),
    )
    .unwrap();
    (out, readings)
}

#[test]
fn sensor_noise_is_that_of_thesis_table_2_1() {
    let (out, readings) = collect(Scenario::Calibration(CalibrationOptions {
        poses: 2,
        still_s: 3.0,
        turn_s: 1.0,
        world: msas_sim::calibration::SessionWorld::IDEAL,
    }));
    // The first still period: 600 samples of a constant field.
    for (family, want, scale) in [("pni", 0.020, 1.0 / 38.0), ("kmx", 0.500, 1200.0 / 32768.0)] {
        for element in [0usize, 5, 10] {
            for axis in 0..3 {
                let v: Vec<f64> = readings[..600]
                    .iter()
                    .map(|r| {
                        let e = &r[element];
                        let counts = if family == "pni" {
                            e.pni.unwrap()[axis]
                        } else {
                            i32::from(e.kmx.unwrap()[axis])
                        };
                        f64::from(counts) * scale
                    })
                    .collect();
                // Quantisation adds a uniform error of one count.
                let expected = (want * want + scale * scale / 12.0f64).sqrt();
                let got = std_dev(&v);
                assert!(
                    (got / expected - 1.0).abs() < 0.15,
                    "{family} e{element} axis {axis}: {got} µT, expected {expected}"
                );
                // truth.json tells the noise the readings have (quantisation taken out).
                let key = format!("e{:02}/{family}", element + 1);
                let told = out.truth.sensors[&key].noise_ut;
                let measured = (got * got - scale * scale / 12.0).max(0.0).sqrt();
                assert!(
                    (measured / told - 1.0).abs() < 0.2,
                    "{key} axis {axis}: truth.json says {told} µT, the readings {measured} µT"
                );
            }
        }
    }
}

#[test]
fn traction_currents_dominate_y_and_z_and_trains_fade_across_the_array() {
    let (out, readings) = collect(Scenario::Station(StationOptions {
        duration_s: 120,
        trains: 2,
        interference_ut: 0.0,
    }));
    // 10 s of element 11's PNI before the first train.
    let axis = |a: usize| -> Vec<f64> {
        readings[..2000]
            .iter()
            .map(|r| f64::from(r[10].pni.unwrap()[a]) / 38.0)
            .collect()
    };
    let (x, y, z) = (std_dev(&axis(0)), std_dev(&axis(1)), std_dev(&axis(2)));
    assert!(y > 5.0 && z > 5.0, "Y {y} µT, Z {z} µT of traction current");
    assert!(x < y / 5.0, "X {x} µT stays small");
    let station = out.truth.station.unwrap();
    assert_eq!(station.transits.len(), 2);
    for t in &station.transits {
        let near = t.peak_ut[usize::from(t.nearest_element) - 1];
        let far_index = if t.nearest_element == 1 { 10 } else { 0 };
        assert!(
            (0.5..15.0).contains(&near),
            "peak {near} µT at the nearest element"
        );
        assert!(
            t.peak_ut[far_index] <= 1.0 + 0.1 * near,
            "far end {} µT",
            t.peak_ut[far_index]
        );
        let ratio = t.normalized[far_index];
        assert!((0.08..0.3).contains(&ratio), "far/near {ratio}");
        assert!(t.end_unix_s > t.start_unix_s);
    }
}

#[test]
fn the_same_seed_gives_the_same_bytes_and_another_seed_other_bytes() {
    let scenario = Scenario::Drive(DriveOptions {
        runs: 1,
        route_length_m: 30.0,
        ..DriveOptions::default()
    });
    let bytes = |seed| {
        let mut out = Vec::new();
        let options = SimOptions {
            seed,
            ..SimOptions::default()
        };
        simulate(&scenario, &options, &mut out, &mut |_, _| {}).unwrap();
        out
    };
    assert!(bytes(5) == bytes(5));
    assert!(bytes(5) != bytes(6));
}

#[test]
#[ignore = "prints the model's figures"]
fn print_signature_figures() {
    let d = drive();
    for lateral in [-1.0, -0.8, 0.0, 1.0] {
        let sig = d.true_signature(0, lateral, 0.1);
        let range = sig.iter().cloned().fold(f64::MIN, f64::max)
            - sig.iter().cloned().fold(f64::MAX, f64::min);
        println!(
            "lateral {lateral}: std {:.2} µT, range {range:.2} µT, 5-25 m std {:.2}, 3-50 m share {:.2}",
            std_dev(&sig),
            std_dev(&band(&sig, 0.1, 5.0, 25.0)),
            std_dev(&band(&sig, 0.1, 3.0, 50.0)) / std_dev(&sig)
        );
    }
    let sig = |l: f64| band(&d.true_signature(0, l, 0.1), 0.1, 5.0, 25.0);
    println!(
        "corr adjacent {:.2}, across {:.2}",
        correlation(&sig(-1.0), &sig(-0.8)),
        correlation(&sig(-1.0), &sig(1.0))
    );
}

#[test]
fn a_station_on_an_array_the_thesis_filters_do_not_fit_is_an_error_not_a_zero_floor() {
    // 8 Hz: the 1-5 Hz band of the neighbouring-train chain lies above Nyquist.
    let options = SimOptions {
        array: ArrayConfig {
            sync_hz: 8,
            ..ArrayConfig::default()
        },
        ..SimOptions::default()
    };
    let scenario = Scenario::Station(StationOptions::default());
    let error = simulate(&scenario, &options, std::io::sink(), &mut |_, _| {}).unwrap_err();
    assert!(
        error.to_string().contains("do not fit a 8 Hz array"),
        "{error}"
    );
}

#[test]
fn a_walk_goes_at_walking_pace_and_only_the_chosen_sensors_send() {
    use msas_sim::drive::Vehicle;
    use msas_sim::sensors::Family;
    let (out, readings) = collect(Scenario::Drive(DriveOptions {
        runs: 3,
        route_length_m: 40.0,
        vehicle: Vehicle::Walk,
        world: msas_sim::world::World::WALK,
        sensors: Some(vec![(6, Family::Pni), (8, Family::Kmx)]),
        ..DriveOptions::default()
    }));
    let drive = out.truth.drive.unwrap();
    assert_eq!(drive.vehicle, "walk");
    assert_eq!(drive.runs.len(), 3);
    for run in &drive.runs {
        assert!((0.4..0.9).contains(&run.mean_speed_mps), "{run:?}");
    }
    // Every sample: element 6's PNI and its IMU, element 8's KMX, nothing else.
    for sample in &readings {
        let sending: Vec<(u8, bool, bool, bool)> = (sample.iter())
            .filter(|r| r.pni.is_some() || r.kmx.is_some() || r.xsens_accel.is_some())
            .map(|r| {
                (
                    r.element,
                    r.pni.is_some(),
                    r.kmx.is_some(),
                    r.xsens_accel.is_some(),
                )
            })
            .collect();
        assert_eq!(
            sending,
            vec![(6, true, false, true), (8, false, true, false)]
        );
    }
}
