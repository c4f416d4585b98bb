//! Writing the controller's byte stream: SLCAN frames in bus order, NMEA sentences after the
//! PPS, RST handling, and the faults a field capture suffers, all recorded in the truth.

use std::collections::BTreeMap;
use std::io::{self, Write};

use msas_wire::can::{can_id, msg};
use msas_wire::encode::{frame_line, kmx_mag_payload, pni_payloads, xsens_payloads};
use rand::RngExt as _;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

/// One element's readings at one SYNC pulse.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ElementReading {
    /// Element number.
    pub element: u8,
    /// PNI counts.
    pub pni: Option<[i32; 3]>,
    /// KMX62 magnetometer counts.
    pub kmx: Option<[i16; 3]>,
    /// Xsens acceleration, m/s².
    pub xsens_accel: Option<[f32; 3]>,
}

/// Ways a line gets damaged on the serial link.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Corruption {
    /// A character of a frame replaced by a non-hex one.
    Hex,
    /// A frame cut short.
    Truncate,
    /// The line end after a frame lost, merging it with the next line.
    Merge,
    /// Binary bytes (a UBX packet) inserted as a line of their own before a line.
    Garbage,
    /// An NMEA sentence's checksum damaged.
    Checksum,
    /// A frame run on past 128 bytes.
    Overlong,
}

impl Corruption {
    /// Every kind.
    pub const ALL: [Corruption; 6] = [
        Corruption::Hex,
        Corruption::Truncate,
        Corruption::Merge,
        Corruption::Garbage,
        Corruption::Checksum,
        Corruption::Overlong,
    ];

    /// Parses a kind's name.
    pub fn parse(name: &str) -> Option<Self> {
        Corruption::ALL.into_iter().find(|k| k.name() == name)
    }

    /// The kind's name.
    pub fn name(self) -> &'static str {
        match self {
            Corruption::Hex => "hex",
            Corruption::Truncate => "truncate",
            Corruption::Merge => "merge",
            Corruption::Garbage => "garbage",
            Corruption::Checksum => "checksum",
            Corruption::Overlong => "overlong",
        }
    }

    /// The recorder's rejection reason for the damaged line.
    pub fn reject_reason(self) -> &'static str {
        match self {
            Corruption::Hex | Corruption::Merge => "bad_hex",
            Corruption::Truncate => "dlc_mismatch",
            Corruption::Garbage => "not_ascii",
            Corruption::Checksum => "nmea_checksum",
            Corruption::Overlong => "too_long",
        }
    }
}

/// The faults to inject.
#[derive(Debug, Clone, PartialEq)]
pub struct Faults {
    /// Probability that a CAN frame is lost on the bus.
    pub drop_rate: f64,
    /// How many RST pulses go missing (at random seconds).
    pub missed_rst: usize,
    /// Probability that a line is damaged on the serial link.
    pub corrupt_rate: f64,
    /// The kinds of damage to choose from.
    pub corrupt_kinds: Vec<Corruption>,
    /// GNSS outages: (start second, length in seconds).
    pub gnss_outages: Vec<(u64, u64)>,
}

impl Default for Faults {
    fn default() -> Self {
        Faults {
            drop_rate: 0.0,
            missed_rst: 0,
            corrupt_rate: 0.0,
            corrupt_kinds: Corruption::ALL.to_vec(),
            gnss_outages: Vec::new(),
        }
    }
}

impl Faults {
    /// Parses `drop=R,missed-rst=N,corrupt=R,kinds=hex+merge,gnss-outage=START+LEN` (any
    /// subset, outages repeatable).
    pub fn parse(spec: &str) -> Result<Self, String> {
        let mut faults = Faults::default();
        for part in spec.split(',').map(str::trim).filter(|p| !p.is_empty()) {
            let (key, value) = part
                .split_once('=')
                .ok_or_else(|| format!("fault {part:?} is not key=value"))?;
            let number = |v: &str| {
                v.parse::<f64>()
                    .ok()
                    .filter(|r| (0.0..=1.0).contains(r))
                    .ok_or_else(|| format!("{key} takes a rate from 0 to 1, not {v:?}"))
            };
            match key {
                "drop" => faults.drop_rate = number(value)?,
                "corrupt" => faults.corrupt_rate = number(value)?,
                "missed-rst" => {
                    faults.missed_rst = value
                        .parse()
                        .map_err(|_| format!("missed-rst takes a count, not {value:?}"))?
                }
                "kinds" => {
                    faults.corrupt_kinds = value
                        .split('+')
                        .map(|k| {
                            Corruption::parse(k).ok_or_else(|| {
                                format!(
                                    "unknown corruption kind {k:?} (hex, truncate, merge, garbage, checksum, overlong)"
                                )
                            })
                        })
                        .collect::<Result<_, _>>()?
                }
                "gnss-outage" => {
                    let (start, len) = value
                        .split_once('+')
                        .and_then(|(s, l)| Some((s.parse().ok()?, l.parse().ok()?)))
                        .ok_or_else(|| {
                            format!("gnss-outage takes START+LENGTH in seconds, not {value:?}")
                        })?;
                    faults.gnss_outages.push((start, len));
                }
                other => {
                    return Err(format!(
                        "unknown fault {other:?} (drop, missed-rst, corrupt, kinds, gnss-outage)"
                    ))
                }
            }
        }
        Ok(faults)
    }
}

/// A frame lost on the bus or to a damaged line.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
pub struct LostFrame {
    /// Sample index (0 at the first sample of the capture).
    pub index: u64,
    /// Element.
    pub element: u8,
    /// Message id.
    pub msg: u8,
}

/// A damaged line.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct DamagedLine {
    /// Line number in the capture, from 1.
    pub line: u64,
    /// Kind of damage.
    pub kind: Corruption,
}

/// What the faults did.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct FaultTruth {
    /// Frames dropped on the bus.
    pub dropped_frames: Vec<LostFrame>,
    /// Frames lost to damaged lines.
    pub corrupted_frames: Vec<LostFrame>,
    /// NMEA sentences lost to damaged lines.
    pub corrupted_sentences: u64,
    /// Every damaged line.
    pub damaged_lines: Vec<DamagedLine>,
    /// Seconds (from the start) whose RST pulse was missed.
    pub missed_rst_s: Vec<u64>,
    /// GNSS outages: [start second, length].
    pub gnss_outages_s: Vec<[u64; 2]>,
    /// Lines the recorder must reject, by its reason name.
    pub expected_rejects: BTreeMap<String, u64>,
}

/// Writes the capture.
#[derive(Debug)]
pub struct CaptureWriter<W: Write> {
    out: W,
    faults: Faults,
    sync_hz: u64,
    index: u64,
    counter: u64,
    line: u64,
    nmea_after: u64,
    merging: bool,
    /// What the faults did so far.
    pub truth: FaultTruth,
}

/// Lines the writer emits for one sample.
enum Line {
    Frame(LostFrame, String),
    Nmea(String),
}

impl<W: Write> CaptureWriter<W> {
    /// A writer at sample 0; `missed_rst_s` are the seconds whose RST is missed.
    pub fn new(out: W, faults: Faults, sync_hz: u32, missed_rst_s: Vec<u64>) -> Self {
        let truth = FaultTruth {
            missed_rst_s,
            gnss_outages_s: faults.gnss_outages.iter().map(|&(s, l)| [s, l]).collect(),
            ..FaultTruth::default()
        };
        CaptureWriter {
            out,
            faults,
            sync_hz: u64::from(sync_hz),
            index: 0,
            counter: 0,
            line: 0,
            nmea_after: 40,
            merging: false,
            truth,
        }
    }

    /// Whether GNSS sends in this second.
    pub fn gnss_available(&self, second: u64) -> bool {
        !self
            .faults
            .gnss_outages
            .iter()
            .any(|&(s, l)| (s..s + l).contains(&second))
    }

    /// Writes one SYNC's frames, and the NMEA of the second when it is due (`nmea` is asked
    /// for the sentences of a second).
    pub fn write_sample(
        &mut self,
        readings: &[ElementReading],
        rng: &mut ChaCha8Rng,
        nmea: &mut dyn FnMut(u64, &mut ChaCha8Rng) -> Vec<String>,
    ) -> io::Result<()> {
        let second = self.index / self.sync_hz;
        let sub = self.index % self.sync_hz;
        if sub == 0 {
            if self.index > 0 && !self.truth.missed_rst_s.contains(&second) {
                self.counter = 0;
            }
            // The receiver's sentences arrive 100 to 300 ms after the PPS.
            self.nmea_after = rng.random_range(20..60);
        }
        let counter = self.counter as u16;
        let mut lines = Vec::with_capacity(40);
        // Bus order is identifier order: all KMX frames, then PNI halves, then the Xsens.
        for m in [
            msg::KMX_MAG,
            msg::PNI_XY,
            msg::PNI_Z,
            msg::XSENS_ACC_A,
            msg::XSENS_ACC_B,
        ] {
            for r in readings {
                let payload = match m {
                    msg::KMX_MAG => r.kmx.map(|raw| kmx_mag_payload(counter, raw)),
                    msg::PNI_XY => r.pni.map(|raw| pni_payloads(counter, raw)[0]),
                    msg::PNI_Z => r.pni.map(|raw| pni_payloads(counter, raw)[1]),
                    msg::XSENS_ACC_A => r.xsens_accel.map(|v| xsens_payloads(counter, v)[0]),
                    _ => r.xsens_accel.map(|v| xsens_payloads(counter, v)[1]),
                };
                if let Some(p) = payload {
                    let lost = LostFrame {
                        index: self.index,
                        element: r.element,
                        msg: m,
                    };
                    lines.push(Line::Frame(
                        lost,
                        frame_line(can_id(false, m, r.element), &p),
                    ));
                }
            }
        }
        if sub == self.nmea_after && self.gnss_available(second) {
            lines.extend(nmea(second, rng).into_iter().map(Line::Nmea));
        }
        for line in lines {
            self.emit(line, rng)?;
        }
        self.index += 1;
        self.counter += 1;
        Ok(())
    }

    fn reject(&mut self, reason: &str) {
        *self
            .truth
            .expected_rejects
            .entry(reason.to_owned())
            .or_insert(0) += 1;
    }

    fn damage(&mut self, kind: Corruption) {
        self.truth.damaged_lines.push(DamagedLine {
            line: self.line,
            kind,
        });
    }

    fn emit(&mut self, line: Line, rng: &mut ChaCha8Rng) -> io::Result<()> {
        let (text, frame, end): (String, Option<LostFrame>, &[u8]) = match line {
            Line::Frame(f, t) => {
                if self.faults.drop_rate > 0.0 && rng.random_bool(self.faults.drop_rate) {
                    self.truth.dropped_frames.push(f);
                    return Ok(());
                }
                (t, Some(f), b"\r")
            }
            Line::Nmea(t) => (t, None, b"\r\n"),
        };
        self.line += 1;
        if self.merging {
            // The previous line lost its line end: this one is part of it.
            self.merging = false;
            self.line -= 1;
            match frame {
                Some(f) => self.truth.corrupted_frames.push(f),
                None => self.truth.corrupted_sentences += 1,
            }
            self.out.write_all(text.as_bytes())?;
            return self.out.write_all(end);
        }
        let applicable: Vec<Corruption> = self
            .faults
            .corrupt_kinds
            .iter()
            .copied()
            .filter(|k| match k {
                Corruption::Checksum => frame.is_none(),
                Corruption::Garbage => true,
                _ => frame.is_some(),
            })
            .collect();
        let damaged = self.faults.corrupt_rate > 0.0
            && !applicable.is_empty()
            && rng.random_bool(self.faults.corrupt_rate);
        if !damaged {
            self.out.write_all(text.as_bytes())?;
            return self.out.write_all(end);
        }
        let kind = applicable[rng.random_range(0..applicable.len())];
        self.damage(kind);
        self.reject(kind.reject_reason());
        let lose = |truth: &mut FaultTruth| match frame {
            Some(f) => truth.corrupted_frames.push(f),
            None => truth.corrupted_sentences += 1,
        };
        match kind {
            Corruption::Hex => {
                let mut bytes = text.into_bytes();
                let at = rng.random_range(5..bytes.len());
                bytes[at] = b"GZ!x"[rng.random_range(0..4)];
                self.out.write_all(&bytes)?;
                lose(&mut self.truth);
            }
            Corruption::Truncate => {
                let keep = rng.random_range(1..text.len() - 1);
                self.out.write_all(&text.as_bytes()[..keep])?;
                lose(&mut self.truth);
            }
            Corruption::Merge => {
                self.out.write_all(text.as_bytes())?;
                lose(&mut self.truth);
                self.merging = true;
                return Ok(());
            }
            Corruption::Garbage => {
                // A UBX NAV packet's worth of binary, with no line-end bytes in it.
                let garbage: Vec<u8> = (0..rng.random_range(8..60))
                    .map(|_| rng.random_range(0x80..=0xFF_u8))
                    .collect();
                self.out.write_all(&[0xB5, 0x62])?;
                self.out.write_all(&garbage)?;
                self.out.write_all(b"\n")?;
                self.line += 1;
                self.out.write_all(text.as_bytes())?;
            }
            Corruption::Checksum => {
                let mut bytes = text.into_bytes();
                if let Some(last) = bytes.last_mut() {
                    *last = if *last == b'0' { b'1' } else { b'0' };
                }
                self.out.write_all(&bytes)?;
                lose(&mut self.truth);
            }
            Corruption::Overlong => {
                self.out.write_all(text.as_bytes())?;
                self.out.write_all(&[b'0'; 130])?;
                lose(&mut self.truth);
            }
        }
        self.out.write_all(end)
    }

    /// Samples written.
    pub fn samples(&self) -> u64 {
        self.index
    }

    /// Ends the capture; returns the sink and what the faults did.
    pub fn finish(mut self) -> io::Result<(W, FaultTruth)> {
        if self.merging {
            self.out.write_all(b"\r")?;
        }
        self.out.flush()?;
        self.truth.dropped_frames.sort_unstable();
        self.truth.corrupted_frames.sort_unstable();
        Ok((self.out, self.truth))
    }
}
