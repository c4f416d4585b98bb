"""`msas-analyze export` read by the tools people use: pyarrow and pandas see every value the
MCAP holds (read with the official MCAP reader), DuckDB queries two recordings' exports as one
Hive-partitioned dataset, and the data behind the figures redo them (scipy's Welch spectrum,
repeat runs' signatures)."""

import collections
import json
import math
import os
import subprocess

import duckdb
import numpy as np
import pandas as pd
import pyarrow.dataset as ds
import pytest
import scipy.signal
from mcap.reader import make_reader

from conftest import ROOT, PATTERN, record

ANALYZE = os.environ.get("MSAS_ANALYZE", str(ROOT / "target" / "debug" / "msas-analyze"))
SIM = os.environ.get("MSAS_SIM", str(ROOT / "target" / "debug" / "msas-sim"))


def mcap_messages(path):
    """Every message as (topic, log_time, decoded JSON), with the official reader."""
    with open(path, "rb") as f:
        for _schema, channel, message in make_reader(f).iter_messages(log_time_order=True):
            yield channel.topic, message.log_time, json.loads(message.data)


@pytest.fixture(scope="module")
def fleet(tmp_path_factory):
    d = tmp_path_factory.mktemp("fleet")
    drive = record(ROOT / "testdata" / "sim" / "drive" / "capture.txt", d / "drive.mcap")
    sample = record(PATTERN, d / "sample.mcap")
    for fmt in ("parquet", "csv"):
        subprocess.run([ANALYZE, "export", str(drive), str(sample), "--format", fmt,
                        "-o", str(d / fmt), "-q"], check=True, capture_output=True)
    return d, {"drive": drive, "sample": sample}


def magnetic_truth(path):
    rows = []
    for topic, t, m in mcap_messages(path):
        if topic.endswith("/pni") or topic.endswith("/kmx"):
            rows.append((t, m["element"], topic.rsplit("/", 1)[1], m["counter"],
                         m["x"], m["y"], m["z"], *m["raw"]))
    return sorted(rows)


def test_pyarrow_and_pandas_read_every_magnetometer_value_the_mcap_holds(fleet):
    d, recordings = fleet
    table = ds.dataset(d / "parquet" / "magnetic", format="parquet", partitioning="hive").to_table()
    frame = table.to_pandas()
    assert set(frame["recording"].astype(str)) == {"drive", "sample"}
    for name, path in recordings.items():
        part = frame[frame["recording"].astype(str) == name]
        exported = sorted(zip(part.log_time_ns, part.element, part.family, part.counter,
                              part.x_ut, part.y_ut, part.z_ut,
                              part.x_counts, part.y_counts, part.z_counts))
        truth = magnetic_truth(path)
        assert len(exported) == len(truth) > 1000
        assert exported == truth, name
        assert np.array_equal(part.norm_ut, np.sqrt(part.x_ut**2 + part.y_ut**2 + part.z_ut**2))
    # The CSV export parses back to the same values (pandas' round-trip float parser).
    csv = pd.concat(
        [pd.read_csv(p).assign(recording=p.parent.name.split("=")[1])
         for p in sorted((d / "csv" / "magnetic").glob("*/*.csv"))])
    key = ["recording", "log_time_ns", "family", "element"]
    a = csv.sort_values(key).reset_index(drop=True)
    b = frame.assign(recording=frame.recording.astype(str)).sort_values(key).reset_index(drop=True)
    for c in ["log_time_ns", "element", "counter", "x_ut", "y_ut", "z_ut", "norm_ut", "x_counts"]:
        assert np.array_equal(a[c].to_numpy(), b[c].to_numpy()), c


def test_gnss_imu_and_diagnostics_tables_equal_the_mcap(fleet):
    d, recordings = fleet
    path = recordings["sample"]
    truth = collections.defaultdict(list)
    for topic, t, m in mcap_messages(path):
        truth[topic].append((t, m))
    read = lambda table: pd.read_parquet(d / "parquet" / table / "recording=sample").sort_values(
        "log_time_ns", kind="stable")
    fix = read("gnss_fix")
    assert list(zip(fix.log_time_ns, fix.latitude_deg, fix.longitude_deg, fix.altitude_m)) == [
        (t, m["latitude"], m["longitude"], m["altitude"]) for t, m in truth["/gnss/fix"]]
    vel = read("gnss_velocity")
    assert list(vel.speed_mps) == [m["speed_mps"] for _, m in truth["/gnss/velocity"]]
    courses = [m.get("course_deg") for _, m in truth["/gnss/velocity"]]
    assert [None if math.isnan(c) else c for c in vel.course_deg] == courses
    imu = read("imu")
    xsens = imu[imu.sensor == "xsens"]
    expect = [(t, m["accel"]["x"], m["gyro"]["z"] if m.get("gyro") else None)
              for topic, msgs in truth.items() if topic.endswith("/imu") for t, m in msgs]
    got = [(t, a, None if math.isnan(g) else g)
           for t, a, g in zip(xsens.log_time_ns, xsens.accel_x_mps2, xsens.gyro_z_radps)]
    assert sorted(got) == sorted(expect) and got
    diag = read("diagnostics")
    assert list(diag.frames_decoded) == [m["frames_decoded"] for _, m in truth["/msas/diagnostics"]]
    assert [json.loads(s) for s in diag.samples_lost_by_sensor] == [
        m.get("samples_lost_by_sensor", {}) for _, m in truth["/msas/diagnostics"]]
    nmea = read("nmea")
    assert list(nmea.sentence) == [m["sentence"] for _, m in truth["/gnss/nmea"]]


def test_duckdb_queries_two_recordings_as_one_dataset(fleet):
    d, recordings = fleet
    counts = {}
    for name, path in recordings.items():
        with open(path, "rb") as f:
            summary = make_reader(f).get_summary()
        per_channel = summary.statistics.channel_message_counts
        counts[name] = sum(n for cid, n in per_channel.items()
                           if summary.channels[cid].topic.endswith(("/pni", "/kmx")))
    for fmt, reader in [("parquet", "read_parquet"), ("csv", "read_csv")]:
        rows = duckdb.sql(
            f"SELECT recording, family, count(*) AS n FROM {reader}('{d / fmt}/magnetic/*/*.{fmt}', "
            "hive_partitioning = true) GROUP BY ALL ORDER BY ALL").fetchall()
        got = collections.Counter()
        for recording, family, n in rows:
            got[recording] += n
            assert family in ("pni", "kmx")
        assert dict(got) == counts, fmt
    # A query across tables: mean speed per recording from the velocity table.
    speeds = duckdb.sql(
        f"SELECT recording, avg(speed_mps) FROM read_parquet('{d}/parquet/gnss_velocity/*/*.parquet', "
        "hive_partitioning = true) GROUP BY recording ORDER BY recording").fetchall()
    for recording, mean in speeds:
        truth = [m["speed_mps"] for topic, _, m in mcap_messages(recordings[recording])
                 if topic == "/gnss/velocity"]
        assert mean == pytest.approx(np.mean(truth), rel=1e-12)


def test_calibrated_columns_are_the_calibration_applied(fleet, tmp_path):
    d, recordings = fleet
    calibration = tmp_path / "calibration.json"
    a = [[1.01, 0.02, 0.0], [0.0, 0.98, 0.01], [0.0, 0.0, 1.0]]
    b = [-1.5, 0.25, 3.0]
    calibration.write_text(json.dumps({"sensors": {"e02/kmx": {"A": a, "b": b}}}))
    out = tmp_path / "cal"
    subprocess.run([ANALYZE, "export", str(recordings["sample"]), "--calibration", str(calibration),
                    "--topics", "/msas/e02/kmx", "-o", str(out), "-q"], check=True, capture_output=True)
    frame = pd.read_parquet(out / "magnetic")
    m = frame[["x_ut", "y_ut", "z_ut"]].to_numpy()
    cal = m @ np.array(a).T + np.array(b)
    assert np.allclose(frame[["x_cal_ut", "y_cal_ut", "z_cal_ut"]].to_numpy(), cal, rtol=0, atol=1e-12)
    assert np.allclose(frame.norm_cal_ut, np.linalg.norm(cal, axis=1), rtol=0, atol=1e-12)


def test_the_figure_data_redo_the_figures(tmp_path):
    # neighbor-train: the exported spectrum before filtering is scipy's Welch of the raw axis.
    station = record(ROOT / "testdata" / "sim" / "station" / "capture.txt", tmp_path / "station.mcap")
    subprocess.run([ANALYZE, "neighbor-train", str(station), "--export", "parquet",
                    "-o", str(tmp_path / "trains"), "-q"], check=True, capture_output=True)
    spectra = pd.read_parquet(tmp_path / "trains" / "spectra")
    x = [m["x"] for topic, _, m in mcap_messages(station) if topic == "/msas/e03/pni"]
    f, p = scipy.signal.welch(np.array(x), fs=200.0, nperseg=2048)
    ours = spectra[(spectra.element == 3) & (spectra.family == "pni") & (spectra.stage == "before")]
    assert np.allclose(ours.frequency_hz, f) and np.allclose(ours.psd_ut2_per_hz, p, rtol=1e-9, atol=0)
    # The filtered transits give the peaks of transits.csv (Figure 5.7).
    filtered = pd.read_parquet(tmp_path / "trains" / "filtered")
    peaks = filtered.assign(a=filtered.filtered_ut.abs()).groupby(["transit", "element"]).a.max()
    transits = pd.read_csv(tmp_path / "trains" / "transits.csv")
    assert len(transits) > 0
    for row in transits.itertuples():
        assert peaks[(row.transit, row.element)] == pytest.approx(row.peak_ut, rel=1e-5)
    # localize: the signatures of two runs over the same route agree (the thesis's premise).
    drive_dir = tmp_path / "drive"
    err = subprocess.run([SIM, "drive", "--runs", "2", "--length-m", "120", "-o", str(drive_dir)],
                         check=True, capture_output=True, text=True).stderr
    start, end = err.split("route start ")[1].split(" (")[0].split(" end ")
    drive = record(drive_dir / "capture.txt", tmp_path / "drive.mcap")
    subprocess.run([ANALYZE, "localize", str(drive), "--start", start, "--end", end, "--lengths", "10,20",
                    "--export", "csv", "-o", str(tmp_path / "loc"), "-q"], check=True, capture_output=True)
    sig = pd.read_csv(next((tmp_path / "loc" / "signatures").glob("recording=drive/part-0.csv")))
    assert set(sig.run) == {1, 2} and set(sig.family) == {"pni", "kmx"}
    # On the matching grid the benchmark used (localization.json says which).
    step = json.loads((tmp_path / "loc" / "localization.json").read_text())["parameters"]["match_step_m"]
    assert step == 0.1
    assert np.allclose(np.diff(sig[(sig.run == 1) & (sig.element == 1) & (sig.family == "pni")].distance_m), step)
    pni = sig[sig.family == "pni"]
    one = pni[pni.run == 1].pivot(index="distance_m", columns="element", values="value_ut")
    two = pni[pni.run == 2].pivot(index="distance_m", columns="element", values="value_ut")
    n = min(len(one), len(two))
    r = [np.corrcoef(one[e].to_numpy()[:n], two[e].to_numpy()[:n])[0, 1] for e in one.columns]
    assert np.median(r) > 0.8, r
    report = (tmp_path / "loc" / "report.html").read_text()
    assert 'href="signatures/recording=drive/part-0.csv"' in report
