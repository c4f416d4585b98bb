//! Magnetometer calibration (thesis chapter 3): m_real = A·m_sensor + b per sensor.
//!
//! With reference poses, the 12 parameters are the least-squares solution over the pose means
//! (thesis eq. 3.8), solved by SVD. Without a reference, or with `Method::Ellipsoid`, the
//! hard- and soft-iron model is fitted from the constancy of the field's norm alone
//! (Li & Griffiths' ellipsoid-specific least squares); it recovers the offset and the
//! symmetric part of A, not a rotation, so it is compared with the reference fit by the norm
//! errors both give.

use std::collections::BTreeMap;

use nalgebra::{DMatrix, Matrix3, Matrix6, SymmetricEigen, Vector3};
use rand::seq::SliceRandom as _;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

use crate::core::kinds::{Family, SensorId};
use crate::error::{Error, Result};

/// How the calibration is found.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Method {
    /// Least squares against reference fluxgate readings (needs poses).
    Reference,
    /// Ellipsoid fit from the constant field norm (no reference needed).
    Ellipsoid,
}

impl Method {
    /// `reference` or `ellipsoid`.
    pub fn name(self) -> &'static str {
        match self {
            Method::Reference => "reference",
            Method::Ellipsoid => "ellipsoid",
        }
    }
}

/// A fitted calibration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Fit {
    /// Row-major A.
    pub a: [[f64; 3]; 3],
    /// b, µT.
    pub b: [f64; 3],
}

impl Fit {
    /// m_real = A·m + b.
    pub fn apply(&self, m: [f64; 3]) -> [f64; 3] {
        std::array::from_fn(|i| {
            self.a[i][0] * m[0] + self.a[i][1] * m[1] + self.a[i][2] * m[2] + self.b[i]
        })
    }

    /// The identity.
    pub fn identity() -> Self {
        Fit {
            a: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
            b: [0.0; 3],
        }
    }
}

fn norm(v: [f64; 3]) -> f64 {
    (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()
}

/// Smallest over largest singular value below which the poses count as degenerate.
const CONDITION_LIMIT: f64 = 1e-3;

/// Checks that pose means span three dimensions: the design matrix [m 1] has full rank.
pub fn check_poses(means: &[[f64; 3]]) -> Result<()> {
    if means.len() < 4 {
        return Err(Error::Data(format!(
            "{} poses: at least 4 independent poses are needed to find 12 parameters",
            means.len()
        )));
    }
    // Centred, so that a translated plane counts as coplanar.
    let n = means.len() as f64;
    let c: [f64; 3] = std::array::from_fn(|i| means.iter().map(|m| m[i]).sum::<f64>() / n);
    let x = DMatrix::from_fn(means.len(), 3, |r, k| means[r][k] - c[k]);
    let sv = x.singular_values();
    let (max, min) = (sv.max(), sv.min());
    if max.is_nan() || max <= 0.0 || min / max < CONDITION_LIMIT {
        return Err(Error::Data(format!(
            "degenerate poses: the {} attitudes are (nearly) coplanar (singular values {:.3e} to {:.3e}); turn the array about more than one axis",
            means.len(),
            min,
            max
        )));
    }
    Ok(())
}

/// Least squares of m_real = A·m + b over pose means (eq. 3.8), by SVD.
pub fn fit_reference(means: &[[f64; 3]], reference: &[[f64; 3]]) -> Result<Fit> {
    check_poses(means)?;
    let n = means.len();
    let x = DMatrix::from_fn(n, 4, |r, k| if k < 3 { means[r][k] } else { 1.0 });
    let y = DMatrix::from_fn(n, 3, |r, k| reference[r][k]);
    let svd = x.svd(true, true);
    let theta = svd
        .solve(&y, 1e-12)
        .map_err(|e| Error::Data(format!("least squares failed: {e}")))?;
    // theta is 4×3: column i holds (a_i1, a_i2, a_i3, b_i).
    let a = std::array::from_fn(|i| std::array::from_fn(|k| theta[(k, i)]));
    let b = std::array::from_fn(|i| theta[(3, i)]);
    Ok(Fit { a, b })
}

/// Ellipsoid-specific fit (Li & Griffiths 2004) scaled so that the corrected norm is
/// `field_ut`: A = W (symmetric), b = −W·c.
pub fn fit_ellipsoid(points: &[[f64; 3]], field_ut: f64) -> Result<Fit> {
    if points.len() < 10 {
        return Err(Error::Data(format!(
            "{} poses: the ellipsoid fit needs at least 10",
            points.len()
        )));
    }
    check_poses(points)?;
    // Centre and scale for conditioning.
    let n = points.len() as f64;
    let c0: [f64; 3] = std::array::from_fn(|i| points.iter().map(|p| p[i]).sum::<f64>() / n);
    let s0 = points
        .iter()
        .map(|p| norm([p[0] - c0[0], p[1] - c0[1], p[2] - c0[2]]))
        .sum::<f64>()
        / n;
    let d = DMatrix::from_fn(points.len(), 10, |r, k| {
        let [x, y, z] = [0, 1, 2].map(|i| (points[r][i] - c0[i]) / s0);
        [
            x * x,
            y * y,
            z * z,
            2.0 * y * z,
            2.0 * x * z,
            2.0 * x * y,
            2.0 * x,
            2.0 * y,
            2.0 * z,
            1.0,
        ][k]
    });
    let s = d.transpose() * &d;
    let s11 = Matrix6::from_fn(|i, j| s[(i, j)]);
    let s12 = DMatrix::from_fn(6, 4, |i, j| s[(i, 6 + j)]);
    let s22 = DMatrix::from_fn(4, 4, |i, j| s[(6 + i, 6 + j)]);
    let s22_inv = s22
        .clone()
        .try_inverse()
        .ok_or_else(|| Error::Data("degenerate poses for the ellipsoid fit".to_owned()))?;
    let reduced = DMatrix::from_fn(6, 6, |i, j| s11[(i, j)]) - &s12 * &s22_inv * s12.transpose();
    // The constraint 4J − I² = 1 (k = 4) as the quadratic form C1.
    let k = 4.0;
    let mut c1 = Matrix6::zeros();
    for i in 0..3 {
        for j in 0..3 {
            c1[(i, j)] = if i == j { -1.0 } else { k / 2.0 - 1.0 };
        }
    }
    for i in 3..6 {
        c1[(i, i)] = -k;
    }
    let c1_inv = c1
        .try_inverse()
        .ok_or_else(|| Error::Data("ellipsoid constraint not invertible".to_owned()))?;
    let m = c1_inv * Matrix6::from_fn(|i, j| reduced[(i, j)]);
    // The solution is the eigenvector of the unique positive eigenvalue; with noise-free data
    // that eigenvalue is zero to rounding, so try the real eigenvalues from the largest down
    // and keep the first whose quadric is an ellipsoid.
    let mut candidates: Vec<f64> = m
        .complex_eigenvalues()
        .iter()
        .filter(|l| l.im.abs() <= 1e-9 * l.re.abs().max(1.0))
        .map(|l| l.re)
        .collect();
    candidates.sort_by(|a, b| b.total_cmp(a));
    for lambda in candidates {
        let shifted = DMatrix::from_fn(6, 6, |i, j| m[(i, j)] - if i == j { lambda } else { 0.0 });
        let svd = shifted.svd(false, true);
        let Some(v_t) = svd.v_t else { continue };
        let (min_index, _) =
            svd.singular_values
                .iter()
                .enumerate()
                .fold(
                    (0, f64::INFINITY),
                    |best, (i, &v)| if v < best.1 { (i, v) } else { best },
                );
        let v1: Vec<f64> = (0..6).map(|j| v_t[(min_index, j)]).collect();
        let v1m = DMatrix::from_column_slice(6, 1, &v1);
        let v2 = -(&s22_inv * s12.transpose() * &v1m);
        if let Some(fit) = ellipsoid_from(&v1, &v2, field_ut, s0, c0) {
            return Ok(fit);
        }
    }
    Err(Error::Data("no ellipsoid fits the data".to_owned()))
}

/// The calibration of the quadric a x² + b y² + c z² + 2f yz + 2g xz + 2h xy + 2p x + 2q y +
/// 2r z + d = 0 in coordinates centred on `c0` and scaled by `s0`, when it is an ellipsoid.
fn ellipsoid_from(
    v1: &[f64],
    v2: &DMatrix<f64>,
    field_ut: f64,
    s0: f64,
    c0: [f64; 3],
) -> Option<Fit> {
    let [a, b, c, f, g, h] = [v1[0], v1[1], v1[2], v1[3], v1[4], v1[5]];
    let q = Matrix3::new(a, h, g, h, b, f, g, f, c);
    let u = Vector3::new(v2[0], v2[1], v2[2]);
    let d0 = v2[3];
    let centre = -(q.try_inverse()? * u);
    let kk = (centre.transpose() * q * centre)[(0, 0)] - d0;
    if kk.abs() < 1e-300 {
        return None;
    }
    let shape = q / kk;
    let eig = SymmetricEigen::new(shape);
    if eig.eigenvalues.iter().any(|&e| e.is_nan() || e <= 0.0) {
        return None;
    }
    // W = F · sqrt(shape), in the scaled coordinates; undo the scaling.
    let sqrt = eig.eigenvectors
        * Matrix3::from_diagonal(&eig.eigenvalues.map(f64::sqrt))
        * eig.eigenvectors.transpose();
    let w = sqrt * (field_ut / s0);
    let centre_ut = Vector3::new(
        centre[0] * s0 + c0[0],
        centre[1] * s0 + c0[1],
        centre[2] * s0 + c0[2],
    );
    let offset = -(w * centre_ut);
    let fit = Fit {
        a: std::array::from_fn(|i| std::array::from_fn(|j| w[(i, j)])),
        b: [offset[0], offset[1], offset[2]],
    };
    fit.a
        .iter()
        .flatten()
        .chain(&fit.b)
        .all(|v| v.is_finite())
        .then_some(fit)
}

/// Norm errors |A·m + b| − |m_ref| of a fit over poses, µT.
pub fn norm_errors(fit: &Fit, means: &[[f64; 3]], reference_norms: &[f64]) -> Vec<f64> {
    means
        .iter()
        .zip(reference_norms)
        .map(|(m, r)| norm(fit.apply(*m)) - r)
        .collect()
}

/// Largest absolute value.
pub fn max_abs(v: &[f64]) -> f64 {
    v.iter().fold(0.0, |a, x| a.max(x.abs()))
}

/// Root mean square.
pub fn rms(v: &[f64]) -> f64 {
    if v.is_empty() {
        return 0.0;
    }
    (v.iter().map(|x| x * x).sum::<f64>() / v.len() as f64).sqrt()
}

/// One sensor's result.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SensorResult {
    /// The sensor.
    #[serde(skip)]
    pub id: SensorId,
    /// The calibration.
    #[serde(rename = "A")]
    pub a: [[f64; 3]; 3],
    /// Offset, µT.
    pub b: [f64; 3],
    /// `reference` or `ellipsoid`.
    pub method: &'static str,
    /// Poses with data for this sensor.
    pub poses_used: usize,
    /// RMS of the vector residual A·m + b − m_ref (reference fits), µT.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub residual_rms_ut: Option<f64>,
    /// Norm error before calibration: max |·| and RMS, µT.
    pub norm_error_before_max_ut: f64,
    /// RMS of the norm error before calibration, µT.
    pub norm_error_before_rms_ut: f64,
    /// Norm error after calibration: max |·|, µT.
    pub norm_error_after_max_ut: f64,
    /// RMS of the norm error after calibration, µT.
    pub norm_error_after_rms_ut: f64,
    /// Leave-one-pose-out norm error: max |·|, µT.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub leave_one_out_max_ut: Option<f64>,
    /// Leave-one-pose-out norm error: RMS, µT.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub leave_one_out_rms_ut: Option<f64>,
    /// The other method on the same poses, when both were computed.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub compared_with: Option<Comparison>,
    /// The averaged reading of each pose used, µT (the data of the fit).
    pub pose_means_ut: Vec<[f64; 3]>,
    /// Index (in `poses`) of each of those poses.
    pub pose_indices: Vec<usize>,
}

/// How another method does on the same poses.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Comparison {
    /// That method's name.
    pub method: &'static str,
    /// Its A.
    #[serde(rename = "A")]
    pub a: [[f64; 3]; 3],
    /// Its b.
    pub b: [f64; 3],
    /// Max |norm error|, µT.
    pub norm_error_max_ut: f64,
    /// RMS norm error, µT.
    pub norm_error_rms_ut: f64,
}

/// The thesis's Table 3.1: max norm error against the number of poses used.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PosesRow {
    /// Poses in each random subset.
    pub poses: usize,
    /// Random subsets drawn.
    pub draws: usize,
    /// Mean over draws of the max |norm error| over all sensors and all poses, per family, µT.
    pub max_error_ut: BTreeMap<String, f64>,
}

/// Leave-one-pose-out errors of a reference fit: (max, RMS), µT.
pub fn leave_one_out(
    means: &[[f64; 3]],
    reference: &[[f64; 3]],
    ref_norms: &[f64],
) -> Option<(f64, f64)> {
    let mut errors = Vec::new();
    for out in 0..means.len() {
        let m: Vec<[f64; 3]> = means
            .iter()
            .enumerate()
            .filter(|(i, _)| *i != out)
            .map(|(_, v)| *v)
            .collect();
        let r: Vec<[f64; 3]> = reference
            .iter()
            .enumerate()
            .filter(|(i, _)| *i != out)
            .map(|(_, v)| *v)
            .collect();
        let fit = fit_reference(&m, &r).ok()?;
        errors.push(norm(fit.apply(means[out])) - ref_norms[out]);
    }
    Some((max_abs(&errors), rms(&errors)))
}

/// A sensor's pose means and the reference readings of the same poses.
pub type PoseData = (SensorId, Vec<[f64; 3]>, Vec<[f64; 3]>);

/// Table 3.1 by random subsets: for every subset size from 3 to all poses.
pub fn poses_analysis(sensors: &[PoseData], draws: usize, seed: u64) -> Vec<PosesRow> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let most = sensors.iter().map(|(_, m, _)| m.len()).max().unwrap_or(0);
    let mut rows = Vec::new();
    for size in 3..=most {
        let mut sums: BTreeMap<String, (f64, usize)> = BTreeMap::new();
        for _ in 0..draws {
            let mut worst: BTreeMap<&str, f64> = BTreeMap::new();
            for (id, means, reference) in sensors {
                if means.len() < size {
                    continue;
                }
                let mut idx: Vec<usize> = (0..means.len()).collect();
                idx.shuffle(&mut rng);
                idx.truncate(size);
                let m: Vec<[f64; 3]> = idx.iter().map(|&i| means[i]).collect();
                let r: Vec<[f64; 3]> = idx.iter().map(|&i| reference[i]).collect();
                // Three poses cannot determine 12 parameters (thesis: 60 µT); the least-squares
                // minimum-norm solution shows how bad that is.
                let fit = if size < 4 {
                    min_norm_fit(&m, &r)
                } else {
                    fit_reference(&m, &r).ok()
                };
                let Some(fit) = fit else { continue };
                let norms: Vec<f64> = reference.iter().map(|v| norm(*v)).collect();
                let e = max_abs(&norm_errors(&fit, means, &norms));
                let w = worst.entry(id.family.name()).or_insert(0.0);
                *w = w.max(e);
            }
            for (family, e) in worst {
                let s = sums.entry(family.to_owned()).or_insert((0.0, 0));
                s.0 += e;
                s.1 += 1;
            }
        }
        if !sums.is_empty() {
            rows.push(PosesRow {
                poses: size,
                draws,
                max_error_ut: sums
                    .into_iter()
                    .map(|(k, (s, n))| (k, s / n as f64))
                    .collect(),
            });
        }
    }
    rows
}

fn min_norm_fit(means: &[[f64; 3]], reference: &[[f64; 3]]) -> Option<Fit> {
    let n = means.len();
    let x = DMatrix::from_fn(n, 4, |r, k| if k < 3 { means[r][k] } else { 1.0 });
    let y = DMatrix::from_fn(n, 3, |r, k| reference[r][k]);
    let theta = x.svd(true, true).solve(&y, 1e-9).ok()?;
    Some(Fit {
        a: std::array::from_fn(|i| std::array::from_fn(|k| theta[(k, i)])),
        b: std::array::from_fn(|i| theta[(3, i)]),
    })
}

/// Families of a list of sensors, in order.
pub fn families(ids: &[SensorId]) -> Vec<Family> {
    let mut f: Vec<Family> = ids.iter().map(|s| s.family).collect();
    f.sort();
    f.dedup();
    f
}

#[cfg(test)]
mod tests {
    use super::*;

    fn poses() -> Vec<[f64; 3]> {
        // Directions spread over the sphere, 48 µT.
        let mut out = Vec::new();
        for i in 0..20 {
            let t = i as f64 * 0.7;
            let z = -1.0 + 2.0 * (i as f64 + 0.5) / 20.0;
            let r = (1.0 - z * z).sqrt();
            out.push([48.0 * r * t.cos(), 48.0 * r * t.sin(), 48.0 * z]);
        }
        out
    }

    fn distort(truth: &Fit, real: &[[f64; 3]]) -> Vec<[f64; 3]> {
        let a = Matrix3::from_fn(|i, j| truth.a[i][j]);
        let inv = a.try_inverse().unwrap();
        real.iter()
            .map(|r| {
                let v = inv * (Vector3::from(*r) - Vector3::from(truth.b));
                [v[0], v[1], v[2]]
            })
            .collect()
    }

    const TRUTH: Fit = Fit {
        a: [[1.03, 0.02, -0.01], [0.02, 0.97, 0.03], [-0.01, 0.03, 1.01]],
        b: [4.0, -90.0, 25.0],
    };

    #[test]
    fn the_reference_fit_recovers_an_exact_distortion() {
        let real = poses();
        let fit = fit_reference(&distort(&TRUTH, &real), &real).unwrap();
        for i in 0..3 {
            for j in 0..3 {
                assert!((fit.a[i][j] - TRUTH.a[i][j]).abs() < 1e-10);
            }
            assert!((fit.b[i] - TRUTH.b[i]).abs() < 1e-9);
        }
    }

    #[test]
    fn the_ellipsoid_fit_recovers_a_symmetric_distortion_from_norms_alone() {
        let real = poses();
        let fit = fit_ellipsoid(&distort(&TRUTH, &real), 48.0).unwrap();
        for i in 0..3 {
            for j in 0..3 {
                assert!((fit.a[i][j] - TRUTH.a[i][j]).abs() < 1e-8, "{:?}", fit.a);
            }
            assert!((fit.b[i] - TRUTH.b[i]).abs() < 1e-6, "{:?}", fit.b);
        }
    }

    #[test]
    fn degenerate_inputs_are_errors_not_nans() {
        let real = poses();
        let err = fit_reference(&real[..3], &real[..3])
            .unwrap_err()
            .to_string();
        assert!(err.contains("at least 4 independent poses"), "{err}");
        // Turning about Z only: every reading lies in a plane of constant z.
        let planar: Vec<[f64; 3]> = (0..12)
            .map(|i| {
                let t = i as f64 * 0.5;
                [20.0 * t.cos(), 20.0 * t.sin(), -43.6]
            })
            .collect();
        let err = fit_reference(&planar, &planar).unwrap_err().to_string();
        assert!(err.contains("coplanar"), "{err}");
        let err = fit_ellipsoid(&planar, 48.0).unwrap_err().to_string();
        assert!(err.contains("coplanar"), "{err}");
        let err = fit_ellipsoid(&real[..5], 48.0).unwrap_err().to_string();
        assert!(err.contains("at least 10"), "{err}");
    }
}
