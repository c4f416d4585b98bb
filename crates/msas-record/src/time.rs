//! The time model of CONTRACT §3: epochs from RST to RST counted from the sample counters,
//! anchored to UTC by the NMEA time, robust to missing NMEA, missed RST pulses, dropped frames,
//! counter jumps and the 16-bit counter wrapping.

const NANOS_PER_SEC: i64 = 1_000_000_000;
const HALF_DAY_NS: i64 = 12 * 3600 * NANOS_PER_SEC;

/// A counter this many samples below the epoch's highest is a late frame of the same epoch,
/// not the first frame after an RST.
pub const LATE_FRAME_TOLERANCE: u16 = 5;

/// The longest an epoch runs without an RST before it is closed anyway, seconds of counter:
/// the converter holds an epoch in memory until it closes, so a dead RST line would otherwise
/// hold the whole recording (about 1 GB an hour at the array's rate) and, live, keep it from
/// the file. The counter goes on climbing, so the epoch's samples keep their times.
pub const MAX_EPOCH_S: u64 = 10;

/// The most frames an epoch holds before it is closed anyway: a counter that never climbs
/// (stuck) would otherwise hold every frame. A whole 1 s epoch of the 11-element array is about
/// 4 600 frames.
pub const MAX_EPOCH_FRAMES: u64 = 200_000;

/// An epoch that ended (the next RST arrived, or the capture ended).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ClosedEpoch {
    /// Its start, whole seconds after the start of the first epoch.
    pub rel_sec: u64,
    /// How many seconds it lasted (1, or more when RST pulses were missed).
    pub seconds: u64,
    /// The highest extended counter seen in it.
    pub max_counter: u64,
    /// Closed without an RST, after [`MAX_EPOCH_S`] or [`MAX_EPOCH_FRAMES`]: the next epoch
    /// goes on from where it stopped (one more RST missed than its seconds say).
    pub cut: bool,
}

/// What an NMEA time said about the epoch line.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Anchor {
    /// The first UTC anchor of the capture.
    First,
    /// Agrees with the counted epochs.
    Agrees,
    /// Disagrees by this many seconds (positive: GNSS is later); GNSS is followed from now on.
    Corrected(i64),
}

/// Counts epochs and keeps the UTC offset of the epoch line.
#[derive(Debug, Clone)]
pub struct EpochTracker {
    sync_hz: u64,
    rel_sec: u64,
    wraps: u64,
    max_raw: Option<u16>,
    max_ext: u64,
    offset_s: Option<i64>,
    last_date_days: Option<i64>,
    last_utc_ns: Option<i64>,
    /// Counts of the current epoch's start above the raw counter (after a cut epoch).
    base: u64,
    /// Frames in the current epoch.
    frames: u64,
}

impl EpochTracker {
    /// A tracker for a SYNC rate, with the UTC second of relative second 0 if known.
    pub fn new(sync_hz: u32, offset_s: Option<i64>) -> Self {
        EpochTracker {
            sync_hz: u64::from(sync_hz.max(1)),
            rel_sec: 0,
            wraps: 0,
            max_raw: None,
            max_ext: 0,
            offset_s,
            last_date_days: None,
            last_utc_ns: None,
            base: 0,
            frames: 0,
        }
    }

    /// Start of the current epoch, seconds after the start of the first.
    pub fn rel_sec(&self) -> u64 {
        self.rel_sec
    }

    /// UTC second of relative second 0, once anchored.
    pub fn offset_s(&self) -> Option<i64> {
        self.offset_s
    }

    /// The highest extended counter of the current epoch (0 before its first frame).
    pub fn newest_counter(&self) -> u64 {
        self.max_ext
    }

    /// Feeds one frame's 16-bit counter; returns its extended counter within the current epoch
    /// and, when the frame began a new epoch, the epoch that ended: at an RST (the counter
    /// fell), or cut after [`MAX_EPOCH_S`] or [`MAX_EPOCH_FRAMES`] without one.
    pub fn on_counter(&mut self, raw: u16) -> (u64, Option<ClosedEpoch>) {
        self.frames += 1;
        let (ext, closed) = self.on_counter_uncut(raw);
        if closed.is_some() {
            self.frames = 1;
            return (ext, closed);
        }
        let limit = MAX_EPOCH_S * self.sync_hz;
        if self.max_ext >= limit || self.frames > MAX_EPOCH_FRAMES {
            // Whole seconds only, so that every sample keeps its time.
            let seconds = (self.max_ext / self.sync_hz).max(1);
            let cut = ClosedEpoch {
                rel_sec: self.rel_sec,
                seconds,
                max_counter: self.max_ext,
                cut: true,
            };
            let counts = seconds * self.sync_hz;
            self.rel_sec += seconds;
            self.base += counts;
            self.max_ext = self.max_ext.saturating_sub(counts);
            self.frames = 1;
            return (ext.saturating_sub(counts), Some(cut));
        }
        (ext, None)
    }

    fn on_counter_uncut(&mut self, raw: u16) -> (u64, Option<ClosedEpoch>) {
        let Some(max) = self.max_raw else {
            self.max_raw = Some(raw);
            self.max_ext = self.extend(raw);
            return (self.max_ext, None);
        };
        if raw >= max {
            self.max_raw = Some(raw);
            self.max_ext = self.extend(raw);
            return (self.max_ext, None);
        }
        let window = self.sync_hz.min(u64::from(u16::MAX / 2)) as u16;
        if max >= u16::MAX - window && raw < window {
            // The 16-bit counter wrapped: RST pulses have been missing for 327 s.
            self.wraps += 1;
            self.max_raw = Some(raw);
            self.max_ext = self.extend(raw);
            return (self.max_ext, None);
        }
        if raw + LATE_FRAME_TOLERANCE >= max {
            return (self.extend(raw), None);
        }
        let closed = self.close();
        self.max_raw = Some(raw);
        self.max_ext = u64::from(raw);
        (self.max_ext, Some(closed))
    }

    /// The counter within the current epoch; a late frame of a cut epoch before it counts
    /// from its start.
    fn extend(&self, raw: u16) -> u64 {
        (self.wraps * 65_536 + u64::from(raw)).saturating_sub(self.base)
    }

    /// Ends the current epoch (at an RST or at the end of the capture).
    pub fn close(&mut self) -> ClosedEpoch {
        let closed = ClosedEpoch {
            rel_sec: self.rel_sec,
            seconds: self.max_ext / self.sync_hz + 1,
            max_counter: self.max_ext,
            cut: false,
        };
        self.rel_sec += closed.seconds;
        self.wraps = 0;
        self.base = 0;
        self.frames = 0;
        self.max_raw = None;
        self.max_ext = 0;
        closed
    }

    /// Turns an NMEA time (and date, when the sentence has one) into UTC nanoseconds.
    ///
    /// A sentence with only a time of day takes the date of the last dated sentence, rolled over
    /// at midnight; without any date yet there is no UTC.
    pub fn utc_of(&mut self, date_days: Option<i64>, time_of_day_ns: Option<i64>) -> Option<i64> {
        if date_days.is_some() {
            self.last_date_days = date_days;
        }
        let tod = time_of_day_ns?;
        let mut days = self.last_date_days?;
        let mut utc = crate::gnss::utc_ns(days, tod);
        if date_days.is_none() {
            if let Some(last) = self.last_utc_ns {
                if utc + HALF_DAY_NS < last {
                    days += 1;
                    utc = crate::gnss::utc_ns(days, tod);
                    self.last_date_days = Some(days);
                }
            }
        }
        self.last_utc_ns = Some(utc);
        Some(utc)
    }

    /// Anchors the epoch line to a sentence stamped `utc_ns` that arrived now: the epoch began
    /// at S − floor(c / SYNC rate), with c the newest counter.
    pub fn anchor(&mut self, utc_ns: i64) -> Anchor {
        let stamped_s = utc_ns.div_euclid(NANOS_PER_SEC);
        let elapsed_s = (self.max_ext / self.sync_hz) as i64;
        let implied = stamped_s - elapsed_s - self.rel_sec as i64;
        match self.offset_s {
            None => {
                self.offset_s = Some(implied);
                Anchor::First
            }
            Some(o) if o == implied => Anchor::Agrees,
            Some(o) => {
                self.offset_s = Some(implied);
                Anchor::Corrected(implied - o)
            }
        }
    }

    /// Start of the current epoch in ns on the recording's time base: UTC when anchored,
    /// else seconds since the first epoch.
    pub fn epoch_start_ns(&self) -> u64 {
        let rel = self.rel_sec as i64;
        let seconds = self.offset_s.map_or(rel, |o| o + rel);
        (seconds.max(0) as u64) * NANOS_PER_SEC as u64
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counters_resetting_at_rst_make_one_second_epochs() {
        let mut t = EpochTracker::new(200, None);
        for c in 0..200 {
            assert_eq!(t.on_counter(c), (u64::from(c), None));
        }
        let (ext, closed) = t.on_counter(0);
        assert_eq!(ext, 0);
        assert_eq!(
            closed,
            Some(ClosedEpoch {
                rel_sec: 0,
                seconds: 1,
                max_counter: 199,
                cut: false,
            })
        );
        assert_eq!(t.rel_sec(), 1);
    }

    #[test]
    fn a_missed_rst_makes_a_two_second_epoch() {
        let mut t = EpochTracker::new(200, None);
        for c in 0..400 {
            t.on_counter(c);
        }
        let (_, closed) = t.on_counter(0);
        assert_eq!(closed.unwrap().seconds, 2);
        assert_eq!(t.rel_sec(), 2);
    }

    #[test]
    fn a_dead_rst_line_cuts_epochs_of_ten_seconds_and_keeps_every_sample_time() {
        let hz = 200u64;
        let mut t = EpochTracker::new(200, None);
        let mut cuts = Vec::new();
        // 20 minutes of a counter that never falls (it wraps every 327.68 s).
        for k in 0..(20 * 60 * hz) {
            let (ext, closed) = t.on_counter((k % 65_536) as u16);
            if let Some(c) = closed {
                assert!(c.cut, "no RST came");
                assert_eq!(c.seconds, MAX_EPOCH_S);
                cuts.push(c);
            }
            // The sample's time, epoch start plus counter, is k / 200 s all along.
            assert_eq!(t.rel_sec() * hz + ext, k, "sample {k}");
        }
        // Cut at 10 s, 20 s, … 1 190 s; the epoch from 1 190 s is still open.
        assert_eq!(cuts.len() as u64, 20 * 60 / MAX_EPOCH_S - 1);
        // An RST at last: the epoch in progress closes normally.
        let (ext, closed) = t.on_counter(0);
        assert_eq!(ext, 0);
        assert!(!closed.unwrap().cut);
    }

    #[test]
    fn a_stuck_counter_cuts_its_epoch_after_max_frames() {
        let mut t = EpochTracker::new(200, None);
        let mut cut = 0;
        for _ in 0..(3 * MAX_EPOCH_FRAMES) {
            if t.on_counter(7).1.is_some() {
                cut += 1;
            }
        }
        assert_eq!(cut, 2);
    }

    #[test]
    fn late_frames_stay_in_their_epoch_and_wraps_extend_the_counter() {
        let mut t = EpochTracker::new(200, None);
        t.on_counter(100);
        assert_eq!(t.on_counter(97), (97, None));
        // A capture that begins with the counter high (the RST line long dead): the epoch is
        // cut at once at its whole seconds, and the wrap goes on counting.
        let mut t = EpochTracker::new(200, None);
        let (ext, cut) = t.on_counter(65_535);
        assert!(cut.is_some_and(|c| c.cut && c.seconds == 327));
        assert_eq!(t.rel_sec() * 200 + ext, 65_535);
        let (ext, _) = t.on_counter(0);
        assert_eq!(t.rel_sec() * 200 + ext, 65_536);
        let (ext, _) = t.on_counter(1);
        assert_eq!(t.rel_sec() * 200 + ext, 65_537);
    }

    #[test]
    fn anchors_follow_s_minus_floor_c_over_200() {
        let mut t = EpochTracker::new(200, None);
        // Capture starts mid-epoch at counter 150; the sentence of second 1000 arrives at 230
        // (RST missed), so the epoch began at 999.
        t.on_counter(150);
        t.on_counter(230);
        assert_eq!(t.anchor(1000 * NANOS_PER_SEC), Anchor::First);
        assert_eq!(t.epoch_start_ns(), 999 * NANOS_PER_SEC as u64);
        t.on_counter(0);
        assert_eq!(t.epoch_start_ns(), 1001 * NANOS_PER_SEC as u64);
        t.on_counter(3);
        assert_eq!(t.anchor(1001 * NANOS_PER_SEC), Anchor::Agrees);
        assert_eq!(t.anchor(1004 * NANOS_PER_SEC), Anchor::Corrected(3));
        assert_eq!(t.epoch_start_ns(), 1004 * NANOS_PER_SEC as u64);
    }

    #[test]
    fn time_only_sentences_take_the_last_date_and_roll_over_at_midnight() {
        let mut t = EpochTracker::new(200, None);
        assert_eq!(t.utc_of(None, Some(5)), None);
        let day = 18_000;
        let late = 86_399 * NANOS_PER_SEC;
        assert_eq!(
            t.utc_of(Some(day), Some(late)),
            Some(crate::gnss::utc_ns(day, late))
        );
        assert_eq!(
            t.utc_of(None, Some(0)),
            Some(crate::gnss::utc_ns(day + 1, 0))
        );
        assert_eq!(
            t.utc_of(None, Some(NANOS_PER_SEC)),
            Some(crate::gnss::utc_ns(day + 1, NANOS_PER_SEC))
        );
    }
}
