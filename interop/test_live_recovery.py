"""Live recording through a pseudo-terminal, stopped by SIGINT, SIGTERM, a vanishing device
and SIGKILL: the official Python MCAP reader opens every file that results (the finished
ones directly, the killed one after `msas-record recover`) and finds every sample up to the
loss bound."""

import os
import pathlib
import pty
import signal
import subprocess
import threading
import time
import tty

import pytest
from mcap.reader import make_reader

from conftest import RECORD, PATTERN

CAPTURE = PATTERN.read_bytes()


def play(master: int, data: bytes, seconds: float, stop: threading.Event) -> None:
    """Writes the capture to the pty master at its real rate."""
    os.set_blocking(master, False)
    start = time.monotonic()
    sent = 0
    while sent < len(data) and not stop.is_set():
        due = min(len(data), int((time.monotonic() - start) / seconds * len(data)) + 1)
        try:
            sent += os.write(master, data[sent:due])
        except BlockingIOError:
            pass
        time.sleep(0.005)


def start(tmp: pathlib.Path):
    master, slave = pty.openpty()
    tty.setraw(slave)
    name = os.ttyname(slave)
    out = tmp / "live.mcap"
    child = subprocess.Popen(
        [RECORD, "--port", name, "-o", str(out), "--quiet", "--gnss-wait", "5"],
        stderr=subprocess.PIPE,
    )
    time.sleep(0.5)
    os.close(slave)
    stop = threading.Event()
    # The sample capture is 5 s of the array; played over 5 s.
    player = threading.Thread(target=play, args=(master, CAPTURE, 5.0, stop))
    player.start()
    return child, master, player, stop, out


def pni_times(path: pathlib.Path) -> list:
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary is not None and summary.statistics.message_count > 0
        return [m.log_time for _, ch, m in reader.iter_messages(topics=["/msas/e01/pni"])]


def offline_times(tmp: pathlib.Path, data: bytes) -> list:
    capture = tmp / "arrived.txt"
    capture.write_bytes(data)
    out = tmp / "offline.mcap"
    subprocess.run([RECORD, str(capture), "-o", str(out), "--quiet"], check=True)
    return pni_times(out)


@pytest.mark.parametrize("how", ["SIGINT", "SIGTERM", "vanish"])
def test_a_stopped_recording_is_a_finished_file_with_everything_that_arrived(tmp_path, how):
    child, master, player, stop, out = start(tmp_path)
    time.sleep(3.0)
    if how == "vanish":
        stop.set()
        player.join()
        os.close(master)
    else:
        child.send_signal(getattr(signal, how))
    _, stderr = child.communicate(timeout=30)
    if how != "vanish":
        stop.set()
        player.join()
        os.close(master)
    assert child.returncode == (3 if how == "vanish" else 0), stderr.decode()
    arrived = (tmp_path / "live.capture.txt").read_bytes()
    assert len(arrived) > 0
    assert pni_times(out) == offline_times(tmp_path, arrived)


def test_a_killed_recording_is_recovered_but_for_the_last_second(tmp_path):
    child, master, player, stop, out = start(tmp_path)
    time.sleep(3.5)
    child.send_signal(signal.SIGKILL)
    child.wait(timeout=10)
    stop.set()
    player.join()
    os.close(master)
    partial = tmp_path / "live.mcap.partial"
    assert partial.exists() and not out.exists()
    fixed = tmp_path / "fixed.mcap"
    subprocess.run([RECORD, "recover", str(partial), "-o", str(fixed), "--quiet"], check=True)
    got = pni_times(fixed)
    want = offline_times(tmp_path, (tmp_path / "live.capture.txt").read_bytes())
    assert got == want[: len(got)], "a prefix of what arrived, unchanged"
    assert max(want) - max(got) <= 2_000_000_000, "at most the last second or two lost"
