//! Vectors, rotations and the local tangent plane.
//!
//! Frames: the world is East-North-Up (ENU, metres, origin at [`Origin`]); a body (the array)
//! is Forward-Right-Down (FRD): X along the direction of travel, Y toward element 11, Z down.
//! A rotation is stored as the body's axes expressed in the world, so
//! `world = R · body` and `body = Rᵀ · world`.

/// A 3-vector.
pub type Vec3 = [f64; 3];

/// Sum.
pub fn add(a: Vec3, b: Vec3) -> Vec3 {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}

/// Difference.
pub fn sub(a: Vec3, b: Vec3) -> Vec3 {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

/// Scaled.
pub fn scale(a: Vec3, k: f64) -> Vec3 {
    [a[0] * k, a[1] * k, a[2] * k]
}

/// Dot product.
pub fn dot(a: Vec3, b: Vec3) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// Euclidean norm.
pub fn norm(a: Vec3) -> f64 {
    dot(a, a).sqrt()
}

/// A rotation: the body's X, Y, Z axes in world coordinates (the columns of R).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rotation {
    /// Body X (forward) in the world.
    pub x: Vec3,
    /// Body Y (right) in the world.
    pub y: Vec3,
    /// Body Z (down) in the world.
    pub z: Vec3,
}

impl Rotation {
    /// A level body heading `heading_rad` clockwise from north.
    pub fn from_heading(heading_rad: f64) -> Self {
        let (s, c) = heading_rad.sin_cos();
        Rotation {
            x: [s, c, 0.0],
            y: [c, -s, 0.0],
            z: [0.0, 0.0, -1.0],
        }
    }

    /// The rotation of a unit quaternion (w, x, y, z) applied to the level north-facing body.
    pub fn from_quaternion(q: [f64; 4]) -> Self {
        let n = (q.iter().map(|v| v * v).sum::<f64>()).sqrt();
        let [w, x, y, z] = q.map(|v| v / n);
        // Rotation matrix of q, applied to the level body's axes.
        let m = [
            [
                1.0 - 2.0 * (y * y + z * z),
                2.0 * (x * y - w * z),
                2.0 * (x * z + w * y),
            ],
            [
                2.0 * (x * y + w * z),
                1.0 - 2.0 * (x * x + z * z),
                2.0 * (y * z - w * x),
            ],
            [
                2.0 * (x * z - w * y),
                2.0 * (y * z + w * x),
                1.0 - 2.0 * (x * x + y * y),
            ],
        ];
        let apply = |v: Vec3| [dot(m[0], v), dot(m[1], v), dot(m[2], v)];
        let level = Rotation::from_heading(0.0);
        Rotation {
            x: apply(level.x),
            y: apply(level.y),
            z: apply(level.z),
        }
    }

    /// A world vector in body coordinates (Rᵀ·v).
    pub fn to_body(&self, v: Vec3) -> Vec3 {
        [dot(self.x, v), dot(self.y, v), dot(self.z, v)]
    }

    /// A body vector in world coordinates (R·v).
    pub fn to_world(&self, v: Vec3) -> Vec3 {
        add(
            add(scale(self.x, v[0]), scale(self.y, v[1])),
            scale(self.z, v[2]),
        )
    }
}

/// The geodetic origin of the local tangent plane.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Origin {
    /// Latitude, degrees.
    pub latitude_deg: f64,
    /// Longitude, degrees.
    pub longitude_deg: f64,
    /// Altitude above mean sea level, metres.
    pub altitude_m: f64,
}

impl Origin {
    /// Latitude and longitude of the ground below an ENU point: the place on the WGS 84
    /// ellipsoid whose east and north in the origin's local tangent plane are the point's
    /// ([`msas_geo::LocalPlane::from_plane`]; its height is the altitude's business).
    pub fn to_geodetic(&self, enu: Vec3) -> (f64, f64) {
        msas_geo::LocalPlane::new(self.latitude_deg, self.longitude_deg)
            .from_plane([enu[0], enu[1]])
    }
}

/// 3×3 matrix helpers (row-major).
pub type Mat3 = [[f64; 3]; 3];

/// M·v.
pub fn mat_vec(m: &Mat3, v: Vec3) -> Vec3 {
    [dot(m[0], v), dot(m[1], v), dot(m[2], v)]
}

/// The inverse of a well-conditioned 3×3 matrix (adjugate over determinant).
pub fn inverse(m: &Mat3) -> Option<Mat3> {
    let c =
        |r0: usize, c0: usize, r1: usize, c1: usize| m[r0][c0] * m[r1][c1] - m[r0][c1] * m[r1][c0];
    let det = m[0][0] * c(1, 1, 2, 2) - m[0][1] * c(1, 0, 2, 2) + m[0][2] * c(1, 0, 2, 1);
    if det.abs() < 1e-12 {
        return None;
    }
    let adj = [
        [c(1, 1, 2, 2), -c(0, 1, 2, 2), c(0, 1, 1, 2)],
        [-c(1, 0, 2, 2), c(0, 0, 2, 2), -c(0, 0, 1, 2)],
        [c(1, 0, 2, 1), -c(0, 0, 2, 1), c(0, 0, 1, 1)],
    ];
    Some(adj.map(|row| row.map(|v| v / det)))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_body_heading_east_sees_north_on_its_left() {
        let r = Rotation::from_heading(std::f64::consts::FRAC_PI_2);
        let north_in_body = r.to_body([0.0, 1.0, 0.0]);
        assert!((north_in_body[1] + 1.0).abs() < 1e-12, "{north_in_body:?}");
        assert_eq!(r.to_body([0.0, 0.0, 1.0]), [0.0, 0.0, -1.0]);
        let v = [1.0, 2.0, 3.0];
        let back = r.to_world(r.to_body(v));
        assert!(norm(sub(back, v)) < 1e-12);
    }

    #[test]
    fn quaternion_rotations_are_orthonormal_and_invertible() {
        let r = Rotation::from_quaternion([0.3, -0.5, 0.7, 0.1]);
        for (a, b) in [(r.x, r.y), (r.y, r.z), (r.x, r.z)] {
            assert!(dot(a, b).abs() < 1e-12);
        }
        assert!((norm(r.x) - 1.0).abs() < 1e-12);
        let m = [[1.02, 0.01, -0.03], [0.0, 0.97, 0.02], [0.04, -0.01, 1.01]];
        let inv = inverse(&m).unwrap();
        let v = [3.0, -4.0, 5.0];
        assert!(norm(sub(mat_vec(&inv, mat_vec(&m, v)), v)) < 1e-12);
    }
}
