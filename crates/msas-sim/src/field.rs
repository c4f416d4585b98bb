//! Magnetic sources: the Earth's field, magnetic dipoles (ferromagnetic objects, wheelsets)
//! and infinite straight line currents (catenary, rails), all in µT.

use crate::geometry::{add, dot, norm, scale, sub, Vec3};

/// μ0 / 4π in µT·m³ / (A·m²).
const MU0_OVER_4PI: f64 = 0.1;
/// μ0 / 2π in µT·m / A.
const MU0_OVER_2PI: f64 = 0.2;

/// The Earth's field in ENU, µT, from its total intensity, inclination (positive down) and
/// declination (positive east).
///
/// ```
/// let b = msas_sim::field::earth_field_ut(48.0, 64.0, 3.0);
/// assert!((msas_sim::geometry::norm(b) - 48.0).abs() < 1e-9);
/// assert!(b[2] < 0.0); // points down in the northern hemisphere
/// ```
pub fn earth_field_ut(total_ut: f64, inclination_deg: f64, declination_deg: f64) -> Vec3 {
    let (si, ci) = inclination_deg.to_radians().sin_cos();
    let (sd, cd) = declination_deg.to_radians().sin_cos();
    [total_ut * ci * sd, total_ut * ci * cd, -total_ut * si]
}

/// A point magnetic dipole.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Dipole {
    /// Position, m.
    pub position_m: Vec3,
    /// Moment, A·m².
    pub moment_am2: Vec3,
}

impl Dipole {
    /// Its field at `point`, µT: μ0/4π · (3(m·r̂)r̂ − m) / r³.
    pub fn field_ut(&self, point: Vec3) -> Vec3 {
        let r = sub(point, self.position_m);
        let d = norm(r).max(0.05);
        let r_hat = scale(r, 1.0 / d);
        let m = self.moment_am2;
        let k = MU0_OVER_4PI / (d * d * d);
        scale(sub(scale(r_hat, 3.0 * dot(m, r_hat)), m), k)
    }
}

/// Sum of the fields of several dipoles.
pub fn dipoles_field_ut<'a>(dipoles: impl IntoIterator<Item = &'a Dipole>, point: Vec3) -> Vec3 {
    dipoles
        .into_iter()
        .fold([0.0; 3], |acc, d| add(acc, d.field_ut(point)))
}

/// The field of an infinite straight current along the world X axis through (y, z), at a
/// point, µT per ampere: μ0 I / (2π ρ) around the wire (right-hand rule, current toward +X).
pub fn line_current_field_ut_per_a(wire_y_m: f64, wire_z_m: f64, point: Vec3) -> Vec3 {
    let (dy, dz) = (point[1] - wire_y_m, point[2] - wire_z_m);
    let rho2 = (dy * dy + dz * dz).max(1e-4);
    [0.0, -MU0_OVER_2PI * dz / rho2, MU0_OVER_2PI * dy / rho2]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_dipole_on_its_axis_gives_twice_the_equatorial_field() {
        let d = Dipole {
            position_m: [0.0; 3],
            moment_am2: [0.0, 0.0, 10.0],
        };
        let axial = d.field_ut([0.0, 0.0, 1.0]);
        let equatorial = d.field_ut([1.0, 0.0, 0.0]);
        assert!((axial[2] - 2.0).abs() < 1e-12);
        assert!((equatorial[2] + 1.0).abs() < 1e-12);
    }

    #[test]
    fn a_line_current_field_falls_as_one_over_distance() {
        let near = line_current_field_ut_per_a(0.0, 0.0, [0.0, 1.0, 0.0]);
        let far = line_current_field_ut_per_a(0.0, 0.0, [0.0, 2.0, 0.0]);
        assert!((near[2] - 0.2).abs() < 1e-12 && (far[2] - 0.1).abs() < 1e-12);
        assert_eq!(near[0], 0.0);
    }
}
