"""cantools, with schemas/msas.dbc, decodes the capture to the same values as the recorder."""

import collections
import json
import struct

import cantools
from mcap.reader import make_reader

from conftest import ROOT, PATTERN

DB = cantools.database.load_file(str(ROOT / "schemas" / "msas.dbc"))


def close(a, b):
    return abs(a - b) <= 1e-12 * max(1.0, abs(a), abs(b))


def decode_capture():
    """Every frame of the sample capture decoded by cantools: per (element, message) the
    decoded signals in capture order."""
    frames = collections.defaultdict(list)
    for raw in PATTERN.read_bytes().replace(b"\n", b"\r").split(b"\r"):
        line = raw.decode("ascii")
        if not line.startswith("t"):
            continue
        frame_id, dlc = int(line[1:4], 16), int(line[4])
        data = bytes.fromhex(line[5 : 5 + 2 * dlc])
        message = DB.get_message_by_frame_id(frame_id)
        element = int(message.senders[0][1:])
        kind = message.name.split("_", 1)[1]
        frames[(element, kind)].append(message.decode(data, scaling=True))
    return frames


FRAMES = decode_capture()


def recorded(path, suffix):
    out = collections.defaultdict(list)
    with open(path, "rb") as f:
        for _s, channel, message in make_reader(f).iter_messages(log_time_order=True):
            if channel.topic.endswith("/" + suffix):
                body = json.loads(message.data)
                out[body["element"]].append(body)
    return out


def test_kmx_values_match(sample_recording):
    ours = recorded(sample_recording, "kmx")
    assert sorted(ours) == list(range(1, 12))
    for element, bodies in ours.items():
        theirs = FRAMES[(element, "KMX_MAG")]
        assert len(bodies) == len(theirs) == 1000
        for body, s in zip(bodies, theirs):
            assert body["counter"] == s["Counter"]
            assert close(body["x"], s["MagX"]) and close(body["y"], s["MagY"])
            assert close(body["z"], s["MagZ"])


def test_pni_values_match_after_pairing_the_halves(sample_recording):
    ours = recorded(sample_recording, "pni")
    for element in range(1, 12):
        xy, z = FRAMES[(element, "PNI_XY")], FRAMES[(element, "PNI_Z")]
        assert len(ours[element]) == len(xy) == len(z) == 1000
        for body, a, b in zip(ours[element], xy, z):
            assert body["counter"] == a["Counter"] == b["Counter"]
            assert close(body["x"], a["MagX"]) and close(body["y"], a["MagY"])
            assert close(body["z"], b["MagZ"])


def test_xsens_float_halves_join_to_the_recorded_acceleration(sample_recording):
    ours = recorded(sample_recording, "imu")
    assert list(ours) == [6]
    a_frames, b_frames = FRAMES[(6, "XSENS_ACC_A")], FRAMES[(6, "XSENS_ACC_B")]
    assert len(ours[6]) == len(a_frames) == len(b_frames) == 1000
    for body, a, b in zip(ours[6], a_frames, b_frames):
        assert body["counter"] == a["Counter"] == b["Counter"]
        y = struct.unpack(">f", struct.pack(">HH", a["Y_High"], b["Y_Low"]))[0]
        assert (body["accel"]["x"], body["accel"]["y"], body["accel"]["z"]) == (a["X"], y, b["Z"])
