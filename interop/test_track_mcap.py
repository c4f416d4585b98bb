"""The tracker's track.mcap, read by the official Python MCAP reader: Foxglove's LocationFix
(its published schema) and msas.TrackEstimate, one each per row of track.csv, equal to it."""

import csv
import json
import os
import subprocess

import jsonschema
from mcap.reader import make_reader

from conftest import RECORD, ROOT

SIM = os.environ.get("MSAS_SIM", str(ROOT / "target" / "debug" / "msas-sim"))
ANALYZE = os.environ.get("MSAS_ANALYZE", str(ROOT / "target" / "debug" / "msas-analyze"))


def test_track_mcap_holds_the_rows_of_track_csv_under_foxglove_and_msas_schemas(tmp_path):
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
    tracked = tmp_path / "tracked"
    subprocess.run(
        [ANALYZE, "track", str(mcaps["test-01"]), "--map", str(tmp_path / "map"), "-o", str(tracked), "--quiet"],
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
    # The test run takes the crossover: all three tracks are named in turn.
    assert {r["track_id"] for r in rows} >= {"A", "X", "B"}
