"""`msas-analyze localize` against a plain implementation of the thesis's method with scipy
(interop/plain_localize.py: GNSS distance, 0.1 m grid, runs scaled to the reference's length,
2nd-order Butterworth band-pass forwards and backwards, L1 argmin), on the same runs and the
same positions: on short routes walked at 0.5-0.9 m/s with one sensor, and on the default
drive. `localize`'s l1-single must be at least as accurate, to 0.02, at 5, 10 and 15 m."""

import csv
import subprocess

import numpy as np

import plain_localize
from conftest import ANALYZE, SIM, record

LENGTHS = [5.0, 10.0, 15.0]
THRESHOLDS = [0.5, 1.0, 2.5]
TOLERANCE = 0.02

# Short routes walked at 0.5-0.9 m/s with one PNI, six worlds (seed, route length m, sensor),
# pooled: one world's 900 estimates per length are too few and too correlated to compare two
# methods to 0.02.
WALKS = [(1, 45, "e06/pni"), (2, 35, "e04/pni"), (3, 55, "e08/pni"), (4, 40, "e02/pni"),
         (5, 50, "e10/pni"), (6, 45, "e06/pni")]
# The default drive (car, 360 m, every sensor), compared on three elements of both families.
DRIVE_SENSORS = {f"e{e:02}/{f}" for e in (3, 6, 9) for f in ("pni", "kmx")}


def localize_accuracy(estimates_csv, sensors, length, threshold):
    with open(estimates_csv) as f:
        errors = [float(r["error_m"]) for r in csv.DictReader(f)
                  if r["method"] == "l1-single" and r["sensor"] in sensors and float(r["length_m"]) == length]
    assert errors, (sensors, length)
    return float(np.mean(np.abs(errors) <= threshold + 1e-9))


def both_methods(sim_args, sensors, d):
    """(length, threshold) → (localize's l1-single, the plain method's) on one simulated world."""
    out = subprocess.run([SIM, "drive", *sim_args, "-o", str(d / "sim")], check=True, capture_output=True,
                         text=True).stderr
    start, end = out.split("route start ")[1].split(" (")[0].split(" end ")
    mcap = record(d / "sim" / "capture.txt", d / "drive.mcap")
    loc = d / "loc"
    subprocess.run([ANALYZE, "localize", str(mcap), "--start", start, "--end", end,
                    "--lengths", ",".join(f"{x:g}" for x in LENGTHS),
                    "--thresholds", ",".join(f"{x:g}" for x in THRESHOLDS), "-o", str(loc), "-q"],
                   check=True, capture_output=True)
    errors = plain_localize.benchmark(mcap, plain_localize.read_runs(loc), 1, LENGTHS, sensors=sensors)
    assert {s for s, _ in errors} == sensors
    return {(length, threshold): (localize_accuracy(loc / "estimates.csv", sensors, length, threshold),
                                  plain_localize.accuracy(errors, length, threshold, sensors))
            for length in LENGTHS for threshold in THRESHOLDS}


def assert_not_behind(name, figures):
    print("\n".join(f"{name} {l:g} m within {t:g} m: localize {o:.3f}, plain {p:.3f}"
                     for (l, t), (o, p) in figures.items()))
    behind = [(l, t, o, p) for (l, t), (o, p) in figures.items() if o < p - TOLERANCE]
    assert not behind, f"localize behind the plain method (length, threshold, ours, plain): {behind}"


def test_on_short_walked_routes_localize_is_as_accurate_as_the_plain_scipy_method(tmp_path):
    worlds = []
    for seed, length, sensor in WALKS:
        d = tmp_path / f"walk-{seed}"
        d.mkdir()
        args = ["--vehicle", "walk", "--length-m", str(length), "--sensors", sensor, "--seed", str(seed)]
        worlds.append(both_methods(args, {sensor}, d))
    pooled = {k: tuple(float(np.mean([w[k][i] for w in worlds])) for i in (0, 1)) for k in worlds[0]}
    # The yardstick works: it places most 15 m windows within 2.5 m, far above chance.
    assert pooled[(15.0, 2.5)][1] > 0.8
    assert_not_behind("walks", pooled)


def test_on_the_default_drive_localize_is_as_accurate_as_the_plain_scipy_method(tmp_path):
    figures = both_methods([], DRIVE_SENSORS, tmp_path)
    assert figures[(15.0, 2.5)][1] > 0.5
    assert_not_behind("default drive", figures)
