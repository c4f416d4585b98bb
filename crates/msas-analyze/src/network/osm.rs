//! `msas-analyze network --osm`: a track network from OpenStreetMap (CONTRACT §11), written as
//! the GeoJSON of §8.
//!
//! The `railway=rail` ways of an `.osm.pbf` file (read by the `osmpbf` crate: its indexed
//! reader finds the ways and then only their nodes) become stretches between switches. A
//! node is a switch where a way ends on another way or where three or more way ends meet
//! (ways that share a node), or where OSM tags it `railway=switch`; a node that ways only
//! pass through (a diamond crossing, shared but with no way ending there) is not. Ways that
//! meet end to end at a node that is no switch are joined into one stretch. A line that
//! crosses another without a shared node (a bridge) is not joined to it. Each stretch's
//! `properties.id` names the ways it is made of (`w123+w456`; a way cut at a switch gives
//! `w123:1`, `w123:2`, … in its own order), with `osm_ref` and `name` where OSM has them
//! (distinct values joined by `;`, OSM's own separator).

use std::collections::{BTreeMap, BTreeSet, HashMap};
use std::path::Path;

use serde_json::json;

use crate::error::{Error, Result};

/// A `railway=rail` way.
#[derive(Debug, Clone, PartialEq)]
pub struct OsmWay {
    /// The way's id.
    pub id: i64,
    /// Its nodes, in order.
    pub nodes: Vec<i64>,
    /// `name`, if tagged.
    pub name: Option<String>,
    /// `ref`, if tagged.
    pub osm_ref: Option<String>,
}

/// A node of a railway way.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OsmNode {
    /// Latitude, degrees.
    pub lat: f64,
    /// Longitude, degrees.
    pub lon: f64,
    /// Tagged `railway=switch`.
    pub switch: bool,
}

/// One line of the network: the ways between two switches (or track ends).
#[derive(Debug, Clone, PartialEq)]
pub struct Stretch {
    /// `w123+w456`.
    pub id: String,
    /// The OSM nodes, in order.
    pub nodes: Vec<i64>,
    /// `name` of its ways.
    pub name: Option<String>,
    /// `ref` of its ways.
    pub osm_ref: Option<String>,
}

/// A bounding box, degrees: west, south, east, north.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Bbox {
    /// Western edge (longitude).
    pub west: f64,
    /// Southern edge (latitude).
    pub south: f64,
    /// Eastern edge (longitude).
    pub east: f64,
    /// Northern edge (latitude).
    pub north: f64,
}

impl Bbox {
    /// `W,S,E,N` in degrees.
    pub fn parse(text: &str) -> Option<Bbox> {
        let v: Vec<f64> = (text.split(','))
            .map(|p| p.trim().parse::<f64>())
            .collect::<std::result::Result<_, _>>()
            .ok()?;
        let [west, south, east, north] = v[..] else {
            return None;
        };
        let ok = (-180.0..=180.0).contains(&west)
            && (-180.0..=180.0).contains(&east)
            && (-90.0..=90.0).contains(&south)
            && (-90.0..=90.0).contains(&north)
            && west < east
            && south < north;
        ok.then_some(Bbox {
            west,
            south,
            east,
            north,
        })
    }

    fn contains(&self, n: &OsmNode) -> bool {
        (self.west..=self.east).contains(&n.lon) && (self.south..=self.north).contains(&n.lat)
    }
}

/// The `railway=rail` ways of a PBF file and their nodes.
pub fn read_pbf(path: &Path) -> Result<(Vec<OsmWay>, HashMap<i64, OsmNode>)> {
    use osmpbf::{Element, IndexedReader};
    let not_pbf = |e: osmpbf::Error| {
        Error::Input(format!(
            "{}: cannot read it as an OpenStreetMap PBF file ({e})",
            path.display()
        ))
    };
    if path.is_dir() {
        return Err(Error::Input(format!(
            "{} is a folder: give an .osm.pbf file",
            path.display()
        )));
    }
    let mut reader = IndexedReader::from_path(path).map_err(|e| match e.kind() {
        osmpbf::ErrorKind::Io(_) => {
            Error::io(path, std::io::Error::other(e.to_string().trim().to_owned()))
        }
        _ => not_pbf(e),
    })?;
    let mut ways = Vec::new();
    let mut nodes = HashMap::new();
    let mut node = |id: i64, lat: f64, lon: f64, switch: bool| {
        nodes.insert(id, OsmNode { lat, lon, switch });
    };
    let switch = |kv: (&str, &str)| kv == ("railway", "switch");
    reader
        .read_ways_and_deps(
            |way| way.tags().any(|kv| kv == ("railway", "rail")),
            |element| match element {
                Element::Way(way) => ways.push(OsmWay {
                    id: way.id(),
                    nodes: way.refs().collect(),
                    name: tag(way.tags(), "name"),
                    osm_ref: tag(way.tags(), "ref"),
                }),
                Element::Node(n) => node(n.id(), n.lat(), n.lon(), n.tags().any(switch)),
                Element::DenseNode(n) => node(n.id(), n.lat(), n.lon(), n.tags().any(switch)),
                Element::Relation(_) => {}
            },
        )
        .map_err(not_pbf)?;
    Ok((ways, nodes))
}

/// The value of `key` among `tags`.
fn tag<'a>(mut tags: impl Iterator<Item = (&'a str, &'a str)>, key: &str) -> Option<String> {
    tags.find(|(k, _)| *k == key).map(|(_, v)| v.to_owned())
}

/// The stretches between switches of `ways` (those with a node in `bbox`, when given), in
/// the order of their first way's id. Nodes missing from `nodes` are dropped from their way
/// (an extract's edge); a way left with fewer than two is dropped.
pub fn stretches(
    ways: &[OsmWay],
    nodes: &HashMap<i64, OsmNode>,
    bbox: Option<Bbox>,
) -> Vec<Stretch> {
    let mut kept: Vec<OsmWay> = (ways.iter())
        .map(|w| OsmWay {
            nodes: (w.nodes.iter().copied())
                .filter(|n| nodes.contains_key(n))
                .collect(),
            ..w.clone()
        })
        .filter(|w| w.nodes.len() >= 2)
        .filter(|w| bbox.is_none_or(|b| w.nodes.iter().any(|n| b.contains(&nodes[n]))))
        .collect();
    kept.sort_by_key(|w| w.id);
    // Per node: the way ends there, and the ways that pass through.
    let mut ends: HashMap<i64, usize> = HashMap::new();
    let mut passes: HashMap<i64, usize> = HashMap::new();
    for w in &kept {
        let last = w.nodes.len() - 1;
        for (i, n) in w.nodes.iter().enumerate() {
            if i == 0 || i == last {
                *ends.entry(*n).or_default() += 1;
            } else {
                *passes.entry(*n).or_default() += 1;
            }
        }
    }
    let get = |m: &HashMap<i64, usize>, n: i64| m.get(&n).copied().unwrap_or(0);
    // A switch: tagged, or a way ends where some other way is (its degree, ends counting one
    // and passes two, at least three). A lone end is a track's end: a break too.
    let breaks = |n: i64| -> bool {
        let (e, p) = (get(&ends, n), get(&passes, n));
        nodes[&n].switch || (e > 0 && e + 2 * p >= 3) || (e == 1 && p == 0)
    };
    // Cut every way at its switches.
    struct Segment {
        id: String,
        way: usize,
        nodes: Vec<i64>,
    }
    let mut segments: Vec<Segment> = Vec::new();
    for (k, w) in kept.iter().enumerate() {
        let mut parts: Vec<Vec<i64>> = vec![vec![w.nodes[0]]];
        let last = w.nodes.len() - 1;
        for (i, &n) in w.nodes.iter().enumerate().skip(1) {
            if let Some(part) = parts.last_mut() {
                part.push(n);
            }
            if i < last && breaks(n) {
                parts.push(vec![n]);
            }
        }
        let many = parts.len() > 1;
        for (p, nodes) in parts.into_iter().enumerate() {
            let id = if many {
                format!("w{}:{}", w.id, p + 1)
            } else {
                format!("w{}", w.id)
            };
            segments.push(Segment { id, way: k, nodes });
        }
    }
    // Join the segments that meet end to end where there is no switch: walk each chain from
    // a segment whose start is a switch or a track's end (then what is left are rings).
    let mut at: HashMap<i64, Vec<usize>> = HashMap::new();
    for (s, seg) in segments.iter().enumerate() {
        for n in [seg.nodes[0], seg.nodes[seg.nodes.len() - 1]] {
            at.entry(n).or_default().push(s);
        }
    }
    let mut used = vec![false; segments.len()];
    let mut out = Vec::new();
    let starts: Vec<usize> = (0..segments.len())
        .filter(|&s| {
            let first = segments[s].nodes[0];
            breaks(first) || at[&first].len() != 2
        })
        .chain(0..segments.len())
        .collect();
    for start in starts {
        if used[start] {
            continue;
        }
        used[start] = true;
        let mut chain = std::collections::VecDeque::from([start]);
        let mut line = std::collections::VecDeque::from(segments[start].nodes.clone());
        // Onwards from the last node, then back from the first, until a switch, a track's
        // end, or the line closing on itself (a ring).
        for onwards in [true, false] {
            while let (Some(&first), Some(&last)) = (line.front(), line.back()) {
                let (here, other_end) = if onwards {
                    (last, first)
                } else {
                    (first, last)
                };
                if breaks(here) || here == other_end {
                    break;
                }
                let Some(&next) = at[&here].iter().find(|&&s| !used[s]) else {
                    break;
                };
                used[next] = true;
                let mut more = segments[next].nodes.clone();
                if onwards {
                    if more[0] != here {
                        more.reverse();
                    }
                    line.extend(more.into_iter().skip(1));
                    chain.push_back(next);
                } else {
                    if more[more.len() - 1] != here {
                        more.reverse();
                    }
                    more.pop();
                    for n in more.into_iter().rev() {
                        line.push_front(n);
                    }
                    chain.push_front(next);
                }
            }
        }
        let line: Vec<i64> = line.into_iter().collect();
        let distinct = |f: &dyn Fn(&OsmWay) -> &Option<String>| -> Option<String> {
            let values: BTreeSet<&str> = (chain.iter())
                .filter_map(|&s| f(&kept[segments[s].way]).as_deref())
                .collect();
            (!values.is_empty()).then(|| values.into_iter().collect::<Vec<_>>().join(";"))
        };
        let key = chain.iter().copied().min().unwrap_or(start);
        out.push((
            key,
            Stretch {
                id: (chain.iter())
                    .map(|&s| segments[s].id.as_str())
                    .collect::<Vec<_>>()
                    .join("+"),
                name: distinct(&|w| &w.name),
                osm_ref: distinct(&|w| &w.osm_ref),
                nodes: line,
            },
        ));
    }
    // In the order of their ways' ids.
    out.sort_by_key(|(key, _)| *key);
    out.into_iter().map(|(_, s)| s).collect()
}

/// The stretches as the GeoJSON of CONTRACT §8: `[lon, lat]` to 1e-7 degrees (1 cm).
pub fn to_geojson(stretches: &[Stretch], nodes: &HashMap<i64, OsmNode>) -> String {
    let round = |v: f64| (v * 1e7).round() / 1e7;
    let features: Vec<serde_json::Value> = (stretches.iter())
        .map(|s| {
            let mut properties = serde_json::Map::new();
            properties.insert("id".to_owned(), json!(s.id));
            if let Some(r) = &s.osm_ref {
                properties.insert("osm_ref".to_owned(), json!(r));
            }
            if let Some(n) = &s.name {
                properties.insert("name".to_owned(), json!(n));
            }
            let coordinates: Vec<[f64; 2]> = (s.nodes.iter())
                .map(|n| [round(nodes[n].lon), round(nodes[n].lat)])
                .collect();
            json!({
                "type": "Feature",
                "properties": properties,
                "geometry": {"type": "LineString", "coordinates": coordinates},
            })
        })
        .collect();
    let mut text = serde_json::to_string_pretty(&json!({
        "type": "FeatureCollection",
        "features": features,
    }))
    .unwrap_or_default();
    text.push('\n');
    text
}

/// What `network --osm` made.
#[derive(Debug, Clone, PartialEq)]
pub struct OsmReport {
    /// `railway=rail` ways used.
    pub ways: usize,
    /// Lines written.
    pub stretches: usize,
    /// Their length, m.
    pub length_m: f64,
    /// Switches: stretch ends shared with another stretch, counted once per place.
    pub switches: usize,
    /// Track ends (buffer stops, or the edge of the extract).
    pub ends: usize,
    /// Stretches per `name`.
    pub names: BTreeMap<String, usize>,
}

/// Reads `osm`, writes `output` (whole or not at all: `existing` says whether an existing
/// file may be replaced).
pub fn run(
    osm: &Path,
    bbox: Option<Bbox>,
    output: &Path,
    existing: msas_output::Existing,
) -> Result<OsmReport> {
    let staged = msas_output::StagedFile::new(output, existing)?;
    let (ways, nodes) = read_pbf(osm)?;
    let lines = stretches(&ways, &nodes, bbox);
    if lines.is_empty() {
        return Err(Error::Data(format!(
            "{}: no railway=rail way{}",
            osm.display(),
            if bbox.is_some() {
                " with a node inside --bbox"
            } else {
                ""
            }
        )));
    }
    let text = to_geojson(&lines, &nodes);
    staged.write(&text)?;
    staged.commit()?;
    let mut end_count: HashMap<i64, usize> = HashMap::new();
    for s in &lines {
        for n in [s.nodes[0], s.nodes[s.nodes.len() - 1]] {
            *end_count.entry(n).or_default() += 1;
        }
    }
    // A stretch end on another stretch's interior is a switch too.
    let interior: BTreeSet<i64> = (lines.iter())
        .flat_map(|s| s.nodes[1..s.nodes.len() - 1].iter().copied())
        .collect();
    let switches = (end_count.iter())
        .filter(|(n, c)| **c >= 2 || interior.contains(n))
        .count();
    let ends = (end_count.iter())
        .filter(|(n, c)| **c == 1 && !interior.contains(n))
        .count();
    let mut names = BTreeMap::new();
    for s in &lines {
        *names.entry(s.name.clone().unwrap_or_default()).or_default() += 1;
    }
    let used: BTreeSet<&str> = (lines.iter())
        .flat_map(|s| s.id.split('+'))
        .map(|id| id.split(':').next().unwrap_or(id))
        .collect();
    Ok(OsmReport {
        ways: used.len(),
        stretches: lines.len(),
        length_m: lines.iter().map(|s| length_m(&s.nodes, &nodes)).sum(),
        switches,
        ends,
        names,
    })
}

/// Length of a line of nodes on the sphere (haversine), m.
fn length_m(line: &[i64], nodes: &HashMap<i64, OsmNode>) -> f64 {
    const EARTH_RADIUS_M: f64 = 6_371_008.8;
    line.windows(2)
        .map(|w| {
            let (a, b) = (nodes[&w[0]], nodes[&w[1]]);
            let (p1, p2) = (a.lat.to_radians(), b.lat.to_radians());
            let dp = p2 - p1;
            let dl = (b.lon - a.lon).to_radians();
            let h = (dp / 2.0).sin().powi(2) + p1.cos() * p2.cos() * (dl / 2.0).sin().powi(2);
            2.0 * EARTH_RADIUS_M * h.sqrt().min(1.0).asin()
        })
        .sum()
}

/// The report's summary table.
pub fn table(report: &OsmReport) -> String {
    let mut out = format!(
        "{} ways → {} lines, {:.1} km of track, {} switches, {} track ends\n",
        report.ways,
        report.stretches,
        report.length_m / 1000.0,
        report.switches,
        report.ends
    );
    for (name, count) in &report.names {
        let name = if name.is_empty() { "(no name)" } else { name };
        out.push_str(&format!("  {count:>5}  {name}\n"));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Nodes on a grid: node `id` at (lat 48 + y·1e-4, lon 11 + x·1e-4).
    fn grid(points: &[(i64, f64, f64)], switches: &[i64]) -> HashMap<i64, OsmNode> {
        (points.iter())
            .map(|&(id, x, y)| {
                (
                    id,
                    OsmNode {
                        lat: 48.0 + y * 1e-4,
                        lon: 11.0 + x * 1e-4,
                        switch: switches.contains(&id),
                    },
                )
            })
            .collect()
    }

    fn way(id: i64, nodes: &[i64]) -> OsmWay {
        OsmWay {
            id,
            nodes: nodes.to_vec(),
            name: Some("Main line".to_owned()),
            osm_ref: None,
        }
    }

    fn ids(s: &[Stretch]) -> Vec<(&str, Vec<i64>)> {
        s.iter().map(|s| (s.id.as_str(), s.nodes.clone())).collect()
    }

    #[test]
    fn ways_end_to_end_are_one_line_and_a_branch_cuts_the_through_way_at_its_switch() {
        // 1-2-3 (way 10) continues as 3-4-5 (way 11): one line. A branch 4-6 (way 12) leaves
        // way 11 at node 4: way 11 is cut there, and the line before the switch is 10+11:1.
        let nodes = grid(
            &[
                (1, 0.0, 0.0),
                (2, 1.0, 0.0),
                (3, 2.0, 0.0),
                (4, 3.0, 0.0),
                (5, 4.0, 0.0),
                (6, 4.0, 1.0),
            ],
            &[],
        );
        let ways = [way(10, &[1, 2, 3]), way(11, &[3, 4, 5]), way(12, &[4, 6])];
        assert_eq!(
            ids(&stretches(&ways, &nodes, None)),
            vec![
                ("w10+w11:1", vec![1, 2, 3, 4]),
                ("w11:2", vec![4, 5]),
                ("w12", vec![4, 6]),
            ]
        );
        // Without the branch, one line of both ways.
        assert_eq!(
            ids(&stretches(&ways[..2], &nodes, None)),
            vec![("w10+w11", vec![1, 2, 3, 4, 5])]
        );
    }

    #[test]
    fn a_tagged_switch_cuts_a_diamond_crossing_does_not() {
        let nodes = grid(
            &[
                (1, 0.0, 0.0),
                (2, 1.0, 0.0),
                (3, 2.0, 0.0),
                (4, 1.0, -1.0),
                (5, 1.0, 1.0),
            ],
            &[],
        );
        // Way 20 (1-2-3) and way 21 (4-2-5) cross at node 2, which both pass through.
        let ways = [way(20, &[1, 2, 3]), way(21, &[4, 2, 5])];
        assert_eq!(
            ids(&stretches(&ways, &nodes, None)),
            vec![("w20", vec![1, 2, 3]), ("w21", vec![4, 2, 5])]
        );
        let mut tagged = nodes.clone();
        if let Some(n) = tagged.get_mut(&2) {
            n.switch = true;
        }
        assert_eq!(stretches(&ways[..1], &tagged, None).len(), 2);
    }

    #[test]
    fn a_ring_without_switches_is_one_line_and_the_bbox_keeps_the_ways_inside() {
        let nodes = grid(
            &[
                (1, 0.0, 0.0),
                (2, 1.0, 0.0),
                (3, 1.0, 1.0),
                (7, 50.0, 50.0),
                (8, 51.0, 50.0),
            ],
            &[],
        );
        let ways = [way(30, &[1, 2]), way(31, &[2, 3, 1]), way(32, &[7, 8])];
        let all = stretches(&ways, &nodes, None);
        assert_eq!(all.len(), 2);
        assert_eq!(all[0].id, "w30+w31");
        assert_eq!(all[0].nodes.len(), 4);
        let near = Bbox::parse("10.99,47.99,11.001,48.001").unwrap();
        assert_eq!(ids(&stretches(&ways, &nodes, Some(near)))[0].0, "w30+w31");
        assert_eq!(stretches(&ways, &nodes, Some(near)).len(), 1);
        assert_eq!(Bbox::parse("11,48,10,49"), None);
        assert_eq!(Bbox::parse("11,48,12"), None);
    }

    #[test]
    fn the_geojson_is_the_networks_and_names_its_ways() {
        let nodes = grid(&[(1, 0.0, 0.0), (2, 10.0, 0.0)], &[]);
        let lines = stretches(&[way(40, &[1, 2])], &nodes, None);
        let text = to_geojson(&lines, &nodes);
        let network = super::super::Network::from_geojson(&text, "osm").unwrap();
        assert_eq!(network.tracks.len(), 1);
        assert_eq!(network.tracks[0].id, "w40");
        // 10e-4 degrees of longitude at 48° N.
        let want = 1e-3f64.to_radians() * 6_371_008.8 * 48f64.to_radians().cos();
        assert!((length_m(&lines[0].nodes, &nodes) - want).abs() < 0.01);
        assert!(text.contains("\"name\": \"Main line\""));
    }
}
