"""A plain implementation of the thesis's localization benchmark (§2.3.3, §4.2), written from
its description with numpy and scipy alone, as a yardstick for `msas-analyze localize`.

Per run (the passages `localize` found, from its runs.csv): the distance travelled by
integrating the GNSS speed over ground (trapezoids), each sensor's norm averaged on a 0.1 m grid
of that distance (empty cells interpolated), the run's distance scaled to the reference run's
length, a 2nd-order Butterworth band-pass of 5-25 m periods applied forwards and backwards
(`scipy.signal.butter` + `sosfiltfilt`), and for every position the L1 argmin of the window
ending there over the reference run. The positions are `localize`'s: `positions` per run,
spread evenly from the end of the longest window to the end of the run.

Run as a script it prints the accuracy table of one recording:

    python interop/plain_localize.py REC.mcap LOC_DIR [--lengths 5,10,15] [--thresholds 2.5,4]
"""

import argparse
import csv
import json
import pathlib

import numpy as np
from mcap.reader import make_reader
from scipy.signal import butter, sosfiltfilt

STEP_M = 0.1
BAND_M = (5.0, 25.0)


def read(mcap_path, sensors=None):
    """The GNSS speeds (t_s, m/s) and the magnetometers' (t_s, norm µT) by sensor key: every
    one, or those in `sensors`."""
    speeds, norms = [], {}
    with open(mcap_path, "rb") as f:
        reader = make_reader(f)
        topics = None
        if sensors is not None:
            topics = ["/gnss/velocity"] + [f"/msas/{s}" for s in sorted(sensors)]
        for _, channel, message in reader.iter_messages(topics=topics):
            topic = channel.topic
            if topic == "/gnss/velocity":
                speeds.append((message.log_time / 1e9, json.loads(message.data)["speed_mps"]))
            elif topic.startswith("/msas/") and topic.endswith(("/pni", "/kmx")):
                norm = json.loads(message.data)["norm"]
                norms.setdefault(topic[len("/msas/"):], []).append((message.log_time / 1e9, norm))
    return np.array(speeds), {k: np.array(v) for k, v in norms.items()}


def distance(speeds, t_s):
    """Distance travelled since the first speed at times `t_s`: the trapezoidal integral of the
    speed, linear between the speeds."""
    t, v = speeds[:, 0], speeds[:, 1]
    d = np.concatenate([[0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) * np.diff(t))])
    return np.interp(t_s, t, d)


def resample(samples, speeds, start_s, end_s, scale):
    """A sensor's norms in one run on the 0.1 m grid of its scaled GNSS distance."""
    inside = (samples[:, 0] >= start_s) & (samples[:, 0] <= end_s)
    t, norm = samples[inside, 0], samples[inside, 1]
    d0, d1 = distance(speeds, np.array([start_s, end_s]))
    s = (distance(speeds, t) - d0) * scale
    n = int(np.floor((d1 - d0) * scale / STEP_M)) + 1
    cell = np.rint(s / STEP_M).astype(int)
    ok = (cell >= 0) & (cell < n)
    total = np.bincount(cell[ok], weights=norm[ok], minlength=n)
    count = np.bincount(cell[ok], minlength=n)
    known = np.flatnonzero(count)
    return np.interp(np.arange(n), known, total[known] / count[known])


def band_pass(signal):
    sos = butter(2, [1.0 / BAND_M[1], 1.0 / BAND_M[0]], btype="bandpass", fs=1.0 / STEP_M,
                 output="sos")
    return sosfiltfilt(sos, signal)


def l1_argmin(query, reference):
    """End index of the reference window closest to `query` in L1."""
    windows = np.lib.stride_tricks.sliding_window_view(reference, len(query))
    return int(np.argmin(np.abs(windows - query).sum(axis=1))) + len(query) - 1


def benchmark(mcap_path, runs, reference_run, lengths_m, positions=100, sensors=None):
    """Per sensor (every one, or those in `sensors`) and length, the errors (m) of every run's
    estimates: `runs` are (number, start_s, end_s, length_m) as in runs.csv."""
    speeds, norms = read(mcap_path, sensors)
    ref = next(r for r in runs if r[0] == reference_run)
    signatures = {}
    for number, start_s, end_s, length_m in runs:
        scale = ref[3] / length_m
        signatures[number] = {k: band_pass(resample(v, speeds, start_s, end_s, scale))
                              for k, v in norms.items()}
    errors = {}
    longest = int(round(max(lengths_m) / STEP_M))
    for number, _, _, _ in runs:
        if number == reference_run:
            continue
        for sensor, signature in signatures[number].items():
            reference = signatures[reference_run][sensor]
            last = len(signature) - 1
            for length in lengths_m:
                n = int(round(length / STEP_M))
                for p in np.linspace(longest - 1, last, positions):
                    end = int(round(p))
                    estimate = l1_argmin(signature[end - n + 1:end + 1], reference)
                    errors.setdefault((sensor, length), []).append((estimate - end) * STEP_M)
    return errors


def read_runs(loc_dir):
    with open(pathlib.Path(loc_dir) / "runs.csv") as f:
        return [(int(r["run"]), float(r["start_unix_s"]), float(r["end_unix_s"]), float(r["length_m"]))
                for r in csv.DictReader(f)]


def accuracy(errors, length, threshold, sensors=None):
    """Share of the estimates of `length` (every sensor, or those given) within `threshold`."""
    pooled = np.concatenate([np.asarray(e) for (s, l), e in errors.items()
                             if l == length and (sensors is None or s in sensors)])
    return float(np.mean(np.abs(pooled) <= threshold + 1e-9))


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("mcap")
    parser.add_argument("loc_dir", help="a `localize` output folder (its runs.csv)")
    parser.add_argument("--reference-run", type=int, default=1)
    parser.add_argument("--lengths", default="5,10,15")
    parser.add_argument("--thresholds", default="2.5,4")
    parser.add_argument("--positions", type=int, default=100)
    args = parser.parse_args()
    lengths = [float(x) for x in args.lengths.split(",")]
    thresholds = [float(x) for x in args.thresholds.split(",")]
    errors = benchmark(args.mcap, read_runs(args.loc_dir), args.reference_run, lengths, args.positions)
    for threshold in thresholds:
        print(f"within {threshold} m: " + "  ".join(
            f"{length:g} m {accuracy(errors, length, threshold):.3f}" for length in lengths))


if __name__ == "__main__":
    main()
