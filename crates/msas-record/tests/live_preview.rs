//! The live view is shown every sample a few SYNC periods after it and every GNSS fix when
//! its burst of sentences ends, ahead of the file, which still writes a whole epoch when it
//! closes: the view gets exactly what the file holds, and the file is the same as without a
//! view.
#![allow(clippy::unwrap_used)]

use std::cell::{Cell, RefCell};
use std::collections::BTreeMap;
use std::io::Cursor;
use std::rc::Rc;

use msas_mcap::schemas::SchemaDef;
use msas_mcap::{ChannelId, MessageSink};
use msas_record::classify::{classify, Classified};
use msas_record::convert::{ConvertOptions, Converter};
use msas_record::line::LineReader;
use msas_sim::capture::Faults;
use msas_sim::drive::DriveOptions;
use msas_sim::{simulate_to_dir, Scenario, SimOptions};

const PERIOD_NS: u64 = 5_000_000;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Way {
    /// `write`: the file and the view.
    Both,
    /// `write_unviewed`: the file only.
    File,
    /// `view`: the view only.
    View,
}

#[derive(Debug, Clone)]
struct Event {
    way: Way,
    topic: String,
    log_time_ns: u64,
    json: String,
    /// The newest sample time the converter had been given when the message went out.
    newest_ns: u64,
}

/// A sink that notes every message and which way it went.
#[derive(Debug)]
struct Spy {
    topics: Vec<String>,
    events: Rc<RefCell<Vec<Event>>>,
    newest_ns: Rc<Cell<u64>>,
}

impl Spy {
    fn note<T: serde::Serialize>(&self, way: Way, channel: ChannelId, log_time_ns: u64, m: &T) {
        self.events.borrow_mut().push(Event {
            way,
            topic: self.topics[usize::from(channel.index())].clone(),
            log_time_ns,
            json: serde_json::to_string(m).unwrap(),
            newest_ns: self.newest_ns.get(),
        });
    }
}

impl MessageSink for Spy {
    type Finished = ();
    fn channel(&mut self, topic: &str, _: SchemaDef) -> msas_mcap::Result<ChannelId> {
        let index = match self.topics.iter().position(|t| t == topic) {
            Some(i) => i,
            None => {
                self.topics.push(topic.to_owned());
                self.topics.len() - 1
            }
        };
        Ok(ChannelId::from_index(u16::try_from(index).unwrap()))
    }
    fn write<T: serde::Serialize>(
        &mut self,
        c: ChannelId,
        t: u64,
        _: u64,
        m: &T,
    ) -> msas_mcap::Result<()> {
        self.note(Way::Both, c, t, m);
        Ok(())
    }
    fn write_unviewed<T: serde::Serialize>(
        &mut self,
        c: ChannelId,
        t: u64,
        _: u64,
        m: &T,
    ) -> msas_mcap::Result<()> {
        self.note(Way::File, c, t, m);
        Ok(())
    }
    fn view<T: serde::Serialize>(&mut self, c: ChannelId, t: u64, _: u64, m: &T) {
        self.note(Way::View, c, t, m);
    }
    fn metadata(&mut self, _: &str, _: BTreeMap<String, String>) -> msas_mcap::Result<()> {
        Ok(())
    }
    fn flush_chunk(&mut self) -> msas_mcap::Result<()> {
        Ok(())
    }
    fn size_so_far(&mut self) -> msas_mcap::Result<u64> {
        Ok(0)
    }
    fn message_counts(&self) -> BTreeMap<String, u64> {
        BTreeMap::new()
    }
    fn time_span_ns(&self) -> Option<(u64, u64)> {
        None
    }
    fn finish(self) -> msas_mcap::Result<()> {
        Ok(())
    }
}

/// A short simulated drive with lost frames: its capture and the UTC second it starts at.
fn capture() -> (Vec<u8>, i64) {
    let dir = tempfile::tempdir().unwrap();
    let scenario = Scenario::Drive(DriveOptions {
        runs: 1,
        route_length_m: 60.0,
        ..DriveOptions::default()
    });
    let sim = SimOptions {
        faults: Faults {
            drop_rate: 1e-3,
            ..Faults::default()
        },
        ..SimOptions::default()
    };
    let (written, _) = simulate_to_dir(&scenario, &sim, dir.path()).unwrap();
    let bytes = std::fs::read(&written.capture).unwrap();
    let offset = msas_record::find_time_offset(Cursor::new(&bytes), 200, &mut |_, _| {})
        .unwrap()
        .unwrap();
    (bytes, offset)
}

/// Converts `bytes` into a [`Spy`], with or without the live view's preview.
fn convert(bytes: &[u8], offset_s: i64, preview: bool) -> Vec<Event> {
    let events = Rc::new(RefCell::new(Vec::new()));
    let newest_ns = Rc::new(Cell::new(0));
    let spy = Spy {
        topics: Vec::new(),
        events: events.clone(),
        newest_ns: newest_ns.clone(),
    };
    let mut converter = Converter::new(
        spy,
        ConvertOptions {
            array: Default::default(),
            source: "test".to_owned(),
            time_offset_s: Some(offset_s),
        },
    )
    .unwrap();
    converter.set_live_preview(preview);
    // The sample time of every frame, counted independently: a new epoch where the counter
    // falls back (the capture has no missed RST).
    let (mut epoch, mut last_counter) = (0u64, 0u16);
    let mut reader = LineReader::new(Cursor::new(bytes));
    while let Some(line) = reader.next_line().unwrap() {
        let classified = classify(line);
        if let Classified::Sensor(frame, _) = &classified {
            if frame.counter + 100 < last_counter {
                epoch += 1;
            }
            last_counter = frame.counter;
            let t =
                (offset_s as u64 + epoch) * 1_000_000_000 + u64::from(frame.counter) * PERIOD_NS;
            newest_ns.set(newest_ns.get().max(t));
        }
        converter.push(classified).unwrap();
    }
    converter.finish().unwrap();
    let events = events.borrow().clone();
    events
}

fn is_shown_ahead(topic: &str) -> bool {
    topic.starts_with("/msas/e") || topic.starts_with("/gnss/")
}

#[test]
fn the_view_gets_each_sample_within_a_few_periods_and_exactly_what_the_file_holds() {
    let (bytes, offset_s) = capture();
    let events = convert(&bytes, offset_s, true);

    let key = |e: &Event| (e.topic.clone(), e.log_time_ns, e.json.clone());
    let mut viewed: Vec<_> = events
        .iter()
        .filter(|e| e.way == Way::View)
        .map(key)
        .collect();
    let mut filed: Vec<_> = events
        .iter()
        .filter(|e| e.way == Way::File)
        .map(key)
        .collect();
    viewed.sort();
    filed.sort();
    assert!(filed.len() > 50_000, "{} messages", filed.len());
    assert_eq!(viewed, filed, "the view is shown what the file gets, once");
    for e in &events {
        // Samples and GNSS go ahead to the view; the epoch's logs and diagnostics both ways.
        assert_eq!(is_shown_ahead(&e.topic), e.way != Way::Both, "{}", e.topic);
    }

    for e in events.iter().filter(|e| e.way == Way::View) {
        let behind_ns = e.newest_ns.saturating_sub(e.log_time_ns);
        if e.topic.starts_with("/msas/e") {
            // Two periods after the sample, three or four where frames were lost.
            assert!(
                behind_ns <= 4 * PERIOD_NS,
                "{} at {}: {behind_ns} ns",
                e.topic,
                e.log_time_ns
            );
        } else if e.topic == "/gnss/fix" {
            // The fix's time is the PPS; its burst comes 0.1-0.3 s after it, and is shown
            // 0.1 s after its last sentence.
            assert!(
                behind_ns <= 450_000_000,
                "fix at {}: {behind_ns} ns",
                e.log_time_ns
            );
        }
    }
}

#[test]
fn the_file_is_the_same_with_a_live_view_as_without() {
    let (bytes, offset_s) = capture();
    let file = |events: Vec<Event>| -> Vec<(String, u64, String)> {
        events
            .into_iter()
            .filter(|e| e.way != Way::View)
            .map(|e| (e.topic, e.log_time_ns, e.json))
            .collect()
    };
    let with_view = file(convert(&bytes, offset_s, true));
    let without = convert(&bytes, offset_s, false);
    assert!(without.iter().all(|e| e.way == Way::Both));
    assert_eq!(
        with_view,
        file(without),
        "the same messages in the same order"
    );
}
