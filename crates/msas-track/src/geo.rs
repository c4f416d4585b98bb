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

    /// East and north of `self` seen from `origin`, m: the WGS 84 local tangent plane of
    /// `origin` ([`msas_geo::LocalPlane::to_plane`]).
    pub fn enu_from(self, origin: LatLon) -> [f64; 2] {
        msas_geo::LocalPlane::new(origin.lat, origin.lon).to_plane(self.lat, self.lon)
    }

    /// The point whose east and north from `origin` are `plane`, m: the inverse of
    /// [`enu_from`](Self::enu_from).
    pub fn from_enu(origin: LatLon, plane: [f64; 2]) -> LatLon {
        let (lat, lon) = msas_geo::LocalPlane::new(origin.lat, origin.lon).from_plane(plane);
        LatLon { lat, lon }
    }
}
