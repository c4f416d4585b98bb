//! One line of the capture, classified: a sensor frame, a frame kept raw, an NMEA sentence, or a
//! rejected line. Both passes of the conversion use this, so they see the same stream.

use crate::gnss::{self, GnssInfo};
use crate::line::Line;
use msas_wire::can::{self, NotSensor, SensorFrame};
use msas_wire::reject::Reject;
use msas_wire::slcan::{self, SlcanFrame};

/// What one line is.
#[derive(Debug, Clone, PartialEq)]
pub enum Classified<'a> {
    /// An MSAS sensor-element frame, with the frame it came from.
    Sensor(SensorFrame, SlcanFrame),
    /// A valid SLCAN frame that is not sensor data.
    Raw(SlcanFrame, NotSensor),
    /// An NMEA sentence with a valid checksum.
    Nmea(&'a str, GnssInfo),
    /// A line that was not used.
    Rejected(Reject),
}

/// Classifies one line.
pub fn classify<'a>(line: Line<'a>) -> Classified<'a> {
    let text = match line {
        Line::TooLong => return Classified::Rejected(Reject::TooLong),
        Line::Text(text) => text,
    };
    match text.first() {
        Some(b'$') => match msas_wire::nmea::check_sentence(text) {
            Ok(sentence) => Classified::Nmea(sentence, gnss::interpret(sentence)),
            Err(reject) => Classified::Rejected(reject),
        },
        _ if slcan::is_slcan(text) => match slcan::parse(text) {
            Ok(frame) => match can::decode(&frame) {
                Ok(sensor) => Classified::Sensor(sensor, frame),
                Err(why) => Classified::Raw(frame, why),
            },
            Err(reject) => Classified::Rejected(reject),
        },
        _ if text.iter().any(|b| !(b.is_ascii_graphic() || *b == b' ')) => {
            Classified::Rejected(Reject::NotAscii)
        }
        _ => Classified::Rejected(Reject::UnknownStart),
    }
}
