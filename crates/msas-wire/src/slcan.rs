//! SLCAN (Lawicel) frame lines: `tiiildd…[ssss]`, `Tiiiiiiiildd…[ssss]`, `riiil[ssss]`,
//! `Riiiiiiiil[ssss]`, hex in either case (CONTRACT §1).

use crate::reject::Reject;

/// One CAN frame as read from an SLCAN line.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SlcanFrame {
    /// Identifier, 11 bits (or 29 bits when `extended`).
    pub id: u32,
    /// `T` or `R`: a 29-bit identifier.
    pub extended: bool,
    /// `r` or `R`: a remote frame without data.
    pub remote: bool,
    /// Data length code, 0..=8.
    pub dlc: u8,
    /// Payload; bytes past `dlc` are zero.
    pub data: [u8; 8],
    /// The optional SLCAN timestamp, milliseconds (wraps at 60 000); not used for timing.
    pub slcan_time_ms: Option<u16>,
}

impl SlcanFrame {
    /// The payload bytes (none for a remote frame).
    pub fn payload(&self) -> &[u8] {
        if self.remote {
            return &[];
        }
        &self.data[..usize::from(self.dlc)]
    }

    /// The payload as lower-case hex.
    pub fn data_hex(&self) -> String {
        let mut s = String::with_capacity(16);
        for b in self.payload() {
            s.push(char::from(HEX_DIGITS[usize::from(b >> 4)]));
            s.push(char::from(HEX_DIGITS[usize::from(b & 15)]));
        }
        s
    }
}

const HEX_DIGITS: &[u8; 16] = b"0123456789abcdef";

/// Hex digit values by byte; `INVALID` for anything else.
const HEX_VALUE: [u8; 256] = {
    let mut table = [INVALID; 256];
    let mut i = 0;
    while i < 10 {
        table[b'0' as usize + i] = i as u8;
        i += 1;
    }
    let mut i = 0;
    while i < 6 {
        table[b'a' as usize + i] = 10 + i as u8;
        table[b'A' as usize + i] = 10 + i as u8;
        i += 1;
    }
    table
};
const INVALID: u8 = 0xFF;

/// The value of hex digits, or `None` when one of them is not a hex digit.
#[inline]
fn hex_number(digits: &[u8]) -> Option<u32> {
    let mut invalid = 0u8;
    let value = digits.iter().fold(0u32, |acc, &b| {
        let v = HEX_VALUE[usize::from(b)];
        invalid |= v;
        (acc << 4) | u32::from(v & 0x0F)
    });
    (invalid & 0xF0 == 0).then_some(value)
}

fn bad_char(body: &[u8]) -> Option<Reject> {
    let bad = *body
        .iter()
        .find(|b| HEX_VALUE[usize::from(**b)] == INVALID)?;
    Some(if bad.is_ascii_graphic() || bad == b' ' {
        Reject::BadHex
    } else {
        Reject::NotAscii
    })
}

/// Whether a line starts like an SLCAN frame.
pub fn is_slcan(line: &[u8]) -> bool {
    matches!(line.first(), Some(b't' | b'T' | b'r' | b'R'))
}

/// Parses one SLCAN frame line (without its line end).
///
/// ```
/// use msas_wire::slcan::parse;
/// let f = parse(b"t06180011223344556677").unwrap();
/// assert_eq!((f.id, f.dlc), (0x061, 8));
/// assert_eq!(f.payload(), &[0x00, 0x11, 0x22, 0x33, 0x44, 0x55, 0x66, 0x77]);
/// assert_eq!(f.slcan_time_ms, None);
/// ```
pub fn parse(line: &[u8]) -> Result<SlcanFrame, Reject> {
    let (extended, remote) = match line.first() {
        Some(b't') => (false, false),
        Some(b'T') => (true, false),
        Some(b'r') => (false, true),
        Some(b'R') => (true, true),
        _ => return Err(Reject::UnknownStart),
    };
    let body = &line[1..];
    // A line with a character that is no hex digit is reported as such, whatever else is
    // wrong with it.
    parse_body(body, extended, remote).map_err(|structural| bad_char(body).unwrap_or(structural))
}

fn parse_body(body: &[u8], extended: bool, remote: bool) -> Result<SlcanFrame, Reject> {
    let id_digits = if extended { 8 } else { 3 };
    if body.len() < id_digits + 1 {
        return Err(Reject::DlcMismatch);
    }
    let id = hex_number(&body[..id_digits]).ok_or(Reject::BadHex)?;
    let id_limit = if extended { 0x1FFF_FFFF } else { 0x7FF };
    if id > id_limit {
        return Err(Reject::BadId);
    }
    let dlc = match body[id_digits] {
        d @ b'0'..=b'8' => d - b'0',
        _ => return Err(Reject::BadDlc),
    };
    let rest = &body[id_digits + 1..];
    let data_digits = if remote { 0 } else { 2 * usize::from(dlc) };
    let slcan_time_ms = match rest.len().checked_sub(data_digits) {
        Some(0) => None,
        Some(4) => {
            let t = hex_number(&rest[data_digits..]).ok_or(Reject::BadHex)?;
            // Four hex digits fit 16 bits.
            Some(t as u16)
        }
        _ => return Err(Reject::DlcMismatch),
    };
    let mut data = [0u8; 8];
    let mut invalid = 0u8;
    for (byte, pair) in data.iter_mut().zip(rest[..data_digits].chunks_exact(2)) {
        let (h, l) = (
            HEX_VALUE[usize::from(pair[0])],
            HEX_VALUE[usize::from(pair[1])],
        );
        invalid |= h | l;
        *byte = (h << 4) | (l & 0x0F);
    }
    if invalid & 0xF0 != 0 {
        return Err(Reject::BadHex);
    }
    Ok(SlcanFrame {
        id,
        extended,
        remote,
        dlc,
        data,
        slcan_time_ms,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// (id, extended, remote, payload, SLCAN timestamp).
    type Expect<'a> = Result<(u32, bool, bool, &'a [u8], Option<u16>), Reject>;

    #[track_caller]
    fn check(line: &str, expect: Expect<'_>) {
        let got = parse(line.as_bytes()).map(|f| {
            (
                f.id,
                f.extended,
                f.remote,
                f.payload().to_vec(),
                f.slcan_time_ms,
            )
        });
        let expect = expect.map(|(id, e, r, d, t)| (id, e, r, d.to_vec(), t));
        assert_eq!(got, expect, "{line}");
    }

    #[test]
    fn standard_extended_and_remote_frames() {
        check("t0210", Ok((0x021, false, false, &[], None)));
        check("t7FF2ABcd", Ok((0x7FF, false, false, &[0xab, 0xcd], None)));
        check(
            "t0612abcdEA60",
            Ok((0x061, false, false, &[0xab, 0xcd], Some(0xEA60))),
        );
        check(
            "T1FFFFFFF1ff",
            Ok((0x1FFF_FFFF, true, false, &[0xff], None)),
        );
        check("r0213", Ok((0x021, false, true, &[], None)));
        check("R000000018", Ok((1, true, true, &[], None)));
        check("R0000000181234", Ok((1, true, true, &[], Some(0x1234))));
    }

    #[test]
    fn a_bad_digit_is_bad_hex_in_every_position_of_identifier_and_timestamp() {
        for line in ["tg618001122", "t0g18001122", "t06g8001122"] {
            check(line, Err(Reject::BadHex));
        }
        for line in ["Tg00000618001122", "T0000g0618001122", "T0000006g8001122"] {
            check(line, Err(Reject::BadHex));
        }
        for line in [
            "t0612abcdgA60",
            "t0612abcdEgA0",
            "t0612abcdEAg0",
            "t0612abcdEA6g",
        ] {
            check(line, Err(Reject::BadHex));
        }
        check("r021g", Err(Reject::BadHex));
    }

    #[test]
    fn malformed_lines_say_why() {
        check("t06g8001122334455667788", Err(Reject::BadHex));
        check("t061 800", Err(Reject::BadHex));
        check("t0619001122334455667788", Err(Reject::BadDlc));
        check("t800100", Err(Reject::BadId));
        check("T200000000", Err(Reject::BadId));
        check("t0618001122", Err(Reject::DlcMismatch));
        check("t061800112233445566778", Err(Reject::DlcMismatch));
        check("t06180011223344556677889", Err(Reject::DlcMismatch));
        check("t06", Err(Reject::DlcMismatch));
        check("t061\u{1}", Err(Reject::NotAscii));
        check("x0210", Err(Reject::UnknownStart));
    }
}
