"""The live view (CONTRACT §9): a live recording from a pseudo-terminal at the array's full
rate with --foxglove, watched by Foxglove's own WebSocket client (@foxglove/ws-protocol):
the advertised schemas are the file's, messages arrive with the values the file holds within
1 s of the recorder receiving them (a sample goes to the viewer a few SYNC periods after it, a
fix when its burst of sentences ends, ahead of the file, which writes a whole epoch when it
closes), a client that stops reading costs the file nothing, and the server listens on the
loopback address only."""

import json
import os
import pathlib
import pty
import signal
import socket
import subprocess
import threading
import time
import tty

import pytest
from mcap.reader import make_reader

from conftest import RECORD, ROOT, client, free_port, listening_sockets, wait_listening

SAMPLE = ROOT / "testdata" / "sample-drive.txt"
TOPICS = ["/msas/e06/pni", "/gnss/fix"]


def play(master: int, data: bytes, seconds: float) -> None:
    """Writes the capture to the pty master at its real rate."""
    os.set_blocking(master, False)
    start = time.monotonic()
    sent = 0
    while sent < len(data):
        due = min(len(data), int((time.monotonic() - start) / seconds * len(data)) + 1)
        try:
            sent += os.write(master, data[sent:due])
        except BlockingIOError:
            pass
        except OSError:
            return
        time.sleep(0.005)


def file_messages(path: pathlib.Path):
    """Per topic: schema (name, encoding, text) and {log time: (publish time, message)}."""
    schemas, messages = {}, {t: {} for t in TOPICS}
    with open(path, "rb") as f:
        for schema, channel, m in make_reader(f).iter_messages(topics=TOPICS):
            schemas[channel.topic] = (schema.name, schema.encoding, schema.data.decode())
            messages[channel.topic][m.log_time] = (m.publish_time, json.loads(m.data))
    return schemas, messages


def test_foxglove_sees_the_recording_live_and_the_file_loses_nothing(tmp_path):
    data = SAMPLE.read_bytes()
    seconds = 25.0  # the sample is 25 s of the array
    port = free_port()
    master, slave = pty.openpty()
    tty.setraw(slave)
    out = tmp_path / "live.mcap"
    recorder = subprocess.Popen(
        [RECORD, "--port", os.ttyname(slave), "-o", str(out), "--gnss-wait", "5",
         "--no-raw-capture", "--foxglove", f"127.0.0.1:{port}"],
        stderr=subprocess.PIPE,
    )
    os.close(slave)
    try:
        wait_listening(port)
        # Listening on the loopback address only.
        assert listening_sockets(port) == [f"127.0.0.1:{port}"]
        player = threading.Thread(target=play, args=(master, data, seconds))
        player.start()
        time.sleep(2.0)
        # One client subscribes to everything (9 000 messages/s) and stops reading: its
        # queue overflows many times over within the 12 s.
        stalled = client(port, 12.0, "stall", ["*"])
        reading = client(port, 12.0, "read", TOPICS)
        reply, errors = reading.communicate(timeout=60)
        assert reading.returncode == 0 and reply, errors.decode()
        got = json.loads(reply)
        stalled.communicate(timeout=60)
        player.join()
        time.sleep(1.0)
        recorder.send_signal(signal.SIGINT)
        _, stderr = recorder.communicate(timeout=60)
    finally:
        if recorder.poll() is None:
            recorder.kill()
        os.close(master)
    stderr = stderr.decode()
    assert recorder.returncode == 0, stderr
    assert f"live view on ws://127.0.0.1:{port}" in stderr, stderr
    assert got["protocol"] == "foxglove.sdk.v1"

    schemas, messages = file_messages(out)
    # The file lost nothing: every sample of the capture, though one client stopped reading.
    assert len(messages["/msas/e06/pni"]) == 5000, len(messages["/msas/e06/pni"])
    assert "samples lost                             0" in stderr, stderr

    # The advertised schemas are the file's.
    advertised = {c["topic"]: c for c in got["channels"]}
    for topic in TOPICS:
        c = advertised[topic]
        assert (c["schemaName"], c["schemaEncoding"], c["schema"]) == schemas[topic], topic
        assert c["encoding"] == "json"

    # What the client received is what the file holds, and arrived within 1 s of the recorder
    # receiving its first line (the file's publish time).
    seen = {t: 0 for t in TOPICS}
    late = []
    for m in got["messages"]:
        publish, message = messages[m["topic"]][int(m["log_time_ns"])]
        assert m["message"] == message, m
        seen[m["topic"]] += 1
        late.append((int(m["received_unix_ns"]) - publish) / 1e9)
    assert seen["/msas/e06/pni"] > 1500, seen
    assert seen["/gnss/fix"] >= 5, seen
    assert max(late) < 1.0, f"latest {max(late):.3f} s"
    print(f"live view: {len(late)} messages, latency median {sorted(late)[len(late) // 2]:.3f} s, max {max(late):.3f} s")


def test_by_default_the_live_view_listens_on_the_loopback_address_only(tmp_path):
    """`--foxglove` without an address: 127.0.0.1:8765 (CONTRACT §9), nothing else."""
    port = 8765
    with socket.socket() as s:
        if s.connect_ex(("127.0.0.1", port)) == 0:
            pytest.skip("something else listens on 127.0.0.1:8765")
    master, slave = pty.openpty()
    tty.setraw(slave)
    recorder = subprocess.Popen(
        [RECORD, "--port", os.ttyname(slave), "-o", str(tmp_path / "live.mcap"),
         "--gnss-wait", "0", "--no-raw-capture", "--foxglove"],
        stderr=subprocess.PIPE,
    )
    os.close(slave)
    try:
        wait_listening(port)
        assert listening_sockets(port) == [f"127.0.0.1:{port}"]
    finally:
        recorder.send_signal(signal.SIGINT)
        _, stderr = recorder.communicate(timeout=60)
        os.close(master)
    assert f"live view on ws://127.0.0.1:{port}" in stderr.decode(), stderr.decode()
