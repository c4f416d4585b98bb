//! The filter module equals scipy.signal on the committed table of cases
//! (`testdata/filters/golden.json`, written by `interop/make_filter_golden.py`).
#![allow(clippy::unwrap_used)]

use msas_analyze::filter::{
    butter, cheb2ord, cheby2, notch, sosfiltfilt, welch, Band, Edges, Section,
};
use serde_json::Value;

fn golden() -> Value {
    let path =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../testdata/filters/golden.json");
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

fn floats(v: &Value) -> Vec<f64> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect()
}

#[track_caller]
fn close(ours: f64, theirs: f64, scale: f64, what: &str) {
    assert!(
        (ours - theirs).abs() <= 1e-9 * scale.max(1e-300),
        "{what}: {ours} vs scipy {theirs}"
    );
}

/// Our sections equal scipy's (`theirs`, a JSON array of rows) to 1e-9 of each row's largest.
#[track_caller]
fn same_sections(sos: &[Section], theirs: &Value, name: &str) {
    let theirs: Vec<Vec<f64>> = theirs.as_array().unwrap().iter().map(floats).collect();
    assert_eq!(sos.len(), theirs.len(), "{name}: sections");
    for (i, (a, b)) in sos.iter().zip(&theirs).enumerate() {
        let scale = b.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        for k in 0..6 {
            close(
                a[k],
                b[k],
                scale,
                &format!("{name} section {i} coefficient {k}"),
            );
        }
    }
}

#[test]
fn every_case_equals_scipy_to_1e_9() {
    let g = golden();
    let fs = g["fs"].as_f64().unwrap();
    let x = floats(&g["x"]);
    let cases = g["cases"].as_array().unwrap();
    // Every kind and band of the table is there: an emptied or shortened golden file fails.
    let kinds: std::collections::BTreeSet<String> = cases
        .iter()
        .map(|c| format!("{} {}", c["kind"], c["band"]))
        .collect();
    assert!(
        cases.len() >= 16 && kinds.len() >= 9,
        "{} cases: {kinds:?}",
        cases.len()
    );
    for case in cases {
        let kind = case["kind"].as_str().unwrap();
        let name = format!(
            "{kind} {} order {} edges {}",
            case["band"], case["order"], case["edges"]
        );
        let sos: Vec<Section> = match kind {
            "notch" => vec![notch(
                case["f0"].as_f64().unwrap(),
                case["q"].as_f64().unwrap(),
                fs,
            )
            .unwrap()],
            _ => {
                let order = case["order"].as_u64().unwrap() as usize;
                let e = floats(&case["edges"]);
                let band = match case["band"].as_str().unwrap() {
                    "lowpass" => Band::LowPass(e[0]),
                    "highpass" => Band::HighPass(e[0]),
                    "bandpass" => Band::BandPass(e[0], e[1]),
                    "bandstop" => Band::BandStop(e[0], e[1]),
                    other => panic!("{name}: a band the test does not know: {other}"),
                };
                match kind {
                    "butter" => butter(order, band, fs).unwrap(),
                    "cheby2" => cheby2(order, case["rs"].as_f64().unwrap(), band, fs).unwrap(),
                    other => panic!("{name}: a kind the test does not know: {other}"),
                }
            }
        };
        same_sections(&sos, &case["sos"], &name);
        let y = sosfiltfilt(&sos, &x).unwrap();
        let theirs = floats(&case["filtfilt"]);
        let scale = theirs.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        assert_eq!(y.len(), theirs.len(), "{name}: filtfilt samples");
        for (i, (a, b)) in y.iter().zip(&theirs).enumerate() {
            close(*a, *b, scale, &format!("{name} filtfilt sample {i}"));
        }
    }
}

#[test]
fn cheb2ord_finds_scipys_order_and_natural_frequencies_and_the_design_is_equal() {
    let g = golden();
    let fs = g["fs"].as_f64().unwrap();
    let orders = g["orders"].as_array().unwrap();
    assert!(orders.len() >= 6, "{} order cases", orders.len());
    for case in orders {
        let band = case["band"].as_str().unwrap();
        let (wp, ws) = (&case["wp"], &case["ws"]);
        let edges = match band {
            "lowpass" => Edges::LowPass {
                pass_hz: wp.as_f64().unwrap(),
                stop_hz: ws.as_f64().unwrap(),
            },
            "highpass" => Edges::HighPass {
                pass_hz: wp.as_f64().unwrap(),
                stop_hz: ws.as_f64().unwrap(),
            },
            "bandpass" => {
                let (p, s) = (floats(wp), floats(ws));
                Edges::BandPass {
                    pass_hz: (p[0], p[1]),
                    stop_hz: (s[0], s[1]),
                }
            }
            other => panic!("cheb2ord: a band the test does not know: {other}"),
        };
        let name = format!("cheb2ord {band} {wp} {ws}");
        let stop_db = case["gstop"].as_f64().unwrap();
        let (order, designed) =
            cheb2ord(edges, case["gpass"].as_f64().unwrap(), stop_db, fs).unwrap();
        assert_eq!(
            order as u64,
            case["order"].as_u64().unwrap(),
            "{name}: order"
        );
        let wn = floats(&case["wn"]);
        let ours = match designed {
            Band::LowPass(f) | Band::HighPass(f) => vec![f],
            Band::BandPass(a, b) | Band::BandStop(a, b) => vec![a, b],
        };
        for (a, b) in ours.iter().zip(&wn) {
            close(*a, *b, *b, &format!("{name}: natural frequency"));
        }
        let sos = cheby2(order, stop_db, designed, fs).unwrap();
        same_sections(&sos, &case["sos"], &name);
    }
}

#[test]
fn welch_equals_scipy_to_1e_9() {
    let g = golden();
    let fs = g["fs"].as_f64().unwrap();
    let x = floats(&g["x"]);
    let welch_cases = g["welch"].as_array().unwrap();
    assert!(welch_cases.len() >= 2, "{} Welch cases", welch_cases.len());
    for case in welch_cases {
        let nperseg = case["nperseg"].as_u64().unwrap() as usize;
        let (freqs, psd) = welch(&x, fs, nperseg);
        let (want_f, want) = (floats(&case["freqs"]), floats(&case["psd"]));
        assert_eq!(psd.len(), want.len());
        assert_eq!(freqs.len(), want_f.len());
        let scale = want.iter().fold(0.0f64, |m, v| m.max(*v));
        for (k, (a, b)) in psd.iter().zip(&want).enumerate() {
            close(*a, *b, scale, &format!("welch {nperseg} bin {k}"));
            close(freqs[k], want_f[k], fs, "frequency");
        }
    }
}

#[test]
fn firwin_taps_and_causal_filtering_equal_scipy_to_1e_12() {
    let g = golden();
    let fs = g["fs"].as_f64().unwrap();
    let x = floats(&g["x"]);
    let cases = g["firwin"].as_array().unwrap();
    assert!(cases.len() >= 3);
    for case in cases {
        let numtaps = case["numtaps"].as_u64().unwrap() as usize;
        let cutoff = case["cutoff"].as_f64().unwrap();
        let taps = msas_analyze::filter::firwin_lowpass(numtaps, cutoff, fs).unwrap();
        let theirs = floats(&case["taps"]);
        assert_eq!(taps.len(), theirs.len());
        for (i, (a, b)) in taps.iter().zip(&theirs).enumerate() {
            assert!(
                (a - b).abs() <= 1e-12,
                "firwin {numtaps} {cutoff} Hz tap {i}: {a} vs scipy {b}"
            );
        }
        let y = msas_analyze::filter::lfilter_fir(&taps, &x);
        for (i, (a, b)) in y.iter().zip(floats(&case["lfilter"])).enumerate() {
            close(
                a.to_owned(),
                b,
                1.0,
                &format!("lfilter {numtaps} sample {i}"),
            );
        }
        // The streaming decimator gives the same values at its output samples.
        let mut stream = msas_analyze::filter::FirDecimator::new(taps.clone(), 3);
        let mut matched = 0;
        for (n, v) in x.iter().enumerate() {
            if let Some(out) = stream.push([*v, 0.0, -*v]) {
                close(
                    out[0],
                    y[n],
                    1.0,
                    &format!("decimator {numtaps} sample {n}"),
                );
                close(
                    out[2],
                    -y[n],
                    1.0,
                    &format!("decimator {numtaps} sample {n}"),
                );
                matched += 1;
            }
        }
        assert_eq!(matched, (x.len() - numtaps + 1) / 3);
    }
}
