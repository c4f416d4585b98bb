"""The tracker's track.mcap, read by the official Python MCAP reader: Foxglove's LocationFix
(its published schema) and msas.TrackEstimate, one each per row of track.csv, equal to it.
And `track --foxglove`, watched by Foxglove's own WebSocket client (@foxglove/ws-protocol):
the tracker's topics with track.mcap's schemas and messages, the recording's /gnss/fix as
the recording holds it, paced to the recording's time, on the loopback address only."""

import csv
import json
import subprocess
import time

import jsonschema
import pytest
from mcap.reader import make_reader

from conftest import ANALYZE, RECORD, SIM, client, free_port, listening_sockets, wait_listening


@pytest.fixture(scope="module")
def network(tmp_path_factory):
    """A simulated network with a survey run mapped and a test run recorded."""
    tmp_path = tmp_path_factory.mktemp("network")
    net = tmp_path / "net"
    subprocess.run(
        [SIM, "network", "--length-m", "800", "--switch-m", "300", "--tunnel-m", "200,600",
         "--survey-runs", "1", "--test-runs", "1", "-o", str(net), "--quiet"],
        check=True,
    )
    info = json.loads((net / "network.json").read_text())
    mcaps = {}
    for run in info["runs"]:
        out = net / run["name"] / "rec.mcap"
        subprocess.run([RECORD, str(net / run["name"] / "capture.txt"), "-o", str(out), "--quiet"], check=True)
        mcaps[run["name"]] = out
    surveys = [str(p) for name, p in mcaps.items() if name.startswith("survey")]
    subprocess.run(
        [ANALYZE, "map", *surveys, "--tracks", str(net / "tracks.geojson"), "-o", str(tmp_path / "map"), "--quiet"],
        check=True, capture_output=True,
    )
    return mcaps["test-01"], tmp_path / "map"


def read_mcap(path, topics=None):
    """Per topic: (schema name, encoding, text) and every (log time, message)."""
    schemas, messages = {}, {}
    with open(path, "rb") as f:
        for schema, channel, message in make_reader(f).iter_messages(topics=topics, log_time_order=True):
            schemas[channel.topic] = (schema.name, schema.encoding, schema.data.decode())
            messages.setdefault(channel.topic, []).append((message.log_time, json.loads(message.data)))
    return schemas, messages


def test_track_mcap_holds_the_rows_of_track_csv_under_foxglove_and_msas_schemas(network, tmp_path):
    recording, map_dir = network
    tracked = tmp_path / "tracked"
    subprocess.run(
        [ANALYZE, "track", str(recording), "--map", str(map_dir), "-o", str(tracked), "--quiet"],
        check=True, capture_output=True,
    )
    rows = list(csv.DictReader(open(tracked / "track.csv")))
    assert len(rows) > 500
    fixes, estimates = [], []
    validators = {}
    with open(tracked / "track.mcap", "rb") as f:
        reader = make_reader(f, validate_crcs=True)
        for schema, channel, message in reader.iter_messages(log_time_order=True):
            assert schema.encoding == "jsonschema" and channel.message_encoding == "json"
            if schema.name not in validators:
                validators[schema.name] = jsonschema.Draft202012Validator(json.loads(schema.data))
            value = json.loads(message.data)
            validators[schema.name].validate(value)
            (fixes if channel.topic == "/msas/localization" else estimates).append((message.log_time, value))
    assert set(validators) == {"foxglove.LocationFix", "msas.TrackEstimate"}
    assert len(fixes) == len(estimates) == len(rows)
    for row, (t_fix, fix), (t_est, est) in zip(rows, fixes, estimates):
        t_ns = round(float(row["unix_time_s"]) * 1e9)
        assert abs(t_fix - t_ns) < 1_000_000 and t_fix == t_est
        assert abs(fix["latitude"] - float(row["lat"])) < 1e-7
        assert abs(fix["longitude"] - float(row["lon"])) < 1e-7
        assert est["track_id"] == row["track_id"]
        assert abs(est["along_m"] - float(row["along_m"])) < 1e-3
        assert abs(est["sigma_m"] - float(row["sigma_m"])) < 1e-3
        assert abs(est["speed_mps"] - float(row["speed_mps"])) < 1e-3
        assert est["status"] == row["status"]
    assert {r["status"] for r in rows} <= {"tracking", "standstill", "searching", "lost"}
    # The test run takes the crossover: all three tracks are named in turn.
    assert {r["track_id"] for r in rows} >= {"A", "X", "B"}


def test_track_served_live_to_foxglove_as_track_mcap_holds_it_at_the_recordings_pace(network, tmp_path):
    recording, map_dir = network
    rate = 8.0
    port = free_port()
    tracked = tmp_path / "live"
    tracker = subprocess.Popen(
        [ANALYZE, "track", str(recording), "--map", str(map_dir), "-o", str(tracked), "--quiet",
         "--foxglove", f"127.0.0.1:{port}", "--rate", str(rate)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE,
    )
    topics = ["/msas/localization", "/msas/track", "/gnss/fix"]
    try:
        wait_listening(port)
        assert listening_sockets(port) == [f"127.0.0.1:{port}"]
        span_s = 0.0
        with open(recording, "rb") as f:
            stats = make_reader(f).get_summary().statistics
            span_s = (stats.message_end_time - stats.message_start_time) / 1e9
        reading = client(port, span_s / rate + 4.0, "read", topics)
        reply, errors = reading.communicate(timeout=span_s / rate + 60)
        assert reading.returncode == 0 and reply, errors.decode()
        out, err = tracker.communicate(timeout=60)
    finally:
        if tracker.poll() is None:
            tracker.kill()
    assert tracker.returncode == 0, err.decode()
    assert f"live view on ws://127.0.0.1:{port}" in err.decode()
    got = json.loads(reply)
    assert got["protocol"] == "foxglove.sdk.v1"

    # The advertised schemas are the files': track.mcap's and the recording's.
    file_schemas, file_messages = read_mcap(tracked / "track.mcap")
    rec_schemas, rec_messages = read_mcap(recording, ["/gnss/fix"])
    file_schemas.update(rec_schemas)
    file_messages.update(rec_messages)
    advertised = {c["topic"]: c for c in got["channels"]}
    assert set(advertised) == set(topics)
    for topic in topics:
        c = advertised[topic]
        assert (c["schemaName"], c["schemaEncoding"], c["schema"]) == file_schemas[topic], topic
        assert c["encoding"] == "json"

    # Every message received is the file's at its log time.
    by_time = {t: {lt: m for lt, m in file_messages[t]} for t in topics}
    seen = {t: [] for t in topics}
    for m in got["messages"]:
        log_time = int(m["log_time_ns"])
        assert m["message"] == by_time[m["topic"]][log_time], m
        seen[m["topic"]].append((log_time, int(m["received_unix_ns"])))
    # Connected from (nearly) the start to the end: most of the run's estimates arrived.
    assert len(seen["/msas/localization"]) > 0.8 * len(file_messages["/msas/localization"]), len(seen["/msas/localization"])
    # Both topics of an estimate arrive together. The client subscribes to each channel as it is
    # advertised, so the first estimate may reach it on one topic only: compare from the first
    # log time both topics carry to the last.
    loc_times = [t for t, _ in seen["/msas/localization"]]
    trk_times = [t for t, _ in seen["/msas/track"]]
    first, last = max(loc_times[0], trk_times[0]), min(loc_times[-1], trk_times[-1])
    assert [t for t in loc_times if first <= t <= last] == [t for t in trk_times if first <= t <= last]
    assert abs(len(loc_times) - len(trk_times)) <= 2, (len(loc_times), len(trk_times))
    assert len(seen["/gnss/fix"]) > 0.8 * len(file_messages["/gnss/fix"])

    # The files are what the tracker writes without a viewer.
    plain = tmp_path / "plain"
    subprocess.run(
        [ANALYZE, "track", str(recording), "--map", str(map_dir), "-o", str(plain), "--quiet"],
        check=True, capture_output=True,
    )
    for name in ["track.csv", "probabilities.csv"]:
        assert (plain / name).read_bytes() == (tracked / name).read_bytes(), name

    # Paced: the wall-clock span of the arrivals is the recording's span over the rate.
    (t0, w0), (t1, w1) = seen["/msas/localization"][0], seen["/msas/localization"][-1]
    pace = ((t1 - t0) / rate) / (w1 - w0)
    assert 0.85 < pace < 1.15, f"served at {pace:.2f} of {rate}x"
