//! Why an input line was rejected.

/// The reason a line of the capture was not used (CONTRACT §1).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Reject {
    /// Longer than [`crate::MAX_LINE_BYTES`] before its line end.
    TooLong,
    /// Holds bytes that are not printable ASCII (binary UBX packets, line noise).
    NotAscii,
    /// Starts with neither an SLCAN frame letter (`t`, `T`, `r`, `R`) nor `$`.
    UnknownStart,
    /// An SLCAN field holds a character that is not a hex digit.
    BadHex,
    /// The DLC digit is not 0 to 8.
    BadDlc,
    /// The identifier does not fit 11 (or 29) bits.
    BadId,
    /// The number of data digits disagrees with the DLC (truncated or merged lines).
    DlcMismatch,
    /// An NMEA sentence whose checksum is wrong.
    NmeaChecksum,
    /// An NMEA sentence without a well-formed `*hh` checksum.
    NmeaMalformed,
}

impl Reject {
    /// Every reason, in report order.
    pub const ALL: [Reject; 9] = [
        Reject::TooLong,
        Reject::NotAscii,
        Reject::UnknownStart,
        Reject::BadHex,
        Reject::BadDlc,
        Reject::BadId,
        Reject::DlcMismatch,
        Reject::NmeaChecksum,
        Reject::NmeaMalformed,
    ];

    /// A stable snake_case name, used in the summary table and the `msas.recording` metadata.
    pub fn name(self) -> &'static str {
        match self {
            Reject::TooLong => "too_long",
            Reject::NotAscii => "not_ascii",
            Reject::UnknownStart => "unknown_start",
            Reject::BadHex => "bad_hex",
            Reject::BadDlc => "bad_dlc",
            Reject::BadId => "bad_id",
            Reject::DlcMismatch => "dlc_mismatch",
            Reject::NmeaChecksum => "nmea_checksum",
            Reject::NmeaMalformed => "nmea_malformed",
        }
    }

    /// Index into a per-reason counter array.
    pub fn index(self) -> usize {
        self as usize
    }
}
