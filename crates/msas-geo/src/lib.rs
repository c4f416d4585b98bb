//! The WGS 84 ellipsoid and the local tangent plane of an origin on it.
//!
//! Positions on the Earth are geodetic (latitude, longitude in degrees, height above the
//! ellipsoid in metres); the analyses and the simulator work in the east-north-up (ENU) frame
//! of an origin, whose east-north plane touches the ellipsoid there. The conversion goes
//! through Earth-centred Earth-fixed (ECEF) coordinates, exactly (to float rounding), so a
//! 50 km network keeps its scale: a spherical, equirectangular plane with the equatorial
//! radius stretched east-west distances by 0.2 % at 48° latitude.
//!
//! [`LocalPlane::to_plane`] gives a place on the ground (the ellipsoid) its east and north;
//! [`LocalPlane::from_plane`] is its inverse, so that a simulated track laid out in the plane
//! and read back from latitude and longitude lies where it was laid.
//!
//! ```
//! use msas_geo::LocalPlane;
//!
//! let plane = LocalPlane::new(48.137, 11.575);
//! let [east, north] = plane.to_plane(48.2, 11.7);
//! assert!((east - 9292.05).abs() < 0.01 && (north - 7012.74).abs() < 0.01);
//! let (lat, lon) = plane.from_plane([east, north]);
//! assert!((lat - 48.2).abs() < 1e-10 && (lon - 11.7).abs() < 1e-10);
//! ```
#![deny(missing_docs)]

/// WGS 84 semi-major axis, m.
pub const WGS84_A_M: f64 = 6_378_137.0;
/// WGS 84 flattening.
pub const WGS84_F: f64 = 1.0 / 298.257_223_563;
/// First eccentricity squared, e² = f (2 − f).
const E2: f64 = WGS84_F * (2.0 - WGS84_F);

/// ECEF coordinates of a geodetic position, m.
pub fn ecef(lat_deg: f64, lon_deg: f64, height_m: f64) -> [f64; 3] {
    let (sl, cl) = lat_deg.to_radians().sin_cos();
    let (so, co) = lon_deg.to_radians().sin_cos();
    // The prime vertical's radius of curvature.
    let n = WGS84_A_M / (1.0 - E2 * sl * sl).sqrt();
    [
        (n + height_m) * cl * co,
        (n + height_m) * cl * so,
        (n * (1.0 - E2) + height_m) * sl,
    ]
}

/// The geodetic position of ECEF coordinates: (latitude, longitude in degrees, height, m).
/// Iterated to convergence (a few steps to 1e-12 rad anywhere outside the Earth's core).
pub fn geodetic(xyz: [f64; 3]) -> (f64, f64, f64) {
    let [x, y, z] = xyz;
    let lon = y.atan2(x);
    let p = x.hypot(y);
    // Bowring's start, then Newton-free fixed-point on the latitude.
    let mut lat = z.atan2(p * (1.0 - E2));
    let mut height = 0.0;
    for _ in 0..10 {
        let sl = lat.sin();
        let n = WGS84_A_M / (1.0 - E2 * sl * sl).sqrt();
        height = if lat.cos().abs() > 1e-9 {
            p / lat.cos() - n
        } else {
            z.abs() - n * (1.0 - E2)
        };
        let next = z.atan2(p * (1.0 - E2 * n / (n + height)));
        let done = (next - lat).abs() < 1e-14;
        lat = next;
        if done {
            break;
        }
    }
    (lat.to_degrees(), lon.to_degrees(), height)
}

/// The east-north-up frame of an origin on the ellipsoid.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LocalPlane {
    lat_deg: f64,
    lon_deg: f64,
    origin_ecef: [f64; 3],
    /// Rows: the east, north and up unit vectors in ECEF.
    axes: [[f64; 3]; 3],
}

impl LocalPlane {
    /// The frame of the point at `lat_deg`, `lon_deg` on the ellipsoid (height 0).
    pub fn new(lat_deg: f64, lon_deg: f64) -> Self {
        let (sl, cl) = lat_deg.to_radians().sin_cos();
        let (so, co) = lon_deg.to_radians().sin_cos();
        LocalPlane {
            lat_deg,
            lon_deg,
            origin_ecef: ecef(lat_deg, lon_deg, 0.0),
            axes: [
                [-so, co, 0.0],
                [-sl * co, -sl * so, cl],
                [cl * co, cl * so, sl],
            ],
        }
    }

    /// The origin: latitude and longitude, degrees.
    pub fn origin(&self) -> (f64, f64) {
        (self.lat_deg, self.lon_deg)
    }

    /// East, north and up of a geodetic position, m.
    pub fn enu(&self, lat_deg: f64, lon_deg: f64, height_m: f64) -> [f64; 3] {
        let p = ecef(lat_deg, lon_deg, height_m);
        let d = [
            p[0] - self.origin_ecef[0],
            p[1] - self.origin_ecef[1],
            p[2] - self.origin_ecef[2],
        ];
        self.axes
            .map(|axis| axis[0] * d[0] + axis[1] * d[1] + axis[2] * d[2])
    }

    /// The geodetic position of east, north and up: (latitude, longitude in degrees,
    /// height, m).
    pub fn geodetic(&self, enu: [f64; 3]) -> (f64, f64, f64) {
        let [e, n, u] = enu;
        let [ax, ay, az] = self.axes;
        let xyz = std::array::from_fn(|i| self.origin_ecef[i] + e * ax[i] + n * ay[i] + u * az[i]);
        geodetic(xyz)
    }

    /// East and north of the place on the ground (the ellipsoid) at `lat_deg`, `lon_deg`, m.
    pub fn to_plane(&self, lat_deg: f64, lon_deg: f64) -> [f64; 2] {
        let [e, n, _] = self.enu(lat_deg, lon_deg, 0.0);
        [e, n]
    }

    /// The place on the ground whose east and north are `plane`: the inverse of
    /// [`to_plane`](Self::to_plane). The plane's point is moved along the origin's up until
    /// it meets the ellipsoid (the up it needs is about −(e² + n²) / 2R).
    pub fn from_plane(&self, plane: [f64; 2]) -> (f64, f64) {
        let [e, n] = plane;
        let mut up = -(e * e + n * n) / (2.0 * WGS84_A_M);
        let (mut lat, mut lon) = (self.lat_deg, self.lon_deg);
        for _ in 0..20 {
            let (la, lo, height) = self.geodetic([e, n, up]);
            (lat, lon) = (la, lo);
            if height.abs() < 1e-9 {
                break;
            }
            // Up and the ellipsoid's normal there differ by about d/R: the step converges
            // in a few iterations to a nanometre of height.
            up -= height;
        }
        (lat, lon)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Positions and their ENU about (48.137, 11.575, 0) as pymap3d 3.2.0's `geodetic2enu`
    /// gives them (an independent implementation of the same WGS 84 formulas).
    const PYMAP3D: [([f64; 3], [f64; 3]); 4] = [
        (
            [48.2, 11.7, 0.0],
            [9292.05024320317, 7012.744101386484, -10.615631210780066],
        ),
        (
            [48.137, 12.2, 0.0],
            [46516.30297189824, 188.94835573790525, -169.31354270728175],
        ),
        (
            [47.9, 11.3, 0.0],
            [-20561.52155420041, -26315.36782345657, -87.4314896911801],
        ),
        (
            [48.5, 11.575, 250.0],
            [0.0, 40365.64851785303, 122.12902550573926],
        ),
    ];

    #[test]
    fn enu_agrees_with_pymap3d_to_a_millimetre_over_47_km() {
        let plane = LocalPlane::new(48.137, 11.575);
        for ([lat, lon, h], expected) in PYMAP3D {
            let got = plane.enu(lat, lon, h);
            for k in 0..3 {
                assert!(
                    (got[k] - expected[k]).abs() < 1e-3,
                    "{lat},{lon}: {got:?} against {expected:?}"
                );
            }
        }
    }

    #[test]
    fn geodetic_is_the_inverse_of_enu() {
        let plane = LocalPlane::new(48.137, 11.575);
        for ([lat, lon, h], _) in PYMAP3D {
            let (la, lo, he) = plane.geodetic(plane.enu(lat, lon, h));
            assert!(
                (la - lat).abs() < 1e-11 && (lo - lon).abs() < 1e-11,
                "{la},{lo}"
            );
            assert!((he - h).abs() < 1e-6, "{he}");
        }
    }

    #[test]
    fn a_place_laid_in_the_plane_reads_back_where_it_was_laid() {
        let plane = LocalPlane::new(-33.9, 151.2);
        for p in [
            [0.0, 0.0],
            [2500.0, -4.0],
            [-30_000.0, 45_000.0],
            [80_000.0, 1.0],
        ] {
            let (lat, lon) = plane.from_plane(p);
            let back = plane.to_plane(lat, lon);
            assert!(
                (back[0] - p[0]).abs() < 1e-6 && (back[1] - p[1]).abs() < 1e-6,
                "{p:?} came back as {back:?}"
            );
        }
    }

    #[test]
    fn the_plane_keeps_the_scale_a_sphere_of_the_equatorial_radius_lost() {
        // 0.01° of longitude at 48° N: pymap3d says 746.2535 m east; a sphere of the
        // equatorial radius (the former projection) says 744.873 m, 0.19 % short.
        let plane = LocalPlane::new(48.0, 11.0);
        let [e, n] = plane.to_plane(48.0, 11.01);
        assert!((e - 746.2535318353692).abs() < 1e-6, "{e}");
        assert!((n - 0.04839575032579022).abs() < 1e-6, "{n}");
        let sphere = WGS84_A_M * 48f64.to_radians().cos() * 0.01f64.to_radians();
        assert!(e - sphere > 1.3, "{e} against the sphere's {sphere}");
    }
}
