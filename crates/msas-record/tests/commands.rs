//! `msas-record blink` and `configure` against a controller played on a pseudo-terminal: the
//! exact SLCAN line goes out, and the echo is recognised (or its absence reported).
#![allow(clippy::unwrap_used)]

use std::fs::File;
use std::io::{Read, Write};
use std::process::Command;
use std::time::{Duration, Instant};

mod common;

/// Runs `msas-record` with `args` on a fresh pty; the controller side reads what it writes
/// and, when `echo`, sends each line back with an SLCAN timestamp. Returns (exit code,
/// stderr, bytes written by the recorder).
fn talk(args: &[&str], echo: bool) -> (Option<i32>, String, Vec<u8>) {
    let (master, slave_fd, slave) = common::serial_pty();
    let mut child = Command::new(env!("CARGO_BIN_EXE_msas-record"))
        .args(args)
        .arg("--port")
        .arg(&slave)
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let mut master = File::from(master);
    let mut got = Vec::new();
    let deadline = Instant::now() + Duration::from_secs(20);
    let mut buf = [0u8; 256];
    while child.try_wait().unwrap().is_none() && Instant::now() < deadline {
        match master.read(&mut buf) {
            Ok(n) if n > 0 => {
                got.extend_from_slice(&buf[..n]);
                if echo && got.ends_with(b"\r") {
                    // Some of the array's traffic first, then the echo.
                    let line = got.split(|&b| b == b'\r').rev().nth(1).unwrap().to_vec();
                    master.write_all(b"t06180001020304050607\r").unwrap();
                    master.write_all(&line).unwrap();
                    master.write_all(b"2F3A\r").unwrap();
                }
            }
            _ => std::thread::sleep(Duration::from_millis(5)),
        }
    }
    let out = child.wait_with_output().unwrap();
    drop(slave_fd);
    (
        out.status.code(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
        got,
    )
}

#[test]
fn blink_switches_the_led_on_then_off_and_sees_the_echo() {
    let (code, stderr, sent) = talk(&["blink", "--element", "6", "--seconds", "0.2"], true);
    assert_eq!(code, Some(0), "{stderr}");
    // Origin 1, msg 1 (CAN test), element 6, one byte: on, then off.
    assert_eq!(sent, b"t426101\rt426100\r");
    assert_eq!(
        stderr.matches("echoed by the controller").count(),
        2,
        "{stderr}"
    );
}

#[test]
fn configure_without_an_echo_is_reported_and_fails_only_when_required() {
    let (code, stderr, sent) = talk(
        &[
            "configure",
            "--element",
            "11",
            "--instruction",
            "0x2A",
            "--ack-timeout-ms",
            "300",
        ],
        false,
    );
    assert_eq!(code, Some(0), "{stderr}");
    assert_eq!(sent, b"t46B12A\r");
    assert!(stderr.contains("no echo within 300 ms"), "{stderr}");
    let (code, stderr, _) = talk(
        &[
            "configure",
            "--element",
            "11",
            "--instruction",
            "42",
            "--ack-timeout-ms",
            "300",
            "--require-ack",
        ],
        false,
    );
    assert_eq!(code, Some(1), "{stderr}");
    assert_eq!(stderr.trim_end().lines().count(), 1, "{stderr}");
    assert!(stderr.contains("did not echo it within 300 ms"), "{stderr}");
}
