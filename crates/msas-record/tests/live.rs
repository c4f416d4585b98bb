//! Live recording through a pseudo-terminal pair: the test plays the controller on the
//! master side at the array's real rate (7 000 frames/s), `msas-record --port` records the
//! slave side. What it records must equal converting the same bytes offline; signals, a
//! vanishing device and SIGKILL must leave a file that holds every sample up to the loss
//! bound.
#![allow(clippy::unwrap_used)]

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use msas_mcap::Recording;
use msas_record::{convert_file, ConvertFileOptions};
use msas_wire::testing::{capture_bytes, Pattern};
use nix::sys::signal::{kill, Signal};
use nix::unistd::Pid;

mod common;
use common::{messages, Controller, Messages};

fn publish_times(path: &Path) -> Vec<u64> {
    let recording = Recording::open(path).unwrap();
    recording
        .messages::<serde_json::Value>(&["/msas/e01/pni"])
        .unwrap()
        .map(|m| m.unwrap().publish_time_ns)
        .collect()
}

fn offline(bytes: &[u8], dir: &Path) -> Messages {
    let capture = dir.join("offline.txt");
    std::fs::write(&capture, bytes).unwrap();
    let out = dir.join("offline.mcap");
    convert_file(&capture, &out, &ConvertFileOptions::default(), &mut |_| {}).unwrap();
    messages(&out)
}

struct Rig {
    dir: tempfile::TempDir,
    output: PathBuf,
    child: Child,
    controller: Controller,
    bytes: Vec<u8>,
}

fn start(seconds: u64, extra: &[&str]) -> Rig {
    let bytes = capture_bytes(&Pattern {
        seconds,
        ..Pattern::default()
    });
    start_with(bytes, seconds, extra)
}

/// The recorder on a fresh pty, with the controller playing `bytes` over `seconds`.
fn start_with(bytes: Vec<u8>, seconds: u64, extra: &[&str]) -> Rig {
    let (master, slave, slave_path) = common::serial_pty();
    let dir = tempfile::tempdir().unwrap();
    let output = dir.path().join("live.mcap");
    let child = Command::new(env!("CARGO_BIN_EXE_msas-record"))
        .arg("--port")
        .arg(&slave_path)
        .arg("-o")
        .arg(&output)
        .args(["--quiet", "--gnss-wait", "10"])
        .args(extra)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // Give the recorder time to open the port before the first byte.
    std::thread::sleep(Duration::from_millis(500));
    let controller = Controller::start(master, bytes.clone(), seconds as f64);
    drop(slave);
    Rig {
        dir,
        output,
        child,
        controller,
        bytes,
    }
}

impl Rig {
    /// Waits until the controller has written `n` bytes; the recorder must keep running.
    fn wait_written(&mut self, n: usize) {
        let deadline = Instant::now() + Duration::from_secs(120);
        while self.controller.written() < n {
            if let Some(status) = self.child.try_wait().unwrap() {
                let mut stderr = String::new();
                if let Some(mut e) = self.child.stderr.take() {
                    let _ = std::io::Read::read_to_string(&mut e, &mut stderr);
                }
                panic!("the recorder stopped early ({status}): {stderr}");
            }
            assert!(Instant::now() < deadline, "the controller could not write");
            std::thread::sleep(Duration::from_millis(20));
        }
    }
}

fn now_ns() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .unwrap()
        .as_nanos() as u64
}

fn finish(mut rig: Rig, signal: Signal) -> (i32, String, Rig) {
    kill(Pid::from_raw(rig.child.id() as i32), signal).unwrap();
    let output = std::mem::replace(&mut rig.child, Command::new("true").spawn().unwrap())
        .wait_with_output()
        .unwrap();
    let code = output.status.code().unwrap_or(-1);
    (
        code,
        String::from_utf8_lossy(&output.stderr).into_owned(),
        rig,
    )
}

#[test]
fn a_minute_at_full_rate_with_the_live_view_is_recorded_whole_and_equals_the_offline_conversion() {
    // The simulator's station stay with the whole array: 35 frames a SYNC, 7 000 frames/s.
    let sim_dir = tempfile::tempdir().unwrap();
    let scenario = msas_sim::Scenario::Station(msas_sim::station::StationOptions {
        duration_s: 62,
        trains: 1,
        ..Default::default()
    });
    let (written, truth) =
        msas_sim::simulate_to_dir(&scenario, &Default::default(), sim_dir.path()).unwrap();
    let bytes = std::fs::read(written.capture).unwrap();
    let frames = bytes.iter().filter(|&&b| b == b't').count() as f64 / 62.0;
    assert!(frames > 6_900.0, "{frames} frames/s");
    let started_ns = now_ns();
    // With the live view on (no viewer): what it is shown ahead must not change the file.
    let mut rig = start_with(bytes, 62, &["--foxglove", "127.0.0.1:0"]);
    rig.wait_written(rig.bytes.len());
    // Let the recorder drain the pty, then stop it as a user would.
    std::thread::sleep(Duration::from_secs(2));
    let (code, stderr, rig) = finish(rig, Signal::SIGINT);
    assert_eq!(code, 0, "{stderr}");
    let raw = std::fs::read(rig.output.with_extension("capture.txt")).unwrap();
    assert_eq!(raw, rig.bytes, "the raw capture holds every byte, in order");
    let live = messages(&rig.output);
    let want = offline(&rig.bytes, rig.dir.path());
    assert_eq!(live.len(), want.len());
    assert!(live == want, "the live file equals the offline conversion");
    let pni = live.iter().filter(|m| m.0 == "/msas/e01/pni").count() as u64;
    assert_eq!(pni, truth.samples, "every sample the simulator made");
    // Publish times are the host's receive times, in order, during the test.
    let publish = publish_times(&rig.output);
    let end_ns = now_ns();
    assert!(publish.iter().all(|&t| t >= started_ns && t <= end_ns));
    assert!(publish.windows(2).all(|w| w[0] <= w[1]));
    rig.controller.close();
}

#[test]
fn sigterm_and_a_vanishing_device_finish_the_file_with_the_right_exit_code() {
    // SIGTERM mid-recording: a finished file, exit 0, a prefix of the offline conversion.
    let mut rig = start(12, &[]);
    rig.wait_written(rig.bytes.len() / 2);
    std::thread::sleep(Duration::from_millis(300));
    let (code, stderr, rig) = finish(rig, Signal::SIGTERM);
    assert_eq!(code, 0, "{stderr}");
    let live = messages(&rig.output);
    let raw = std::fs::read(rig.output.with_extension("capture.txt")).unwrap();
    let want = offline(&raw, rig.dir.path());
    assert_eq!(live, want, "everything that arrived is in the file");
    assert!(live.len() > 1000);
    rig.controller.close();

    // The device vanishes (the master side closes): finished, exit 3, and a message.
    let mut rig = start(12, &[]);
    rig.wait_written(rig.bytes.len() / 2);
    let Rig {
        dir,
        output,
        child,
        controller,
        ..
    } = rig;
    controller.close();
    let result = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&result.stderr);
    assert_eq!(result.status.code(), Some(3), "{stderr}");
    assert!(stderr.contains("port failed"), "{stderr}");
    let live = messages(&output);
    let raw = std::fs::read(output.with_extension("capture.txt")).unwrap();
    assert_eq!(live, offline(&raw, dir.path()));
}

#[test]
fn a_nearly_full_disk_stops_the_recording_finished_with_exit_3() {
    // More free space asked for than any disk has: the recorder stops at its first check.
    let mut rig = start(12, &["--min-free-mib", "1000000000000"]);
    let deadline = Instant::now() + Duration::from_secs(30);
    let status = loop {
        if let Some(status) = rig.child.try_wait().unwrap() {
            break status;
        }
        assert!(Instant::now() < deadline, "the recorder did not stop");
        std::thread::sleep(Duration::from_millis(50));
    };
    let mut stderr = String::new();
    std::io::Read::read_to_string(&mut rig.child.stderr.take().unwrap(), &mut stderr).unwrap();
    assert_eq!(status.code(), Some(3), "{stderr}");
    assert!(stderr.contains("left on the disk"), "{stderr}");
    let raw = std::fs::read(rig.output.with_extension("capture.txt")).unwrap();
    assert_eq!(
        messages(&rig.output),
        offline_or_empty(&raw, rig.dir.path())
    );
    rig.controller.close();
}

/// The offline conversion, or nothing when the bytes hold no traffic yet.
fn offline_or_empty(bytes: &[u8], dir: &Path) -> Messages {
    let capture = dir.join("offline.txt");
    std::fs::write(&capture, bytes).unwrap();
    let out = dir.join("offline.mcap");
    match convert_file(&capture, &out, &ConvertFileOptions::default(), &mut |_| {}) {
        Ok(_) => messages(&out),
        Err(_) => Vec::new(),
    }
}

#[test]
fn after_sigkill_recover_gives_back_everything_but_the_last_second() {
    let mut rig = start(20, &[]);
    rig.wait_written(rig.bytes.len() * 3 / 4);
    std::thread::sleep(Duration::from_millis(500));
    let (code, _, rig) = finish(rig, Signal::SIGKILL);
    assert_eq!(code, -1, "killed");
    let partial = rig.output.with_extension("mcap.partial");
    assert!(partial.exists());
    let fixed = rig.dir.path().join("fixed.mcap");
    let status = Command::new(env!("CARGO_BIN_EXE_msas-record"))
        .arg("recover")
        .arg(&partial)
        .arg("-o")
        .arg(&fixed)
        .arg("--quiet")
        .status()
        .unwrap();
    assert!(status.success());
    let got = messages(&fixed);
    // What had arrived: the raw capture (flushed as it came) up to the kill.
    let raw = std::fs::read(rig.output.with_extension("capture.txt")).unwrap();
    let want = offline(&raw, rig.dir.path());
    let last = |m: &Messages, topic: &str| {
        m.iter()
            .filter(|x| x.0 == topic)
            .map(|x| x.1)
            .max()
            .unwrap_or(0)
    };
    let topic = "/msas/e01/pni";
    let lost_ns = last(&want, topic) - last(&got, topic);
    assert!(
        lost_ns <= 2_000_000_000,
        "lost {:.2} s of samples (bound: the last second, plus what was in flight)",
        lost_ns as f64 / 1e9
    );
    // What was recovered is exactly what the offline conversion has up to there.
    let cutoff = last(&got, topic);
    let mut by_topic: BTreeMap<&str, usize> = BTreeMap::new();
    for m in &got {
        *by_topic.entry(m.0.as_str()).or_insert(0) += 1;
    }
    let expect: Messages = want
        .iter()
        .filter(|m| m.1 <= cutoff && m.0.starts_with("/msas/e"))
        .cloned()
        .collect();
    let got_samples: Messages = got
        .iter()
        .filter(|m| m.0.starts_with("/msas/e"))
        .cloned()
        .collect();
    assert_eq!(
        got_samples, expect,
        "no sample lost or changed before the cut"
    );
    rig.controller.close();
}
