//! `track --foxglove`: the tracker's topics served while it runs (CONTRACT §9), with the
//! messages `track.mcap` gets (`/msas/localization`, `/msas/track`) and the recording's own
//! `/gnss/fix` beside them, so that Foxglove's Map shows the estimate against the receiver
//! (the fixes withheld from the filter too). Paced to the recording's time times a rate, so
//! that a viewer watches the drive as it was; at rate 0 as fast as the tracker goes.

use std::sync::Arc;
use std::time::{Duration, Instant};

use msas_live::LiveView;
use msas_mcap::messages::LocationFix;
use msas_mcap::{schemas, topics};

use super::output::row_messages;
use super::track::{Row, Watch};

/// Serves the tracker's rows and the recording's fixes to a live view.
#[derive(Debug)]
pub struct LiveTrack {
    view: Arc<LiveView>,
    rate: f64,
    /// The wall clock and the recording's time of the first message, ns.
    start: Option<(Instant, u64)>,
}

impl LiveTrack {
    /// Serves on `view` at `rate` times the recording's pace (0: no pacing).
    pub fn new(view: Arc<LiveView>, rate: f64) -> Self {
        LiveTrack {
            view,
            rate,
            start: None,
        }
    }

    /// Waits until the recording's time `t_ns` is due on the wall clock.
    fn pace(&mut self, t_ns: u64) {
        if self.rate <= 0.0 {
            return;
        }
        let (wall, t0_ns) = *self.start.get_or_insert((Instant::now(), t_ns));
        // A rate so slow that the time is not representable waits as long as it can.
        let after =
            Duration::try_from_secs_f64(t_ns.saturating_sub(t0_ns) as f64 / 1e9 / self.rate)
                .unwrap_or(Duration::MAX);
        let now = Instant::now();
        match wall.checked_add(after) {
            Some(due) if due > now => std::thread::sleep(due - now),
            Some(_) => {}
            None => std::thread::sleep(Duration::from_secs(3600)),
        }
    }
}

impl Watch for LiveTrack {
    fn fix(&mut self, log_time_ns: u64, fix: &LocationFix) {
        self.pace(log_time_ns);
        self.view
            .publish(topics::GNSS_FIX, schemas::LOCATION_FIX, log_time_ns, fix);
    }

    fn row(&mut self, row: &Row) {
        let (t_ns, location, estimate) = row_messages(row);
        self.pace(t_ns);
        let [(localization, fix_schema), (track, estimate_schema)] = topics::TRACKER;
        self.view.publish(localization, fix_schema, t_ns, &location);
        self.view.publish(track, estimate_schema, t_ns, &estimate);
    }
}
