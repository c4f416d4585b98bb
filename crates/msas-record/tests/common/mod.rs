//! Shared helpers of the recorder's integration tests: convert bytes, read everything back,
//! and check samples against the test pattern's truth.
#![allow(dead_code, clippy::unwrap_used)]

use std::collections::BTreeMap;
use std::fs::File;
use std::io::Write;
use std::os::fd::OwnedFd;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use msas_mcap::messages::{Imu, MagneticField};
use msas_mcap::Recording;
use msas_record::{convert_file, ConvertFileOptions, Report};
use msas_wire::can::msg;
use msas_wire::testing::{self, Pattern};

pub struct Converted {
    pub dir: tempfile::TempDir,
    pub path: PathBuf,
    pub report: Report,
}

pub fn convert_bytes(bytes: &[u8]) -> Converted {
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("capture.txt");
    std::fs::write(&input, bytes).unwrap();
    let path = dir.path().join("out.mcap");
    let report = convert_file(&input, &path, &ConvertFileOptions::default(), &mut |_| {}).unwrap();
    Converted { dir, path, report }
}

pub fn read_all<T: serde::de::DeserializeOwned>(
    path: &std::path::Path,
    topic: &str,
) -> Vec<(u64, T)> {
    let recording = Recording::open(path).unwrap();
    recording
        .messages::<T>(&[topic])
        .unwrap()
        .map(|m| {
            let m = m.unwrap();
            (m.log_time_ns, m.message)
        })
        .collect()
}

/// The index of a sample from its log time: exact on the 5 ms grid, or the test fails.
pub fn index_of(log_time_ns: u64, start_ns: u64) -> u64 {
    let offset = log_time_ns
        .checked_sub(start_ns)
        .unwrap_or_else(|| panic!("{log_time_ns} before the start {start_ns}"));
    assert_eq!(offset % 5_000_000, 0, "{log_time_ns} is off the 5 ms grid");
    offset / 5_000_000
}

/// Checks every PNI and KMX sample of every element: on the grid at its true time, with the
/// value the pattern sent at that time. Returns the sample indices found per topic.
pub fn check_samples(
    path: &std::path::Path,
    p: &Pattern,
    start_ns: u64,
) -> BTreeMap<String, Vec<u64>> {
    let mut found = BTreeMap::new();
    for &element in &p.elements {
        for (suffix, message, scale) in [
            ("pni", msg::PNI_XY, 1.0 / 38.0),
            ("kmx", msg::KMX_MAG, 1200.0 / 32768.0),
        ] {
            let topic = format!("/msas/e{element:02}/{suffix}");
            let mut indices = Vec::new();
            for (t, m) in read_all::<MagneticField>(path, &topic) {
                let index = index_of(t, start_ns);
                assert_eq!(m.timestamp.as_ns(), t, "timestamp field equals log time");
                let mut want = testing::value(element, message, index);
                if suffix == "kmx" {
                    want = want.map(|v| i32::from(v as i16));
                }
                assert_eq!(m.raw, want, "{topic} at index {index}");
                assert_eq!(m.element, element);
                for (got, raw) in [m.x, m.y, m.z].into_iter().zip(want) {
                    assert_eq!(got, f64::from(raw) * scale, "{topic} at index {index}");
                }
                indices.push(index);
            }
            found.insert(topic, indices);
        }
    }
    if let Some(imu) = p.imu_element {
        let topic = format!("/msas/e{imu:02}/imu");
        let mut indices = Vec::new();
        for (t, m) in read_all::<Imu>(path, &topic) {
            let index = index_of(t, start_ns);
            let want = testing::xsens_value(index);
            assert_eq!(
                [m.accel.x, m.accel.y, m.accel.z],
                want.map(f64::from),
                "{topic} at index {index}"
            );
            assert!(m.gyro.is_none());
            indices.push(index);
        }
        found.insert(topic, indices);
    }
    found
}

pub fn all_indices(p: &Pattern) -> Vec<u64> {
    let hz = u64::from(p.sync_hz);
    (u64::from(p.first_counter)..p.seconds * hz).collect()
}

/// Everything of a recording but the publish times: (topic, log time, message JSON), sorted.
pub type Messages = Vec<(String, u64, String)>;

/// Every message of every topic of a recording.
pub fn messages(path: &std::path::Path) -> Messages {
    let recording = Recording::open(path).unwrap();
    let topics: Vec<String> = recording.topics().into_iter().map(|t| t.topic).collect();
    let refs: Vec<&str> = topics.iter().map(String::as_str).collect();
    let mut out: Messages = recording
        .messages::<serde_json::Value>(&refs)
        .unwrap()
        .map(|m| {
            let m = m.unwrap();
            (m.topic.to_string(), m.log_time_ns, m.message.to_string())
        })
        .collect();
    out.sort();
    out
}

/// A pseudo-terminal pair set up like a serial line: the slave raw, neither side inherited by
/// child processes (a recorder must see only the slave it opens itself, or closing the master
/// would not hang up the line), the master non-blocking. Returns (master, slave, slave path);
/// keep the slave open until the recorder has opened its path.
pub fn serial_pty() -> (std::os::fd::OwnedFd, std::os::fd::OwnedFd, PathBuf) {
    use nix::fcntl::{fcntl, FcntlArg, FdFlag, OFlag};
    use nix::sys::termios::{cfmakeraw, tcgetattr, tcsetattr, SetArg};
    use std::os::fd::AsRawFd;
    let pty = nix::pty::openpty(None, None).unwrap();
    for fd in [&pty.master, &pty.slave] {
        fcntl(fd, FcntlArg::F_SETFD(FdFlag::FD_CLOEXEC)).unwrap();
    }
    let mut termios = tcgetattr(&pty.slave).unwrap();
    cfmakeraw(&mut termios);
    tcsetattr(&pty.slave, SetArg::TCSANOW, &termios).unwrap();
    let flags = OFlag::from_bits_truncate(fcntl(&pty.master, FcntlArg::F_GETFL).unwrap());
    fcntl(&pty.master, FcntlArg::F_SETFL(flags | OFlag::O_NONBLOCK)).unwrap();
    let path = std::fs::read_link(format!("/proc/self/fd/{}", pty.slave.as_raw_fd())).unwrap();
    (pty.master, pty.slave, path)
}

/// The controller: writes `bytes` to the pty master at `seconds` of real time, then keeps the
/// master open until told to close it.
pub struct Controller {
    written: Arc<AtomicUsize>,
    close: Arc<AtomicBool>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl Controller {
    pub fn start(master: OwnedFd, bytes: Vec<u8>, seconds: f64) -> Self {
        let written = Arc::new(AtomicUsize::new(0));
        let close = Arc::new(AtomicBool::new(false));
        let thread = {
            let (written, close) = (written.clone(), close.clone());
            std::thread::spawn(move || {
                // The master is non-blocking: a recorder that stops reading never wedges
                // the test.
                let mut master = File::from(master);
                let started = Instant::now();
                let per_s = bytes.len() as f64 / seconds;
                let mut sent = 0;
                while sent < bytes.len() && !close.load(Ordering::Relaxed) {
                    let due =
                        ((started.elapsed().as_secs_f64() * per_s) as usize + 1).min(bytes.len());
                    while sent < due && !close.load(Ordering::Relaxed) {
                        match master.write(&bytes[sent..due]) {
                            Ok(n) => {
                                sent += n;
                                written.store(sent, Ordering::Relaxed);
                            }
                            Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => {
                                std::thread::sleep(Duration::from_millis(2));
                            }
                            Err(_) => return,
                        }
                    }
                    std::thread::sleep(Duration::from_millis(5));
                }
                while !close.load(Ordering::Relaxed) {
                    std::thread::sleep(Duration::from_millis(10));
                }
                // Dropping the master: the slave side sees the device vanish.
            })
        };
        Controller {
            written,
            close,
            thread: Some(thread),
        }
    }

    pub fn written(&self) -> usize {
        self.written.load(Ordering::Relaxed)
    }

    pub fn close(mut self) {
        self.close.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            t.join().unwrap();
        }
    }
}
