//! Samples lost per sensor: what a dropped frame costs, whether the rest of its sample came
//! (an incomplete PNI or Xsens sample) or not (a KMX sample has one frame), and what a
//! skipped counter costs every sensor of its element.
//!
//! An element is taken to send a sensor from the first frame of that sensor on; from then on
//! every SYNC period in which the element sent anything, or which its counter skipped, owes
//! one sample of that sensor.

use std::collections::BTreeMap;
use std::sync::OnceLock;

use msas_mcap::topics::SensorKind;

const KINDS: [SensorKind; 4] = SensorKind::ALL;

fn bit(kind: SensorKind) -> u8 {
    match kind {
        SensorKind::Pni => 1,
        SensorKind::Kmx => 2,
        SensorKind::KmxAcc => 4,
        SensorKind::Imu => 8,
    }
}

/// Counts lost samples epoch by epoch.
#[derive(Debug, Default, Clone)]
pub struct LossTracker {
    /// Per element: the sensors it has been seen to send.
    sends: [u8; 32],
    /// Lost samples per (element, sensor), cumulative.
    lost: [[u64; 4]; 32],
    /// This epoch: per element and sample slot, which sensors' samples were written; the
    /// slots of an element that sent anything, in the order first seen.
    written: Vec<(u8, u64, u8)>,
    /// Per element, the index in `written` of its last slot (frames of a slot come together).
    last: [Option<usize>; 32],
    /// Whether a count or the set of sensors changed since [`LossTracker::by_sensor`] last ran.
    changed: bool,
}

/// `e01/pni` … `e31/imu`, made once.
fn sensor_name(element: usize, kind: usize) -> &'static str {
    static NAMES: OnceLock<Vec<String>> = OnceLock::new();
    let names = NAMES.get_or_init(|| {
        (0..32)
            .flat_map(|e| KINDS.iter().map(move |k| format!("e{e:02}/{}", k.suffix())))
            .collect()
    });
    &names[element * KINDS.len() + kind]
}

impl LossTracker {
    /// A frame of `kind` arrived from `element` for sample slot `at`; `complete` tells
    /// whether the sample was written.
    pub fn sample(&mut self, element: u8, at: u64, kind: SensorKind, complete: bool) {
        let e = usize::from(element & 31);
        if self.sends[e] & bit(kind) == 0 {
            self.sends[e] |= bit(kind);
            self.changed = true;
        }
        // Slots of an element come in order: a new one is appended, an earlier one (a frame
        // out of order) looked up.
        let found = match self.last[e] {
            Some(i) if self.written[i].1 == at => Some(i),
            Some(i) if self.written[i].1 > at => {
                (self.written.iter()).rposition(|w| usize::from(w.0) == e && w.1 == at)
            }
            _ => None,
        };
        let index = found.unwrap_or_else(|| {
            self.written.push((e as u8, at, 0));
            self.written.len() - 1
        });
        self.last[e] = Some(index);
        if complete {
            self.written[index].2 |= bit(kind);
        }
    }

    /// `missing` counters of `element` were skipped: every sensor it sends lost as many.
    pub fn skipped(&mut self, element: u8, missing: u64) {
        let e = usize::from(element & 31);
        for (i, kind) in KINDS.iter().enumerate() {
            if self.sends[e] & bit(*kind) != 0 && missing > 0 {
                self.lost[e][i] += missing;
                self.changed = true;
            }
        }
    }

    /// The epoch is written: every sample slot in which an element sent something but not a
    /// whole sample of one of its sensors costs that sensor one sample.
    pub fn end_epoch(&mut self) {
        for &(element, _, mask) in &self.written {
            let e = usize::from(element);
            for (i, kind) in KINDS.iter().enumerate() {
                let b = bit(*kind);
                if self.sends[e] & b != 0 && mask & b == 0 {
                    self.lost[e][i] += 1;
                    self.changed = true;
                }
            }
        }
        self.written.clear();
        self.last = [None; 32];
    }

    /// Whether the counts changed since the last [`LossTracker::by_sensor`]; clears it.
    pub fn take_changed(&mut self) -> bool {
        std::mem::take(&mut self.changed)
    }

    /// All samples lost so far.
    pub fn total(&self) -> u64 {
        self.lost.iter().flatten().sum()
    }

    /// Samples lost so far by sensor, `e01/pni`, for every sensor seen.
    pub fn by_sensor(&self) -> BTreeMap<String, u64> {
        let mut out = BTreeMap::new();
        for (e, lost) in self.lost.iter().enumerate() {
            for (i, kind) in KINDS.iter().enumerate() {
                if self.sends[e] & bit(*kind) != 0 {
                    out.insert(sensor_name(e, i).to_owned(), lost[i]);
                }
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_lost_frame_costs_its_sensor_one_sample_and_a_skipped_counter_costs_every_sensor() {
        let mut t = LossTracker::default();
        // Element 1 sends PNI and KMX; in slot 0 both come, in slot 1 the KMX frame is lost,
        // in slot 2 the PNI's Z half is lost.
        t.sample(1, 0, SensorKind::Pni, true);
        t.sample(1, 0, SensorKind::Kmx, true);
        t.sample(1, 1, SensorKind::Pni, true);
        t.sample(1, 2, SensorKind::Pni, false);
        t.sample(1, 2, SensorKind::Kmx, true);
        t.end_epoch();
        t.skipped(1, 3);
        let by = t.by_sensor();
        assert_eq!(by["e01/kmx"], 1 + 3);
        assert_eq!(by["e01/pni"], 1 + 3);
        assert_eq!(by.len(), 2, "no sensor that was never seen");
        assert_eq!(t.total(), 8);
    }
}
