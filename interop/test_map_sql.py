"""Maps the way a fleet builds them (CONTRACT §11): `msas-analyze place` writes the survey
recordings' samples placed on the network as a Hive-partitioned Parquet dataset, DuckDB,
DataFusion and Spark SQL run `sql/map.sql` on it unchanged, and `map --cells` turns their
output into the map folder. The three routes (`map REC…`, `map --placed`, the SQL) give the same map cell for
cell, and the tracker the same rows on each."""

import csv
import json
import subprocess

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from conftest import ANALYZE, RECORD, SIM
from map_sql import datafusion_cells, duckdb_cells, spark_cells


def run(*args):
    return subprocess.run([str(a) for a in args], check=True, capture_output=True, text=True)


@pytest.fixture(scope="module")
def world(tmp_path_factory):
    """An 800 m network whose 400 m tunnel the survey crossed without GNSS (so the runs
    disagree there and are co-registered), two survey runs per route and two test runs, one
    backing into the tunnel (samples against the track's direction), all placed."""
    d = tmp_path_factory.mktemp("fleet-map")
    net = d / "net"
    run(SIM, "network", "--length-m", "800", "--switch-m", "300", "--tunnel-m", "200,600",
        "--survey-runs", "2", "--test-runs", "2", "-o", net, "--quiet")
    info = json.loads((net / "network.json").read_text())
    recordings = {}
    for r in info["runs"]:
        out = d / f"{r['name']}.mcap"
        run(RECORD, net / r["name"] / "capture.txt", "-o", out, "--quiet")
        recordings[r["name"]] = out
    tracks = net / "tracks.geojson"
    surveys = [recordings[n] for n in sorted(recordings)]
    dataset = d / "dataset"
    run(ANALYZE, "place", *surveys, "--tracks", tracks, "-o", dataset, "--quiet")
    maps = {}
    maps["recordings"] = d / "map-recordings"
    run(ANALYZE, "map", *surveys, "--tracks", tracks, "-o", maps["recordings"], "--quiet")
    maps["placed"] = d / "map-placed"
    run(ANALYZE, "map", "--placed", dataset, "--tracks", tracks, "-o", maps["placed"], "--quiet")
    return {"dir": d, "tracks": tracks, "dataset": dataset, "maps": maps,
            "test": recordings["test-01"], "recordings": len(recordings)}


def read_map(folder):
    info = json.loads((folder / "map.json").read_text())
    n = len(info["sensors"])
    cells = {t["id"]: np.fromfile(folder / t["file"], dtype="<f4").reshape(t["cells"], n, 2)
             for t in info["tracks"]}
    return info, cells


def assert_same_map(a_dir, b_dir, tol_ut):
    a, a_cells = read_map(a_dir)
    b, b_cells = read_map(b_dir)
    assert a["sensors"] == b["sensors"] and a["lateral_m"] == b["lateral_m"]
    assert a["network"] == b["network"]
    assert a["calibration"] == b["calibration"]
    assert [r["recording"] for r in a["runs"]] == [r["recording"] for r in b["runs"]]
    for ra, rb in zip(a["runs"], b["runs"]):
        assert (ra["fixes"], ra["matched_fixes"], ra["samples_placed"]) == \
            (rb["fixes"], rb["matched_fixes"], rb["samples_placed"])
        assert [t for t, _ in ra["tracks"]] == [t for t, _ in rb["tracks"]]
        assert np.allclose([m for _, m in ra["tracks"]], [m for _, m in rb["tracks"]])
    compared = 0
    for ta, tb in zip(a["tracks"], b["tracks"]):
        assert (ta["id"], ta["cells"], ta["runs"]) == (tb["id"], tb["cells"], tb["runs"])
        assert abs(ta["covered"] - tb["covered"]) < 1e-12
        assert np.allclose(ta["placement_sigma_m"], tb["placement_sigma_m"], rtol=1e-5, atol=1e-6)
        x, y = a_cells[ta["id"]], b_cells[tb["id"]]
        assert np.array_equal(np.isnan(x), np.isnan(y)), ta["id"]
        finite = ~np.isnan(x)
        worst = np.max(np.abs(x[finite] - y[finite]), initial=0.0)
        assert worst <= tol_ut, (ta["id"], worst)
        compared += int(finite.sum())
    return compared


def test_the_dataset_holds_the_columns_of_the_contract(world):
    placed = pq.ParquetDataset(world["dataset"] / "placed", partitioning="hive").read()
    for column in ("track_id", "along_m", "direction", "sensor", "norm_ut", "log_time_ns", "recording"):
        assert column in placed.column_names, column
    direction = placed.column("direction").to_numpy()
    assert set(np.unique(direction)) == {-1, 1}
    runs = pq.ParquetDataset(world["dataset"] / "runs", partitioning="hive").read()
    assert len(set(runs.column("recording").to_pylist())) == world["recordings"]
    assert set(placed.column("recording").to_pylist()) == set(runs.column("recording").to_pylist())


def test_map_from_the_dataset_equals_map_from_the_recordings(world):
    maps = world["maps"]
    # The same runs, taken in the same order: the same bytes.
    for name in ["map.json", *sorted(p.name for p in maps["recordings"].glob("track-*.f32"))]:
        assert (maps["recordings"] / name).read_bytes() == (maps["placed"] / name).read_bytes(), name


@pytest.mark.parametrize("engine", ["duckdb", "datafusion", "spark"])
def test_sql_map_run_by_an_engine_gives_the_same_map_cell_for_cell(world, engine):
    d = world["dir"]
    out = d / f"cells-{engine}"
    if engine == "spark":
        cells = spark_cells(world["dataset"], out)
    else:
        run_sql = {"duckdb": duckdb_cells, "datafusion": datafusion_cells}[engine]
        cells = run_sql(world["dataset"], d / f"cells-{engine}.parquet")
    map_dir = d / f"map-{engine}"
    run(ANALYZE, "map", "--cells", cells, "--tracks", world["tracks"], "-o", map_dir, "--quiet")
    # Within float rounding: the map's cells are f32, and map.rs keeps the runs' profiles
    # as f32 where the SQL keeps doubles.
    compared = assert_same_map(world["maps"]["recordings"], map_dir, tol_ut=2e-4)
    assert compared > 100_000
    # The co-registration moved runs in the tunnel: the map there is not the plain mean
    # (so the equality above checks the SQL's alignment too).
    info, _ = read_map(map_dir)
    sigma = info["tracks"][0]["placement_sigma_m"]
    assert max(sigma) > 0.05, max(sigma)

    # The tracker gives the same rows on it as on the map from the recordings.
    rows = {}
    for name, folder in (("recordings", world["maps"]["recordings"]), (engine, map_dir)):
        out_dir = d / f"track-{engine}-{name}"
        run(ANALYZE, "track", world["test"], "--map", folder, "-o", out_dir, "--quiet")
        rows[name] = list(csv.DictReader(open(out_dir / "track.csv")))
    a, b = rows["recordings"], rows[engine]
    assert len(a) == len(b) > 100
    same_track = sum(x["track_id"] == y["track_id"] and x["status"] == y["status"] for x, y in zip(a, b))
    assert same_track == len(a)
    moved = max(abs(float(x["along_m"] or 0) - float(y["along_m"] or 0)) for x, y in zip(a, b))
    assert moved < 0.01, moved


def test_a_cells_file_of_another_kind_is_a_one_line_error(world, tmp_path):
    bad = tmp_path / "bad.parquet"
    pq.write_table(pa.table({"kind": ["tile"], "track_id": ["A"]}), bad)
    result = subprocess.run([ANALYZE, "map", "--cells", bad, "--tracks", world["tracks"],
                             "-o", tmp_path / "m"], capture_output=True, text=True)
    assert result.returncode != 0
    assert len(result.stderr.strip().splitlines()) == 1, result.stderr
    assert "bad.parquet" in result.stderr
    assert not (tmp_path / "m").exists()
