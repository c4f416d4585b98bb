//! A track network (CONTRACT §8): lines from GeoJSON in a local plane, the switches where a
//! line's end touches another line, and distances and routes over the track graph.

use petgraph::graph::{NodeIndex, UnGraph};
use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::geo::LatLon;

/// A line's end lies this close to another line to join it, m (CONTRACT §8).
pub const JOIN_M: f64 = 1.0;

/// Standard gravity, m/s²: a gradient θ puts g·θ into the IMU's forward force.
pub const STANDARD_GRAVITY_MPS2: f64 = 9.80665;

/// One track: a polyline in the local plane, by arc length.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrackLine {
    /// The track ID (`properties.id`).
    pub id: String,
    /// Points east, north, m.
    pub points: Vec<[f64; 2]>,
    /// Arc length at every point, m.
    pub along_m: Vec<f64>,
    /// The rail's height at every point, m, where the network gives it (a third GeoJSON
    /// coordinate): the line's gradient, whose share of gravity the IMU's forward force
    /// holds.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub heights_m: Option<Vec<f64>>,
}

/// Where a point lies relative to a track.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Projection {
    /// Arc length of the nearest point, m.
    pub along_m: f64,
    /// Distance from the line, m.
    pub distance_m: f64,
}

impl TrackLine {
    /// A track from its points (east, north); repeated points are dropped.
    pub fn new(id: String, points: Vec<[f64; 2]>) -> Self {
        TrackLine::with_heights(id, points, None)
    }

    /// A track from its points (east, north) and, if known, the rail's height at each, m;
    /// repeated points are dropped with their heights.
    pub fn with_heights(id: String, points: Vec<[f64; 2]>, heights_m: Option<Vec<f64>>) -> Self {
        let mut kept: Vec<[f64; 2]> = Vec::with_capacity(points.len());
        let mut kept_heights = Vec::new();
        for (i, p) in points.into_iter().enumerate() {
            if kept.last().is_none_or(|q| dist(*q, p) > 1e-6) {
                kept.push(p);
                if let Some(h) = heights_m.as_ref().and_then(|h| h.get(i)) {
                    kept_heights.push(*h);
                }
            }
        }
        let heights_m =
            (heights_m.is_some() && kept_heights.len() == kept.len()).then_some(kept_heights);
        let mut along_m = Vec::with_capacity(kept.len());
        let mut s = 0.0;
        for (i, p) in kept.iter().enumerate() {
            if i > 0 {
                s += dist(kept[i - 1], *p);
            }
            along_m.push(s);
        }
        TrackLine {
            id,
            points: kept,
            along_m,
            heights_m,
        }
    }

    /// The line's gradient at arc length `s`, rise per metre toward increasing `along_m` (the
    /// segment's; 0 where the network gives no heights).
    pub fn grade(&self, s_m: f64) -> f64 {
        let Some(h) = &self.heights_m else {
            return 0.0;
        };
        if self.points.len() < 2 || h.len() != self.points.len() {
            return 0.0;
        }
        let i = self.segment(s_m);
        let len = self.along_m[i + 1] - self.along_m[i];
        if len > 1e-6 {
            (h[i + 1] - h[i]) / len
        } else {
            0.0
        }
    }

    /// Length, m.
    pub fn length_m(&self) -> f64 {
        self.along_m.last().copied().unwrap_or(0.0)
    }

    /// The segment that holds arc length `s` (clamped to the line).
    fn segment(&self, s_m: f64) -> usize {
        let i = self.along_m.partition_point(|&a| a <= s_m);
        i.clamp(1, self.points.len().max(2) - 1) - 1
    }

    /// The point at arc length `s` (clamped to the line).
    pub fn point(&self, s_m: f64) -> [f64; 2] {
        if self.points.len() < 2 {
            return self.points.first().copied().unwrap_or([0.0, 0.0]);
        }
        let i = self.segment(s_m);
        let (a, b) = (self.points[i], self.points[i + 1]);
        let len = (self.along_m[i + 1] - self.along_m[i]).max(1e-9);
        let f = ((s_m - self.along_m[i]) / len).clamp(0.0, 1.0);
        [a[0] + f * (b[0] - a[0]), a[1] + f * (b[1] - a[1])]
    }

    /// The unit tangent at arc length `s`, in the direction of increasing `along_m`.
    pub fn tangent(&self, s_m: f64) -> [f64; 2] {
        if self.points.len() < 2 {
            return [1.0, 0.0];
        }
        let i = self.segment(s_m);
        let (a, b) = (self.points[i], self.points[i + 1]);
        let len = dist(a, b).max(1e-9);
        [(b[0] - a[0]) / len, (b[1] - a[1]) / len]
    }

    /// The nearest point of the line to `p`.
    pub fn project(&self, p: [f64; 2]) -> Projection {
        let mut best = Projection {
            along_m: 0.0,
            distance_m: f64::INFINITY,
        };
        for i in 0..self.points.len().saturating_sub(1) {
            let (a, b) = (self.points[i], self.points[i + 1]);
            let d = [b[0] - a[0], b[1] - a[1]];
            let len2 = (d[0] * d[0] + d[1] * d[1]).max(1e-12);
            let f = (((p[0] - a[0]) * d[0] + (p[1] - a[1]) * d[1]) / len2).clamp(0.0, 1.0);
            let q = [a[0] + f * d[0], a[1] + f * d[1]];
            let distance_m = dist(p, q);
            if distance_m < best.distance_m {
                best = Projection {
                    along_m: self.along_m[i] + f * (self.along_m[i + 1] - self.along_m[i]),
                    distance_m,
                };
            }
        }
        if self.points.len() == 1 {
            best.distance_m = dist(p, self.points[0]);
        }
        best
    }
}

/// The straight distance between two points of the plane, m.
pub fn dist(a: [f64; 2], b: [f64; 2]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt()
}

/// A switch: the same place on two tracks.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Junction {
    /// One track and the place on it, m.
    pub a: (usize, f64),
    /// The other, m.
    pub b: (usize, f64),
}

/// The most switches a network may have (a bound on what a file may ask for; routes are
/// searched per query, so memory grows with the switches, not with their square).
pub const MAX_JUNCTIONS: usize = 100_000;

/// A place on the network: track index and arc length.
pub type Place = (usize, f64);

/// The network.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Network {
    /// The local plane's origin.
    pub origin: [f64; 2],
    /// The tracks.
    pub tracks: Vec<TrackLine>,
    /// The switches.
    pub junctions: Vec<Junction>,
    /// The track graph: node `2k` is `junctions[k].a`, `2k + 1` is `.b` (the same place,
    /// joined by an edge of 0 m); along each track an edge joins each node to the next, its
    /// weight their distance, m.
    #[serde(skip)]
    graph: UnGraph<Place, f64>,
    /// Per track, its nodes by arc length: (along_m, node).
    #[serde(skip)]
    on_track: Vec<Vec<(f64, NodeIndex)>>,
}

impl PartialEq for Network {
    /// Two networks are equal when their tracks and switches are (the graph follows).
    fn eq(&self, other: &Self) -> bool {
        self.origin == other.origin
            && self.tracks == other.tracks
            && self.junctions == other.junctions
    }
}

impl Network {
    /// Reads a GeoJSON `FeatureCollection` of `LineString` features with `properties.id`.
    pub fn from_geojson(text: &str, source: &str) -> Result<Self> {
        let bad = |what: String| Error::Input(format!("{source}: {what}"));
        let collection = match text.parse::<geojson::GeoJson>() {
            Ok(geojson::GeoJson::FeatureCollection(c)) => c,
            Ok(other) => {
                let kind = match other {
                    geojson::GeoJson::Geometry(_) => "a Geometry",
                    _ => "a single Feature",
                };
                return Err(bad(format!(
                    "not a GeoJSON FeatureCollection (it is {kind})"
                )));
            }
            Err(e) if serde_json::from_str::<serde_json::Value>(text).is_err() => {
                return Err(bad(format!("not JSON: {e}")))
            }
            Err(e) => return Err(bad(format!("not GeoJSON: {e}"))),
        };
        let mut lines: Vec<(String, Vec<LatLon>, Option<Vec<f64>>)> = Vec::new();
        for (i, f) in collection.features.iter().enumerate() {
            let coordinates = match f.geometry.as_ref().map(|g| &g.value) {
                Some(geojson::GeometryValue::LineString { coordinates }) => coordinates,
                other => {
                    return Err(bad(format!(
                        "feature {i} is not a LineString (its geometry type is {})",
                        other.map_or("missing", |g| g.type_name())
                    )))
                }
            };
            let id = f
                .properties
                .as_ref()
                .and_then(|p| p.get("id"))
                .and_then(|id| match id {
                    serde_json::Value::String(s) => Some(s.clone()),
                    serde_json::Value::Null => None,
                    other => Some(other.to_string()),
                })
                .filter(|id| !id.is_empty())
                .ok_or_else(|| bad(format!("feature {i} has no properties.id")))?;
            if lines.iter().any(|(other, _, _)| *other == id) {
                return Err(bad(format!("track ID {id:?} is given twice")));
            }
            let mut points = Vec::with_capacity(coordinates.len());
            let mut heights = Vec::with_capacity(coordinates.len());
            for c in coordinates {
                match *c.as_slice() {
                    [lon, lat, ..]
                        if (-90.0..=90.0).contains(&lat) && (-180.0..=180.0).contains(&lon) =>
                    {
                        points.push(LatLon { lat, lon });
                        if let Some(&h) = c.as_slice().get(2) {
                            if !(-1000.0..=9000.0).contains(&h) {
                                return Err(bad(format!(
                                    "track {id:?} has a height that is not one in m: {h}"
                                )));
                            }
                            heights.push(h);
                        }
                    }
                    _ => {
                        return Err(bad(format!(
                            "track {id:?} has a coordinate that is not [lon, lat]: {:?}",
                            c.as_slice()
                        )))
                    }
                }
            }
            if points.len() < 2 {
                return Err(bad(format!("track {id:?} has fewer than two coordinates")));
            }
            let heights = match heights.len() {
                0 => None,
                n if n == points.len() => Some(heights),
                n => {
                    return Err(bad(format!(
                        "track {id:?} gives a height for {n} of its {} coordinates (all or none)",
                        points.len()
                    )))
                }
            };
            lines.push((id, points, heights));
        }
        if lines.is_empty() {
            return Err(bad("holds no tracks".to_owned()));
        }
        let origin = lines[0].1[0];
        let tracks = lines
            .into_iter()
            .map(|(id, points, heights)| {
                TrackLine::with_heights(
                    id,
                    points.iter().map(|p| p.enu_from(origin)).collect(),
                    heights,
                )
            })
            .collect();
        let network = Network::from_tracks([origin.lat, origin.lon], tracks);
        let short: Vec<&str> = network
            .tracks
            .iter()
            .filter(|t| t.length_m() < 1.0)
            .map(|t| t.id.as_str())
            .collect();
        if !short.is_empty() {
            return Err(bad(format!(
                "tracks shorter than 1 m: {}",
                short.join(", ")
            )));
        }
        Ok(network)
    }

    /// A network of tracks in the plane of `origin` (lat, lon); the switches are found.
    pub fn from_tracks(origin: [f64; 2], tracks: Vec<TrackLine>) -> Self {
        let mut junctions = Vec::new();
        for (i, t) in tracks.iter().enumerate() {
            for end in [0.0, t.length_m()] {
                let p = t.point(end);
                for (j, u) in tracks.iter().enumerate() {
                    if i == j {
                        continue;
                    }
                    let q = u.project(p);
                    if q.distance_m > JOIN_M {
                        continue;
                    }
                    // Two ends that meet are one switch, not two.
                    let seen = junctions.iter().any(|k: &Junction| {
                        k.a.0 == j && k.b.0 == i && (k.a.1 - q.along_m).abs() < 2.0 * JOIN_M
                    });
                    if !seen {
                        junctions.push(Junction {
                            a: (i, end),
                            b: (j, q.along_m),
                        });
                    }
                }
            }
        }
        let mut network = Network {
            origin,
            tracks,
            junctions,
            graph: UnGraph::default(),
            on_track: Vec::new(),
        };
        network.index();
        network
    }

    /// Checks a network read from a file (a map's `network`): finite coordinates, every track
    /// of two points or more with its arc lengths from 0 and growing, at most
    /// [`MAX_JUNCTIONS`] switches, each on tracks of the network within their length.
    pub fn check(&self) -> std::result::Result<(), String> {
        if !self.origin.iter().all(|v| v.is_finite()) {
            return Err("the network's origin is not a coordinate".to_owned());
        }
        if self.tracks.is_empty() {
            return Err("the network has no tracks".to_owned());
        }
        for t in &self.tracks {
            if t.points.len() < 2 || t.along_m.len() != t.points.len() {
                return Err(format!(
                    "track {}: {} points and {} arc lengths (two or more, one each)",
                    t.id,
                    t.points.len(),
                    t.along_m.len()
                ));
            }
            let finite = t
                .points
                .iter()
                .flatten()
                .chain(&t.along_m)
                .all(|v| v.is_finite());
            let growing = t.along_m[0] == 0.0 && t.along_m.windows(2).all(|w| w[1] >= w[0]);
            if let Some(h) = &t.heights_m {
                if h.len() != t.points.len() || !h.iter().all(|v| v.is_finite()) {
                    return Err(format!(
                        "track {}: {} heights for {} points (one each, finite)",
                        t.id,
                        h.len(),
                        t.points.len()
                    ));
                }
            }
            if !finite || !growing || t.length_m() <= 0.0 || t.length_m() > 1e7 {
                return Err(format!(
                    "track {}: its points or arc lengths are not a line",
                    t.id
                ));
            }
        }
        if self.junctions.len() > MAX_JUNCTIONS {
            return Err(format!(
                "{} switches, more than the {MAX_JUNCTIONS} this version handles",
                self.junctions.len()
            ));
        }
        for j in &self.junctions {
            for (track, along_m) in [j.a, j.b] {
                // A switch at a track's end may lie a rounding error beyond it.
                let inside = self.tracks.get(track).is_some_and(|t| {
                    along_m.is_finite() && (-0.01..=t.length_m() + 0.01).contains(&along_m)
                });
                if !inside {
                    return Err(format!(
                        "a switch at track {track}, {along_m} m, is not on the network"
                    ));
                }
            }
        }
        Ok(())
    }

    /// Builds the track graph of the switches (after reading a network or changing it).
    pub fn index(&mut self) {
        let mut graph = UnGraph::with_capacity(2 * self.junctions.len(), 3 * self.junctions.len());
        let mut on_track: Vec<Vec<(f64, NodeIndex)>> = vec![Vec::new(); self.tracks.len()];
        for j in &self.junctions {
            let (a, b) = (graph.add_node(j.a), graph.add_node(j.b));
            graph.add_edge(a, b, 0.0);
            for (node, (track, along_m)) in [(a, j.a), (b, j.b)] {
                if let Some(list) = on_track.get_mut(track) {
                    list.push((along_m, node));
                }
            }
        }
        for list in &mut on_track {
            list.sort_by(|x, y| x.0.total_cmp(&y.0));
            for w in list.windows(2) {
                graph.add_edge(w[0].1, w[1].1, (w[1].0 - w[0].0).abs());
            }
        }
        self.graph = graph;
        self.on_track = on_track;
    }

    /// The nodes a route from `p` leaves by: the nearest switch end on its track behind it
    /// and ahead of it, with the distance to each.
    fn exits(&self, p: Place) -> impl Iterator<Item = (NodeIndex, f64)> + '_ {
        let list = self.on_track.get(p.0).map_or(&[][..], Vec::as_slice);
        let i = list.partition_point(|n| n.0 < p.1);
        [i.checked_sub(1), (i < list.len()).then_some(i)]
            .into_iter()
            .flatten()
            .map(move |k| (list[k].1, (p.1 - list[k].0).abs()))
    }

    /// The shortest route between two places over the switches: its length and its nodes.
    /// `None` when no track joins them or the direct way along one track is as short.
    fn shortest(&self, p: Place, q: Place) -> (f64, Option<Vec<NodeIndex>>) {
        let mut best = if p.0 == q.0 {
            ((p.1 - q.1).abs(), None)
        } else {
            (f64::INFINITY, None)
        };
        for (start, to_start) in self.exits(p) {
            for (goal, from_goal) in self.exits(q) {
                let found = petgraph::algo::astar(
                    &self.graph,
                    start,
                    |n| n == goal,
                    |e| *e.weight(),
                    |_| 0.0,
                );
                if let Some((d, path)) = found {
                    let d = to_start + d + from_goal;
                    if d < best.0 - 1e-9 {
                        best = (d, Some(path));
                    }
                }
            }
        }
        best
    }

    /// Shortest distance over the track graph between two places, m (infinite when no
    /// track joins them).
    pub fn route_distance_m(&self, p: Place, q: Place) -> f64 {
        self.shortest(p, q).0
    }

    /// The stretches of track of the shortest route from `p` to `q`, in order: (track, from,
    /// to) with `from > to` where the route runs against `along_m`. Empty when none joins
    /// them.
    pub fn route(&self, p: Place, q: Place) -> Vec<(usize, f64, f64)> {
        let (d, path) = self.shortest(p, q);
        if !d.is_finite() {
            return Vec::new();
        }
        let Some(path) = path else {
            return vec![(p.0, p.1, q.1)];
        };
        let place = |n: NodeIndex| self.graph[n];
        let (Some(&first), Some(&last)) = (path.first(), path.last()) else {
            return vec![(p.0, p.1, q.1)];
        };
        let mut legs = vec![(p.0, p.1, place(first).1)];
        for w in path.windows(2) {
            let (a, b) = (place(w[0]), place(w[1]));
            // Two ends of one switch are one place on two tracks: no stretch between them.
            if w[0].index() / 2 != w[1].index() / 2 {
                legs.push((a.0, a.1, b.1));
            }
        }
        legs.push((q.0, place(last).1, q.1));
        legs.retain(|l| (l.1 - l.2).abs() > 1e-9);
        if legs.is_empty() {
            legs.push((q.0, q.1, q.1));
        }
        legs
    }

    /// The index of a track ID.
    pub fn track_index(&self, id: &str) -> Option<usize> {
        self.tracks.iter().position(|t| t.id == id)
    }

    /// The distance from a local-plane point to the nearest track, m (infinite without
    /// tracks).
    pub fn nearest_track_m(&self, plane: [f64; 2]) -> f64 {
        self.tracks
            .iter()
            .map(|t| t.project(plane).distance_m)
            .fold(f64::INFINITY, f64::min)
    }

    /// The local-plane position of a fix.
    pub fn to_plane(&self, fix: LatLon) -> [f64; 2] {
        fix.enu_from(LatLon {
            lat: self.origin[0],
            lon: self.origin[1],
        })
    }

    /// Latitude and longitude of a place on the network.
    pub fn to_geodetic(&self, place: Place) -> LatLon {
        let p = self.tracks[place.0].point(place.1);
        let origin = LatLon {
            lat: self.origin[0],
            lon: self.origin[1],
        };
        LatLon::from_enu(origin, p)
    }

    /// The places the train may continue on when it reaches arc length `at` of `track`
    /// moving with `dir` (+1 along `along_m`, −1 against it): every track joined there whose
    /// direction continues the motion (within 30°), with its direction, and the track itself
    /// when it goes on. Each is (track, along, dir).
    pub fn continuations(&self, track: usize, at_m: f64, dir: f64) -> Vec<(usize, f64, f64)> {
        let t = &self.tracks[track];
        let heading = t.tangent(at_m).map(|c| c * dir);
        let mut out = Vec::new();
        let inside = at_m > 1e-6 && at_m < t.length_m() - 1e-6;
        let going_on = (dir > 0.0 && at_m < t.length_m() - 1e-6) || (dir < 0.0 && at_m > 1e-6);
        if going_on || inside {
            out.push((track, at_m, dir));
        }
        for j in &self.junctions {
            for (here, there) in [(j.a, j.b), (j.b, j.a)] {
                if here.0 != track || (here.1 - at_m).abs() > 0.5 {
                    continue;
                }
                let u = &self.tracks[there.0];
                let tangent = u.tangent(there.1);
                let cos = tangent[0] * heading[0] + tangent[1] * heading[1];
                for (d, c) in [(1.0, cos), (-1.0, -cos)] {
                    let room = if d > 0.0 {
                        there.1 < u.length_m() - 1e-6
                    } else {
                        there.1 > 1e-6
                    };
                    if c > 0.866 && room && !out.iter().any(|o| o.0 == there.0) {
                        out.push((there.0, there.1, d));
                    }
                }
            }
        }
        out
    }

    /// Whether another track lies within `within_m` of `place` in the plane and joins its
    /// track at a switch within `route_m` behind it: just past a switch, the straight track
    /// and the branch, which the field cannot yet tell apart. `motion` is the direction of
    /// travel along the track (+1, −1, or 0 standing: then a switch on either side counts).
    /// A switch ahead (a branch merging into the track) is not: the train cannot be on it.
    /// A parallel track farther away, or one that only crosses (no switch near), is not
    /// beside it.
    pub fn beside_branch(&self, place: Place, motion: f64, within_m: f64, route_m: f64) -> bool {
        let here = self.tracks[place.0].point(place.1);
        self.junctions.iter().any(|j| {
            let (own, other) = if j.a.0 == place.0 {
                (j.a, j.b)
            } else if j.b.0 == place.0 {
                (j.b, j.a)
            } else {
                return false;
            };
            if (own.1 - place.1).abs() > route_m || (place.1 - own.1) * motion < 0.0 {
                return false;
            }
            let line = &self.tracks[other.0];
            let beside = line.project(here);
            // Beside its line, not beyond its end (before the switch the train is on its
            // own track, whatever lies a metre ahead).
            let inside = beside.along_m > 1e-3 && beside.along_m < line.length_m() - 1e-3;
            inside
                && beside.distance_m <= within_m
                && (beside.along_m - other.1).abs() + (own.1 - place.1).abs() <= route_m
        })
    }

    /// Whether another track runs within `within_m` beside `place` that is another place,
    /// not the branch of a switch within `route_m` over the graph: the other line of a
    /// double track, which a receiver's fixes alone cannot tell from this one.
    pub fn other_track_beside(&self, place: Place, within_m: f64, route_m: f64) -> bool {
        let here = self.tracks[place.0].point(place.1);
        (self.tracks.iter().enumerate()).any(|(t, line)| {
            if t == place.0 {
                return false;
            }
            let beside = line.project(here);
            let inside = beside.along_m > 1e-3 && beside.along_m < line.length_m() - 1e-3;
            inside
                && beside.distance_m <= within_m
                && self.route_distance_m(place, (t, beside.along_m)) > route_m
        })
    }

    /// Junction places on `track` strictly between arc lengths `a` and `b` (either order),
    /// in the order met going from `a` to `b`.
    pub fn junctions_between(&self, track: usize, a: f64, b: f64) -> Vec<f64> {
        let (lo, hi) = if a < b { (a, b) } else { (b, a) };
        let mut out: Vec<f64> = self
            .junctions
            .iter()
            .flat_map(|j| [j.a, j.b])
            .filter(|p| p.0 == track && p.1 > lo && p.1 <= hi)
            .map(|p| p.1)
            .collect();
        out.sort_by(f64::total_cmp);
        out.dedup_by(|x, y| (*x - *y).abs() < 0.5);
        if a > b {
            out.reverse();
        }
        out
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// A, B 4 m to its right (south), X from A at 100 m to B at 140 m.
    pub(crate) fn two_tracks() -> Network {
        let a = TrackLine::new("A".into(), vec![[0.0, 0.0], [300.0, 0.0]]);
        let b = TrackLine::new("B".into(), vec![[0.0, -4.0], [300.0, -4.0]]);
        let x = TrackLine::new("X".into(), vec![[100.0, 0.0], [120.0, -2.0], [140.0, -4.0]]);
        Network::from_tracks([48.0, 11.0], vec![a, b, x])
    }

    #[test]
    fn the_ends_of_a_crossover_are_its_two_switches() {
        let n = two_tracks();
        assert_eq!(n.junctions.len(), 2, "{:?}", n.junctions);
        assert!(n
            .junctions
            .iter()
            .any(|j| j.a.0 == 2 && j.b.0 == 0 && (j.b.1 - 100.0).abs() < 1e-6));
        assert!(n
            .junctions
            .iter()
            .any(|j| j.a.0 == 2 && j.b.0 == 1 && (j.b.1 - 140.0).abs() < 1e-6));
    }

    #[test]
    fn distances_run_over_the_graph() {
        let n = two_tracks();
        let x = n.tracks[2].length_m();
        assert!((n.route_distance_m((0, 50.0), (0, 80.0)) - 30.0).abs() < 1e-9);
        let across = n.route_distance_m((0, 90.0), (1, 150.0));
        assert!((across - (10.0 + x + 10.0)).abs() < 1e-6, "{across}");
        let legs = n.route((0, 90.0), (1, 150.0));
        assert_eq!(legs.iter().map(|l| l.0).collect::<Vec<_>>(), vec![0, 2, 1]);
        assert!((legs[1].2 - x).abs() < 1e-6 && (legs[2].1 - 140.0).abs() < 1e-6);
    }

    #[test]
    fn routes_on_a_network_of_thousands_of_switches_are_searched_not_tabulated() {
        // Two 20 km tracks, 4 m apart, and 1 500 crossovers from A at x to B at x + 40 m:
        // 3 000 switches, 6 000 graph nodes (an all-pairs table would be 2·10¹¹ steps).
        let a = TrackLine::new("A".into(), vec![[0.0, 0.0], [20_000.0, 0.0]]);
        let b = TrackLine::new("B".into(), vec![[0.0, -4.0], [20_000.0, -4.0]]);
        let mut tracks = vec![a, b];
        let xs: Vec<f64> = (0..1500).map(|k| 10.0 + 13.3 * k as f64).collect();
        for (k, x) in xs.iter().enumerate() {
            tracks.push(TrackLine::new(
                format!("X{k}"),
                vec![[*x, 0.0], [x + 40.0, -4.0]],
            ));
        }
        let n = Network::from_tracks([48.0, 11.0], tracks);
        assert_eq!(n.junctions.len(), 3000);
        let crossing = 40f64.hypot(4.0);
        // Forwards from A to B: along A, over any crossover, along B.
        let d = n.route_distance_m((0, 5.0), (1, 19_995.0));
        assert!((d - (19_995.0 - 5.0 - 40.0 + crossing)).abs() < 1e-6, "{d}");
        // From B back to A: the best crossover is the one whose two ends bracket the places.
        let expected = xs
            .iter()
            .map(|x| (100.0 - (x + 40.0)).abs() + crossing + (x - 50.0).abs())
            .fold(f64::INFINITY, f64::min);
        let d = n.route_distance_m((1, 100.0), (0, 50.0));
        assert!((d - expected).abs() < 1e-6, "{d} against {expected}");
        let legs = n.route((1, 100.0), (0, 50.0));
        let total: f64 = legs.iter().map(|l| (l.2 - l.1).abs()).sum();
        assert!((total - expected).abs() < 1e-6, "{legs:?}");
        assert_eq!(legs.first().map(|l| l.0), Some(1));
        assert_eq!(legs.last().map(|l| l.0), Some(0));
    }

    #[test]
    fn past_a_switch_the_branch_is_beside_the_straight_track_until_they_part() {
        let n = two_tracks();
        // X leaves A at 100 m and reaches B, 4 m away, at 140 m: 0.1 m apart a metre.
        assert!(n.beside_branch((0, 105.0), 1.0, 1.75, 100.0));
        assert!(n.beside_branch((2, 5.0), 1.0, 1.75, 100.0));
        assert!(n.beside_branch((0, 105.0), 0.0, 1.75, 100.0), "standing");
        assert!(
            !n.beside_branch((0, 125.0), 1.0, 1.75, 100.0),
            "2.5 m apart"
        );
        // Before the switch the train is on A, however near X's start.
        assert!(!n.beside_branch((0, 60.0), 1.0, 1.75, 100.0));
        assert!(!n.beside_branch((0, 99.5), 1.0, 1.75, 100.0));
        // On B before X merges into it at 140 m the train cannot be on X; past it, going
        // back west, X is the branch it may have taken.
        assert!(!n.beside_branch((1, 135.0), 1.0, 1.75, 100.0));
        assert!(n.beside_branch((1, 135.0), -1.0, 1.75, 100.0));
        // The parallel track B, 4 m away, is never beside A.
        assert!(!n.beside_branch((1, 20.0), 1.0, 1.75, 100.0));
    }

    #[test]
    fn a_switch_offers_only_the_tracks_that_continue_the_motion() {
        let n = two_tracks();
        let ahead = n.continuations(0, 100.0, 1.0);
        assert_eq!(ahead.len(), 2, "{ahead:?}");
        assert!(ahead.contains(&(2, 0.0, 1.0)));
        // Coming back along A the crossover's start is behind the train: no turn into it.
        assert_eq!(n.continuations(0, 100.0, -1.0), vec![(0, 100.0, -1.0)]);
        // At the end of X the train can only go on along B.
        let x = n.tracks[2].length_m();
        assert_eq!(n.continuations(2, x, 1.0), vec![(1, 140.0, 1.0)]);
    }

    #[test]
    fn bad_geojson_is_one_clear_error() {
        for (text, says) in [
            ("{", "not JSON"),
            ("{\"type\":\"FeatureCollection\",\"features\":[]}", "no tracks"),
            ("{\"features\":[]}", "not GeoJSON"),
            (
                "{\"type\":\"Feature\",\"geometry\":null,\"properties\":null}",
                "not a GeoJSON FeatureCollection (it is a single Feature)",
            ),
            (
                "{\"type\":\"FeatureCollection\",\"features\":[{\"type\":\"Feature\",\"geometry\":{\"type\":\"Point\",\"coordinates\":[1,2]},\"properties\":{\"id\":\"A\"}}]}",
                "not a LineString (its geometry type is Point)",
            ),
            (
                "{\"type\":\"FeatureCollection\",\"features\":[{\"type\":\"Feature\",\"geometry\":{\"type\":\"LineString\",\"coordinates\":[[1,2],[1,2.001]]},\"properties\":{}}]}",
                "no properties.id",
            ),
            (
                "{\"type\":\"FeatureCollection\",\"features\":[{\"type\":\"Feature\",\"geometry\":{\"type\":\"LineString\",\"coordinates\":[[1,2],[1,95]]},\"properties\":{\"id\":\"A\"}}]}",
                "not [lon, lat]",
            ),
            (
                "{\"type\":\"FeatureCollection\",\"features\":[{\"type\":\"Feature\",\"geometry\":{\"type\":\"LineString\",\"coordinates\":[[11,48,500],[11.001,48]]},\"properties\":{\"id\":\"A\"}}]}",
                "gives a height for 1 of its 2 coordinates",
            ),
            (
                "{\"type\":\"FeatureCollection\",\"features\":[{\"type\":\"Feature\",\"geometry\":{\"type\":\"LineString\",\"coordinates\":[[11,48,1e6],[11.001,48,0]]},\"properties\":{\"id\":\"A\"}}]}",
                "a height that is not one in m",
            ),
        ] {
            let e = Network::from_geojson(text, "t.geojson").unwrap_err().to_string();
            assert!(e.contains(says) && e.starts_with("t.geojson"), "{e}");
        }
    }

    #[test]
    fn the_rails_heights_give_the_gradient_along_the_line() {
        // 1 000 m east at 48° N (1° of longitude is 74.5 km there), rising 10 m over the
        // first half and level after.
        let text = r#"{"type":"FeatureCollection","features":[{"type":"Feature",
            "geometry":{"type":"LineString","coordinates":[[11,48,500],[11.0067,48,510],[11.0134,48,510]]},
            "properties":{"id":"A"}}]}"#;
        let n = Network::from_geojson(text, "t.geojson").unwrap();
        let a = &n.tracks[0];
        let half = a.along_m[1];
        assert!((a.grade(half / 2.0) - 10.0 / half).abs() < 1e-9);
        assert_eq!(a.grade(half + 100.0), 0.0);
        // Without heights a line is level.
        assert_eq!(two_tracks().tracks[0].grade(50.0), 0.0);
    }
}
