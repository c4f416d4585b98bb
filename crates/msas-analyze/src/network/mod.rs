//! A track network (CONTRACT §8, [`msas_track::network`]) and what the commands do on it:
//! the map matching of GNSS fixes onto it ([`placement`]), the magnetic map of a network
//! built from survey recordings ([`map`]), a train tracked on it from a recording
//! ([`track`], an adapter over [`msas_track::tracker`]), networks from OpenStreetMap
//! ([`osm`]) and the result files ([`output`]).

#[cfg(feature = "cli")]
pub mod live;
pub mod map;
pub mod osm;
pub mod output;
pub mod place;
pub mod placement;
pub mod track;

pub use msas_track::field;
pub use msas_track::network::*;

/// The summary table of a map.
pub fn map_table(file: &map::MapFile) -> String {
    let mut out = String::from("track     length_m  runs  covered\n");
    for t in &file.tracks {
        out += &format!(
            "{:<8} {:>9.1} {:>5} {:>7.1} %\n",
            t.id,
            t.length_m,
            t.runs,
            100.0 * t.covered
        );
    }
    out
}

/// The summary table of a tracking.
pub fn track_table(s: &output::TrackSummary) -> String {
    let mut out = format!(
        "rows {}  span {:.1} s  track named {:.1} %  global searches {}\n",
        s.rows,
        s.span_s,
        100.0 * s.named_share,
        s.searches
    );
    let share = &s.status_share;
    out += &format!(
        "status: tracking {:.1} %  standstill {:.1} %  searching {:.1} %  lost {:.1} %\n",
        100.0 * share.tracking,
        100.0 * share.standstill,
        100.0 * share.searching,
        100.0 * share.lost
    );
    match (s.first_lock_s, s.first_lock_m) {
        (Some(t), Some(m)) => out += &format!("first lock after {t:.1} s and {m:.0} m\n"),
        _ => out += "no lock: the filter never held a place\n",
    }
    let line = |label: &str, a: &output::Against| {
        format!(
            "{label} ({} fixes): RMSE {:.2} m  p95 {:.2} m  max {:.2} m  track agrees {:.1} %\n",
            a.fixes,
            a.rmse_m,
            a.p95_m,
            a.max_m,
            100.0 * a.track_agreement
        )
    };
    if let Some(a) = &s.against_gnss {
        out += &line("against withheld GNSS, whole run", a);
    }
    if let Some(a) = &s.against_gnss_after_lock {
        out += &line("against withheld GNSS, after the lock", a);
    }
    for w in &s.warnings {
        out += &format!("warning: {w}\n");
    }
    out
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
}
