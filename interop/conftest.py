"""Shared fixtures: the recorder binary, the workspace, and recordings made from captures."""

import os
import pathlib
import socket
import subprocess
import time

import pytest

ROOT = pathlib.Path(os.environ.get("MSAS_ROOT", pathlib.Path(__file__).resolve().parent.parent))
RECORD = os.environ.get("MSAS_RECORD", str(ROOT / "target" / "debug" / "msas-record"))
SIM = os.environ.get("MSAS_SIM", str(ROOT / "target" / "debug" / "msas-sim"))
ANALYZE = os.environ.get("MSAS_ANALYZE", str(ROOT / "target" / "debug" / "msas-analyze"))
NODE_DIR = pathlib.Path(os.environ.get("MSAS_NODE_DIR", ROOT / "target" / "interop" / "node"))
# The test pattern: every value of every field exercised (the sample drive is testdata/sample-drive.txt).
PATTERN = ROOT / "testdata" / "pattern-capture.txt"


def record(capture: pathlib.Path, out: pathlib.Path) -> pathlib.Path:
    subprocess.run([RECORD, str(capture), "-o", str(out), "--quiet"], check=True)
    return out


def corrupted(capture: bytes) -> bytes:
    """The capture with every 37th line damaged in turn: cut, garbled, doubled, binary."""
    lines = capture.split(b"\r")
    out = []
    for i, line in enumerate(lines):
        if i % 37 == 5:
            kind = (i // 37) % 4
            if kind == 0:
                line = line[: len(line) // 2]
            elif kind == 1:
                line = line.replace(b"0", b"Z", 1)
            elif kind == 2:
                line = line * 7
            else:
                line = bytes([0xB5, 0x62, 0x01, 0x07]) + line
        out.append(line)
    # A controller frame and an extended frame, kept raw.
    out.insert(100, b"t42B101")
    out.insert(200, b"T1234567820011")
    return b"\r".join(out)


@pytest.fixture(scope="session")
def sample_recording(tmp_path_factory) -> pathlib.Path:
    return record(PATTERN, tmp_path_factory.mktemp("sample") / "sample.mcap")


@pytest.fixture(scope="session")
def faulty_recording(tmp_path_factory) -> pathlib.Path:
    d = tmp_path_factory.mktemp("faulty")
    capture = d / "faulty.txt"
    capture.write_bytes(corrupted(PATTERN.read_bytes()))
    return record(capture, d / "faulty.mcap")


@pytest.fixture(params=["sample", "faulty"])
def recording(request, sample_recording, faulty_recording) -> pathlib.Path:
    return {"sample": sample_recording, "faulty": faulty_recording}[request.param]


# The live view (Foxglove WebSocket): a free loopback port, waiting for it, what listens on
# it, and Foxglove's own client (@foxglove/ws-protocol) reading or stalling.


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def wait_listening(port: int, timeout: float = 20.0) -> None:
    until = time.monotonic() + timeout
    while time.monotonic() < until:
        with socket.socket() as s:
            if s.connect_ex(("127.0.0.1", port)) == 0:
                return
        time.sleep(0.1)
    raise AssertionError(f"nothing listens on 127.0.0.1:{port}")


def listening_sockets(port: int) -> list:
    """The local addresses listening on `port`, as `ss -ltn` shows them."""
    listening = subprocess.run(["ss", "-ltnH"], capture_output=True, text=True).stdout
    return [line.split()[3] for line in listening.splitlines() if line.split()[3].endswith(f":{port}")]


def client(port: int, seconds: float, mode: str, topics: list, keep: list = ()) -> subprocess.Popen:
    return subprocess.Popen(
        ["node", str(NODE_DIR / "foxglove_live_client.mjs"), f"ws://127.0.0.1:{port}",
         ",".join(topics), str(seconds), mode, *([",".join(keep)] if keep else [])],
        cwd=NODE_DIR, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
    )
