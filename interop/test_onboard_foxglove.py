"""Tracking on board with a viewer (CONTRACT §11): a simulated train's capture played into a
pseudo-terminal at the array's full rate, `msas-record --port … --map MAPDIR --foxglove`, and
Foxglove's own WebSocket client (@foxglove/ws-protocol) subscribed to every channel, the
heaviest viewer there is. Every estimate the recorder writes while the client watches reaches
it, with the values the file holds, within 100 ms (99th percentile) of the host time at which
the recorder had the newest sample the estimate rests on (the estimate's publish time when
recording live); the recorder's own count of that latency holds too, it skipped nothing, and
it says how busy the tracker was."""

import json
import os
import pty
import re
import signal
import subprocess
import threading
import time
import tty

from mcap.reader import make_reader

from conftest import ANALYZE, RECORD, SIM, client, free_port, wait_listening
from test_live_foxglove import play

TRACKER = ["/msas/localization", "/msas/track"]
# Seconds of the test run played, and how long the viewer watches (from 5 s in).
PLAYED_S = 45.0
WATCHED_S = 35.0


def world(tmp_path):
    """A 1.5 km network mapped from one survey run per route; the map, the first test run's
    capture and its length, s."""
    net = tmp_path / "net"
    subprocess.run(
        [SIM, "network", "--length-m", "1500", "--switch-m", "700", "--tunnel-m", "300,1300",
         "--survey-runs", "1", "--test-runs", "1", "-o", str(net), "--quiet"],
        check=True,
    )
    info = json.loads((net / "network.json").read_text())
    surveys = []
    for run in info["runs"]:
        if run["name"].startswith("survey"):
            out = net / run["name"] / "rec.mcap"
            subprocess.run([RECORD, str(net / run["name"] / "capture.txt"), "-o", str(out), "--quiet"], check=True)
            surveys.append(str(out))
    subprocess.run(
        [ANALYZE, "map", *surveys, "--tracks", str(net / "tracks.geojson"), "-o", str(tmp_path / "map"), "--quiet"],
        check=True, capture_output=True,
    )
    truth = json.loads((net / "test-01" / "truth.json").read_text())["network"]["unix_time_s"]
    return tmp_path / "map", net / "test-01" / "capture.txt", truth[-1] - truth[0]


def first_seconds(capture, total_s: float, seconds: float) -> bytes:
    """The capture's first `seconds` in whole lines (the array sends at a steady rate)."""
    data = capture.read_bytes()
    cut = int(len(data) * min(1.0, seconds / total_s))
    while cut < len(data) and data[cut - 1] not in b"\r\n":
        cut += 1
    return data[:cut]


def test_a_viewer_of_every_channel_gets_each_estimate_within_100_ms_of_its_newest_sample(tmp_path):
    map_dir, capture, total_s = world(tmp_path)
    data = first_seconds(capture, total_s, PLAYED_S)
    port = free_port()
    master, slave = pty.openpty()
    tty.setraw(slave)
    out = tmp_path / "live.mcap"
    recorder = subprocess.Popen(
        [RECORD, "--port", os.ttyname(slave), "-o", str(out), "--map", str(map_dir),
         "--gnss-wait", "10", "--no-raw-capture", "--foxglove", f"127.0.0.1:{port}"],
        stderr=subprocess.PIPE,
    )
    os.close(slave)
    try:
        wait_listening(port)
        player = threading.Thread(target=play, args=(master, data, PLAYED_S))
        player.start()
        time.sleep(5.0)
        viewer = client(port, WATCHED_S, "read", ["*"], keep=TRACKER)
        reply, errors = viewer.communicate(timeout=WATCHED_S + 60)
        assert viewer.returncode == 0 and reply, errors.decode()
        got = json.loads(reply)
        player.join()
        time.sleep(2.0)
        recorder.send_signal(signal.SIGINT)
        _, stderr = recorder.communicate(timeout=60)
    finally:
        if recorder.poll() is None:
            recorder.kill()
        os.close(master)
    stderr = stderr.decode()
    assert recorder.returncode == 0, stderr

    # The viewer took every channel: the array's samples (about 8 000 a second), the GNSS
    # and the tracker's.
    assert got["received"] > 4000 * WATCHED_S, got["received"]
    advertised = {c["topic"] for c in got["channels"]}
    assert set(TRACKER) <= advertised and "/msas/e06/pni" in advertised, advertised

    # The file's estimates, each with its publish time.
    in_file = {t: {} for t in TRACKER}
    with open(out, "rb") as f:
        for _, channel, m in make_reader(f).iter_messages(topics=TRACKER):
            in_file[channel.topic][m.log_time] = (m.publish_time, json.loads(m.data))
    seen = {t: [] for t in TRACKER}
    late_ms = []
    for m in got["messages"]:
        publish, message = in_file[m["topic"]][int(m["log_time_ns"])]
        assert m["message"] == message, m
        seen[m["topic"]].append(int(m["log_time_ns"]))
        late_ms.append((int(m["received_unix_ns"]) - publish) / 1e6)
    # Every estimate of the file between the first and the last one the viewer got reached
    # it, ten a second.
    for topic in TRACKER:
        times = sorted(seen[topic])
        assert len(times) > 8 * (WATCHED_S - 5), (topic, len(times))
        between = [t for t in in_file[topic] if times[0] <= t <= times[-1]]
        assert sorted(between) == times, topic
    late_ms.sort()
    p50, p99 = late_ms[len(late_ms) // 2], late_ms[int(0.99 * (len(late_ms) - 1))]
    assert late_ms[0] >= 0.0, late_ms[0]
    assert p99 < 100.0, f"p99 {p99:.1f} ms (median {p50:.1f} ms)"
    print(f"viewer of every channel: {len(late_ms)} estimates, {p50:.1f} ms median, {p99:.1f} ms p99 "
          f"after the newest sample they rest on")

    # The recorder's own account: nothing skipped, within 100 ms, the tracker's share of time.
    line = next((l for l in stderr.splitlines() if l.startswith("tracked ")), None)
    assert line is not None, stderr
    assert "skipped" not in stderr, stderr
    recorder_p99 = float(re.search(r"p99 ([0-9.]+)", line).group(1))
    assert recorder_p99 < 100.0, line
    assert re.search(r"tracker busy [0-9.]+ % of the time", line), line
    print(line)
