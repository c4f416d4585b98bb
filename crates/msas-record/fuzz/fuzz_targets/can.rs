//! The SLCAN parser and the CAN decoder on arbitrary input: the first byte chooses whether
//! the rest is a text line or a frame built directly (identifier, length, data).
#![no_main]

use libfuzzer_sys::fuzz_target;
use msas_wire::can::decode;
use msas_wire::slcan::{parse, SlcanFrame};

fuzz_target!(|data: &[u8]| {
    let Some((&mode, rest)) = data.split_first() else {
        return;
    };
    if mode & 1 == 0 {
        if let Ok(frame) = parse(rest) {
            assert!(frame.dlc <= 8);
            let _ = decode(&frame);
        }
    } else if rest.len() >= 3 {
        let mut bytes = [0u8; 8];
        let n = (rest.len() - 3).min(8);
        bytes[..n].copy_from_slice(&rest[3..3 + n]);
        let frame = SlcanFrame {
            id: u32::from(u16::from_be_bytes([rest[0], rest[1]]) & 0x7FF),
            extended: rest[2] & 1 != 0,
            remote: rest[2] & 2 != 0,
            dlc: (rest[2] >> 4).min(8),
            data: bytes,
            slcan_time_ms: None,
        };
        let _ = decode(&frame);
    }
});
