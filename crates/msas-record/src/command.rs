//! Commands to the array controller over its serial port (thesis Figure 2.6): the CAN test
//! message that switches an element's LED on or off, and configuration instructions. Both
//! are SLCAN frames with the origin bit set (from the controller), one data byte.

use std::io::{Read, Write};
use std::time::{Duration, Instant};

use msas_wire::can::{can_id, controller_msg};
use msas_wire::encode::frame_line;
use msas_wire::slcan;

/// The SLCAN line (with its CR) of the CAN test message: LED of `element` on or off.
///
/// ```
/// assert_eq!(msas_record::command::led_line(6, true), "t426101\r");
/// ```
pub fn led_line(element: u8, on: bool) -> String {
    frame_line(
        can_id(true, controller_msg::CAN_TEST, element),
        &[u8::from(on)],
    ) + "\r"
}

/// The SLCAN line (with its CR) of a configuration instruction to `element`.
///
/// ```
/// assert_eq!(msas_record::command::configure_line(3, 0x2A), "t46312A\r");
/// ```
pub fn configure_line(element: u8, instruction: u8) -> String {
    frame_line(
        can_id(true, controller_msg::CONFIGURATION, element),
        &[instruction],
    ) + "\r"
}

/// Writes `line` to the port and waits up to `wait` for the controller to echo the same
/// frame (same identifier and data; an SLCAN timestamp may follow). Returns whether it did.
/// Everything else arriving meanwhile (the array's own traffic) is skipped.
pub fn send_and_confirm<P: Read + Write + ?Sized>(
    port: &mut P,
    line: &str,
    wait: Duration,
) -> std::io::Result<bool> {
    port.write_all(line.as_bytes())?;
    port.flush()?;
    let sent = slcan::parse(line.trim_end().as_bytes())
        .map_err(|r| std::io::Error::other(format!("not a frame: {r:?}")))?;
    let started = Instant::now();
    let mut pending = Vec::new();
    let mut buf = [0u8; 4096];
    while started.elapsed() < wait {
        let n = match port.read(&mut buf) {
            Ok(0) => break,
            Ok(n) => n,
            Err(e) if nothing_yet(&e) => continue,
            Err(e) => return Err(e),
        };
        pending.extend_from_slice(&buf[..n]);
        while let Some(end) = pending.iter().position(|&b| b == b'\r' || b == b'\n') {
            let got: Vec<u8> = pending.drain(..=end).collect();
            if let Ok(frame) = slcan::parse(&got[..got.len() - 1]) {
                if frame.id == sent.id && frame.payload() == sent.payload() && !frame.remote {
                    return Ok(true);
                }
            }
        }
        if pending.len() > 4096 {
            pending.clear();
        }
    }
    Ok(false)
}

/// Whether a read from a port failed only because nothing came in time (the port's timeout,
/// a signal): try again, the port is still there.
pub(crate) fn nothing_yet(e: &std::io::Error) -> bool {
    matches!(
        e.kind(),
        std::io::ErrorKind::TimedOut
            | std::io::ErrorKind::Interrupted
            | std::io::ErrorKind::WouldBlock
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A port that answers with some traffic, then (maybe) the echo.
    struct Loopback {
        incoming: std::io::Cursor<Vec<u8>>,
        written: Vec<u8>,
        echo: bool,
    }

    impl Read for Loopback {
        fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
            let n = self.incoming.read(buf)?;
            if n == 0 {
                return Err(std::io::ErrorKind::TimedOut.into());
            }
            Ok(n)
        }
    }

    impl Write for Loopback {
        fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
            self.written.extend_from_slice(buf);
            if self.echo {
                let mut traffic = b"t06180001020304050607\r$GPTXT,x*00\r\n".to_vec();
                // Echoed with an SLCAN timestamp.
                traffic.extend_from_slice(&buf[..buf.len() - 1]);
                traffic.extend_from_slice(b"1A2B\r");
                self.incoming = std::io::Cursor::new(traffic);
            }
            Ok(buf.len())
        }
        fn flush(&mut self) -> std::io::Result<()> {
            Ok(())
        }
    }

    #[test]
    fn frames_carry_the_controller_origin_bit_and_the_echo_is_recognised() {
        // Origin 1, msg 1 (CAN test), element 6: 0b1_00001_00110 = 0x426.
        assert_eq!(led_line(6, false), "t426100\r");
        // Origin 1, msg 3 (configuration), element 11: 0b1_00011_01011 = 0x46B.
        assert_eq!(configure_line(11, 0xFF), "t46B1FF\r");
        let mut port = Loopback {
            incoming: std::io::Cursor::new(Vec::new()),
            written: Vec::new(),
            echo: true,
        };
        let line = configure_line(11, 7);
        assert!(send_and_confirm(&mut port, &line, Duration::from_millis(200)).unwrap());
        assert_eq!(port.written, line.as_bytes());
        let mut silent = Loopback {
            incoming: std::io::Cursor::new(b"t06180001020304050607\r".to_vec()),
            written: Vec::new(),
            echo: false,
        };
        assert!(!send_and_confirm(&mut silent, &line, Duration::from_millis(100)).unwrap());
    }
}
