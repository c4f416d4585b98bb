//! Accuracy: the share of estimates within each error threshold, by family, method and
//! signature length (thesis §4.3).

use std::collections::BTreeMap;

use super::{Estimate, LocalizeReport, ResultRow};
use crate::core::kinds::{Family, Method};

/// Accuracy by family, method, length and threshold.
pub fn accuracy_rows(
    estimates: &[Estimate],
    lengths: &[f64],
    thresholds: &[f64],
) -> Vec<ResultRow> {
    let mut groups: BTreeMap<(Family, Method, u64), Vec<f64>> = BTreeMap::new();
    for e in estimates {
        groups
            .entry((e.family, e.method, e.length_m.to_bits()))
            .or_default()
            .push(e.error_m.abs());
    }
    let mut rows = Vec::new();
    for family in Family::ALL {
        for method in Method::ALL {
            for &length in lengths {
                let Some(errors) = groups.get(&(family, method, length.to_bits())) else {
                    continue;
                };
                for &threshold in thresholds {
                    let within = errors.iter().filter(|e| **e <= threshold + 1e-9).count();
                    rows.push(ResultRow {
                        family,
                        method,
                        length_m: length,
                        threshold_m: threshold,
                        accuracy: within as f64 / errors.len() as f64,
                        estimates: errors.len(),
                    });
                }
            }
        }
    }
    rows
}

/// The accuracy of one family, method, length and threshold, when estimated.
pub fn accuracy(
    report: &LocalizeReport,
    family: Family,
    method: Method,
    length: f64,
    threshold: f64,
) -> Option<f64> {
    report
        .results
        .iter()
        .find(|r| {
            r.family == family
                && r.method == method
                && r.length_m == length
                && r.threshold_m == threshold
        })
        .map(|r| r.accuracy)
}

/// The length closest to 25 m (the thesis's figures use 25 m).
pub fn headline_length(lengths: &[f64]) -> f64 {
    lengths.iter().copied().fold(f64::NAN, |best, l| {
        if best.is_nan() || (l - 25.0).abs() < (best - 25.0).abs() {
            l
        } else {
            best
        }
    })
}
