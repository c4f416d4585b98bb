//! Runs from the GNSS track (thesis §4.2.1): passages from the start point to the end point,
//! and the conversion of time to distance travelled by integrating the speed over ground.

use msas_mcap::messages::{GnssVelocity, LocationFix};
use msas_mcap::topics::{GNSS_FIX, GNSS_VELOCITY};
use msas_mcap::Recording;
use serde::Serialize;

use crate::error::{decode, Error, Result};

pub use crate::core::geo::LatLon;

/// Values with their log times, ns.
type Timed<T> = Vec<(u64, T)>;

/// The GNSS track of a recording.
#[derive(Debug, Clone, PartialEq)]
pub struct Track {
    /// Fix times, ns, ascending.
    pub fix_ns: Vec<u64>,
    /// Fix positions.
    pub fix: Vec<LatLon>,
    /// Velocity times, ns, ascending.
    pub speed_ns: Vec<u64>,
    /// Speed over ground, m/s.
    pub speed_mps: Vec<f64>,
    /// Distance travelled at each velocity time since the first, m.
    distance_m: Vec<f64>,
}

impl Track {
    /// Reads `/gnss/fix` and `/gnss/velocity`. The GNSS messages sit in every chunk, so the
    /// whole file is decompressed: two threads share the work, half of the time span each.
    pub fn read(path: &std::path::Path) -> Result<Self> {
        let recording = Recording::open(path)?;
        let (first, last) = recording.time_span_ns().unwrap_or((0, 0));
        let middle = first + (last - first) / 2;
        let read_span = |from: u64, to: u64| -> Result<(Timed<LatLon>, Timed<f64>)> {
            let recording = Recording::open(path)?;
            // One pass over both topics: the chunks are decompressed once.
            let (mut fixes, mut speeds) = (Vec::new(), Vec::new());
            let mut messages =
                recording.raw_messages_between(&[GNSS_FIX, GNSS_VELOCITY], from, to)?;
            while let Some(m) = messages.next_raw()? {
                if &**m.topic == GNSS_FIX {
                    let fix: LocationFix = decode(path, &m)?;
                    fixes.push((m.log_time_ns, LatLon::from(&fix)));
                } else {
                    let v: GnssVelocity = decode(path, &m)?;
                    speeds.push((m.log_time_ns, v.speed_mps));
                }
            }
            Ok((fixes, speeds))
        };
        let (a, b) = std::thread::scope(|scope| {
            let later = scope.spawn(|| read_span(middle, u64::MAX));
            let a = read_span(0, middle);
            let b = later
                .join()
                .unwrap_or_else(|_| Err(Error::Data("a reading thread failed".to_owned())));
            (a, b)
        });
        let ((mut fixes, mut speeds), (more_fixes, more_speeds)) = (a?, b?);
        fixes.extend(more_fixes);
        speeds.extend(more_speeds);
        let (fix_ns, fix) = fixes.into_iter().unzip();
        let (speed_ns, speed_mps) = speeds.into_iter().unzip();
        Track::new(fix_ns, fix, speed_ns, speed_mps)
    }

    /// A track from its series.
    pub fn new(
        fix_ns: Vec<u64>,
        fix: Vec<LatLon>,
        speed_ns: Vec<u64>,
        speed_mps: Vec<f64>,
    ) -> Result<Self> {
        if fix.is_empty() {
            return Err(Error::Data(
                "the recording has no GNSS fixes (/gnss/fix)".to_owned(),
            ));
        }
        if speed_mps.len() < 2 {
            return Err(Error::Data(
                "GNSS speed missing: the recording has no speed over ground (/gnss/velocity) to convert time to distance".to_owned(),
            ));
        }
        let mut distance_m = vec![0.0];
        for i in 1..speed_ns.len() {
            let dt = (speed_ns[i] - speed_ns[i - 1]) as f64 / 1e9;
            distance_m.push(distance_m[i - 1] + 0.5 * (speed_mps[i] + speed_mps[i - 1]) * dt);
        }
        Ok(Track {
            fix_ns,
            fix,
            speed_ns,
            speed_mps,
            distance_m,
        })
    }

    /// Speed over ground at time `t_ns`, m/s: linear between the velocities, held beyond.
    pub fn speed_at(&self, t_ns: u64) -> f64 {
        let i = self.speed_ns.partition_point(|&t| t <= t_ns);
        if i == 0 {
            return self.speed_mps[0];
        }
        if i == self.speed_ns.len() {
            return self.speed_mps[i - 1];
        }
        let (t0, t1) = (self.speed_ns[i - 1], self.speed_ns[i]);
        let f = (t_ns - t0) as f64 / (t1 - t0) as f64;
        self.speed_mps[i - 1] + f * (self.speed_mps[i] - self.speed_mps[i - 1])
    }

    /// Whether the vehicle stands at `t_ns` (its speed below [`STANDSTILL_MPS`]).
    pub fn stands_at(&self, t_ns: u64) -> bool {
        self.speed_at(t_ns) < STANDSTILL_MPS
    }

    /// Distance travelled at time `t_ns` since the first velocity, m: the integral of the
    /// speed, linear between fixes (thesis §2.3.3). Constant outside the velocities' span.
    pub fn distance_at(&self, t_ns: u64) -> f64 {
        let i = self.speed_ns.partition_point(|&t| t <= t_ns);
        if i == 0 {
            return 0.0;
        }
        if i == self.speed_ns.len() {
            return self.distance_m[i - 1];
        }
        let (t0, t1) = (self.speed_ns[i - 1], self.speed_ns[i]);
        let span = (t1 - t0) as f64 / 1e9;
        let tau = (t_ns - t0) as f64 / 1e9;
        let (v0, v1) = (self.speed_mps[i - 1], self.speed_mps[i]);
        self.distance_m[i - 1] + v0 * tau + (v1 - v0) / (2.0 * span) * tau * tau
    }
}

/// Below this GNSS speed the vehicle stands, m/s: three times the u-blox M8's 0.05 m/s
/// velocity noise. Its distance does not advance, and it may turn round (a walker at the end
/// of a route), so its samples at standstill are kept out of the signatures and a run's ends
/// are moved to its stops.
pub const STANDSTILL_MPS: f64 = 0.15;

/// A closest approach to the start or end point less than this far (travelled) from a stop
/// there is the receiver's position noise around the stop, m: the run starts or ends at the
/// stop instead, and not a little way into the passage back.
const SNAP_TO_STOP_M: f64 = 1.0;

/// One passage from the start to the end point.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Run {
    /// Number, from 1, in time order.
    pub number: usize,
    /// When the track passes closest to the start point, ns.
    pub start_ns: u64,
    /// When it passes closest to the end point, ns.
    pub end_ns: u64,
    /// Distance travelled from start to end, m.
    pub length_m: f64,
    /// Closest approach to the start and end points, m.
    pub start_miss_m: f64,
    /// Closest approach to the end point, m.
    pub end_miss_m: f64,
}

impl Run {
    /// Duration, s.
    pub fn duration_s(&self) -> f64 {
        (self.end_ns - self.start_ns) as f64 / 1e9
    }

    /// Mean speed, m/s.
    pub fn mean_speed_mps(&self) -> f64 {
        self.length_m / self.duration_s().max(1e-9)
    }
}

/// The time of closest approach to `point` among fixes `lo..=hi`, interpolating between
/// consecutive fixes, and the distance then.
fn closest_approach(track: &Track, lo: usize, hi: usize, point: LatLon) -> (u64, f64) {
    let p = |i: usize| track.fix[i].enu_from(point);
    let mut best = (track.fix_ns[lo], f64::INFINITY);
    for i in lo..=hi {
        let a = p(i);
        let d = a[0].hypot(a[1]);
        if d < best.1 {
            best = (track.fix_ns[i], d);
        }
        if i < hi {
            let b = p(i + 1);
            let ab = [b[0] - a[0], b[1] - a[1]];
            let len2 = ab[0] * ab[0] + ab[1] * ab[1];
            if len2 > 1e-6 {
                let f = (-(a[0] * ab[0] + a[1] * ab[1]) / len2).clamp(0.0, 1.0);
                let q = [a[0] + f * ab[0], a[1] + f * ab[1]];
                let d = q[0].hypot(q[1]);
                if d < best.1 {
                    let (t0, t1) = (track.fix_ns[i], track.fix_ns[i + 1]);
                    best = (t0 + ((t1 - t0) as f64 * f) as u64, d);
                }
            }
        }
    }
    best
}

/// What to tell a user whose point the track never passes: how near it comes, and, where the
/// point with latitude and longitude swapped lies on the track, that they are swapped.
fn never_near_hint(track: &Track, point: LatLon, radius_m: f64) -> String {
    let nearest = |p: LatLon| {
        (track.fix.iter())
            .map(|f| {
                let d = f.enu_from(p);
                d[0].hypot(d[1])
            })
            .fold(f64::INFINITY, f64::min)
    };
    let swapped = LatLon {
        lat: point.lon,
        lon: point.lat,
    };
    if swapped.lat.abs() <= 90.0 && nearest(swapped) <= radius_m {
        return format!(
            " (LAT and LON swapped? {:.6},{:.6} is on the track)",
            swapped.lat, swapped.lon
        );
    }
    let d = nearest(point);
    if d.is_finite() {
        let first = track.fix[0];
        format!(
            " (nearest {d:.0} m; the first fix is {:.6},{:.6}; `msas-record info` lists the fixes' extent)",
            first.lat, first.lon
        )
    } else {
        String::new()
    }
}

/// Finds the runs: a visit within `radius_m` of the start point followed directly by a visit
/// to the end point. Passages the other way, or that leave the start and come back to it
/// without reaching the end, are not runs.
pub fn find_runs(track: &Track, start: LatLon, end: LatLon, radius_m: f64) -> Result<Vec<Run>> {
    #[derive(Clone, Copy, PartialEq)]
    enum Near {
        Start,
        End,
        Neither,
    }
    let near: Vec<Near> = track
        .fix
        .iter()
        .map(|f| {
            let (s, e) = (f.enu_from(start), f.enu_from(end));
            if s[0].hypot(s[1]) <= radius_m {
                Near::Start
            } else if e[0].hypot(e[1]) <= radius_m {
                Near::End
            } else {
                Near::Neither
            }
        })
        .collect();
    let mut visits: Vec<(Near, usize, usize)> = Vec::new();
    for (i, &n) in near.iter().enumerate() {
        if n == Near::Neither {
            continue;
        }
        match visits.last_mut() {
            Some((kind, _, last)) if *kind == n && *last + 1 == i => *last = i,
            _ => visits.push((n, i, i)),
        }
    }
    for (kind, name, point) in [(Near::Start, "start", start), (Near::End, "end", end)] {
        if !visits.iter().any(|v| v.0 == kind) {
            return Err(Error::Data(format!(
                "the track never comes within {radius_m} m of the {name} point {:.6},{:.6}{}",
                point.lat,
                point.lon,
                never_near_hint(track, point, radius_m)
            )));
        }
    }
    let mut runs = Vec::new();
    for w in visits.windows(2) {
        let ((a, a0, a1), (b, b0, b1)) = (w[0], w[1]);
        if a == Near::Start && b == Near::End {
            let (start_ns, start_miss_m) = closest_approach(track, a0, (a1 + 1).min(b0), start);
            let (end_ns, end_miss_m) =
                closest_approach(track, b0.saturating_sub(1).max(a1), b1, end);
            let (start_ns, end_ns) = snap_to_stops(track, start_ns, end_ns, track.fix_ns[b0]);
            let length_m = track.distance_at(end_ns) - track.distance_at(start_ns);
            runs.push(Run {
                number: runs.len() + 1,
                start_ns,
                end_ns,
                length_m,
                start_miss_m,
                end_miss_m,
            });
        }
    }
    Ok(runs)
}

/// A run's ends moved to the stops at the start and end points: the start to the moment the
/// vehicle leaves a standstill just before it (when the closest approach came less than
/// [`SNAP_TO_STOP_M`] before that), the end to the first standstill once inside the end
/// point's radius (`entered_end_ns`; when the closest approach comes less than
/// [`SNAP_TO_STOP_M`] after it). A vehicle that passes the points without stopping keeps its
/// closest approaches.
fn snap_to_stops(track: &Track, start_ns: u64, end_ns: u64, entered_end_ns: u64) -> (u64, u64) {
    let speeds = || track.speed_ns.iter().zip(&track.speed_mps);
    // The last standstill before the vehicle leaves, within the travel allowance.
    let leaves = speeds()
        .skip_while(|(&t, _)| t < start_ns)
        .take_while(|(&t, _)| {
            t < end_ns && track.distance_at(t) - track.distance_at(start_ns) < SNAP_TO_STOP_M
        })
        .filter(|(_, &v)| v < STANDSTILL_MPS)
        .map(|(&t, _)| t)
        .last();
    let start = leaves.unwrap_or(start_ns);
    let stops = speeds()
        .skip_while(|(&t, _)| t < entered_end_ns.max(start))
        .take_while(|(&t, _)| t <= end_ns)
        .find(|(_, &v)| v < STANDSTILL_MPS)
        .map(|(&t, _)| t)
        .filter(|&t| track.distance_at(end_ns) - track.distance_at(t) < SNAP_TO_STOP_M);
    (start, stops.unwrap_or(end_ns))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn distance_integrates_a_linear_speed_exactly() {
        let s = 1_000_000_000;
        let track = Track::new(
            vec![0],
            vec![LatLon {
                lat: 48.0,
                lon: 11.0,
            }],
            vec![0, s, 2 * s],
            vec![0.0, 2.0, 2.0],
        )
        .unwrap();
        assert!((track.distance_at(s / 2) - 0.25).abs() < 1e-12);
        assert!((track.distance_at(s) - 1.0).abs() < 1e-12);
        assert!((track.distance_at(2 * s) - 3.0).abs() < 1e-12);
        assert_eq!(track.distance_at(5 * s), 3.0);
    }

    #[test]
    fn a_run_ends_at_the_stop_not_a_little_way_into_the_walk_back() {
        // Walking east at 1 m/s from a stop at 0 m to a stop at 20 m (seconds 0-2 and 22-24
        // standing), then back west; the fixes put the closest approaches to the start and
        // end points a second before leaving and a second after turning back.
        let s = 1_000_000_000u64;
        let origin = LatLon {
            lat: 48.0,
            lon: 11.0,
        };
        let east = |m: f64| LatLon {
            lat: 48.0,
            lon: 11.0 + m / (111_320.0 * 48f64.to_radians().cos()),
        };
        let speed = |t: u64| match t {
            0..=2 | 22..=24 => 0.0,
            _ => 1.0,
        };
        let where_at = |t: u64| match t {
            0..=2 => 0.0,
            3..=21 => (t - 2) as f64,
            22..=24 => 20.0,
            _ => 20.0 - (t - 24) as f64,
        };
        let times: Vec<u64> = (0..=30).map(|t| t * s).collect();
        // Noise: the fix at 1 s sits on the start point, the one at 25 s on the end point.
        let fixes: Vec<LatLon> = (0..=30u64)
            .map(|t| match t {
                1 => origin,
                25 => east(20.0),
                0 | 2 => east(0.3),
                22..=24 => east(19.7),
                _ => east(where_at(t)),
            })
            .collect();
        let track = Track::new(
            times.clone(),
            fixes,
            times.clone(),
            (0..=30).map(speed).collect(),
        )
        .unwrap();
        let runs = find_runs(&track, origin, east(20.0), 5.0).unwrap();
        assert_eq!(runs.len(), 1);
        // It leaves the start after its last standstill (2 s) and arrives at the end at its
        // first (22 s): the fixes' closest approaches (1 s, 25 s) are the noise around them.
        assert_eq!((runs[0].start_ns, runs[0].end_ns), (2 * s, 22 * s));
        // The speeds integrate to 0.5 + 18 + 0.5 m between the stops.
        assert!((runs[0].length_m - 19.0).abs() < 0.01, "{:?}", runs[0]);
        assert!(track.stands_at(23 * s) && !track.stands_at(10 * s));
    }

    #[test]
    fn a_track_without_speed_is_refused() {
        let fix = vec![LatLon {
            lat: 48.0,
            lon: 11.0,
        }];
        let err = Track::new(vec![0], fix.clone(), vec![], vec![])
            .unwrap_err()
            .to_string();
        assert!(err.contains("GNSS speed missing"), "{err}");
        let err = Track::new(vec![], vec![], vec![0, 1], vec![1.0, 1.0])
            .unwrap_err()
            .to_string();
        assert!(err.contains("no GNSS fixes"), "{err}");
    }

    #[test]
    fn parses_lat_lon() {
        assert_eq!(
            LatLon::parse("48.1, 11.2"),
            Some(LatLon {
                lat: 48.1,
                lon: 11.2
            })
        );
        assert_eq!(LatLon::parse("91,0"), None);
        assert_eq!(LatLon::parse("48.1"), None);
    }
}
