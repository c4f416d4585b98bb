//! Places on the Earth: a point in degrees, parsed from `LAT,LON`, and its east and north from
//! an origin in a local tangent plane.

use msas_mcap::messages::LocationFix;
use serde::Serialize;

/// A point on the Earth, degrees.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct LatLon {
    /// Latitude.
    pub lat: f64,
    /// Longitude.
    pub lon: f64,
}

impl From<&LocationFix> for LatLon {
    fn from(fix: &LocationFix) -> Self {
        LatLon {
            lat: fix.latitude,
            lon: fix.longitude,
        }
    }
}

impl LatLon {
    /// Parses `LAT,LON`.
    pub fn parse(text: &str) -> Option<Self> {
        let (a, b) = text.split_once(',')?;
        let (lat, lon) = (a.trim().parse().ok()?, b.trim().parse().ok()?);
        ((-90.0..=90.0).contains(&lat) && (-180.0..=180.0).contains(&lon))
            .then_some(LatLon { lat, lon })
    }

    /// East and north of `self` seen from `origin`, m (local tangent plane).
    pub fn enu_from(self, origin: LatLon) -> [f64; 2] {
        const R: f64 = 6_378_137.0;
        [
            (self.lon - origin.lon).to_radians() * R * origin.lat.to_radians().cos(),
            (self.lat - origin.lat).to_radians() * R,
        ]
    }
}
