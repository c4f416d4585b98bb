"""Writes testdata/filters/golden.json: scipy.signal's filters for a table of cases.

The Rust filter module is tested against this file (cargo test), and the interoperability
tests run this script again and check that the committed file is what scipy gives today.
Usage: python make_filter_golden.py OUT.json
"""

import json
import sys

import numpy as np
from scipy import signal

FS = 200.0
CASES = [
    {"kind": "butter", "order": 1, "band": "lowpass", "edges": [10.0]},
    {"kind": "butter", "order": 4, "band": "lowpass", "edges": [5.0]},
    {"kind": "butter", "order": 5, "band": "highpass", "edges": [1.0]},
    {"kind": "butter", "order": 3, "band": "bandpass", "edges": [1.0, 5.0]},
    {"kind": "butter", "order": 4, "band": "bandstop", "edges": [15.7, 17.7]},
    {"kind": "cheby2", "order": 1, "band": "highpass", "edges": [1.0], "rs": 30.0},
    {"kind": "cheby2", "order": 4, "band": "lowpass", "edges": [5.0], "rs": 40.0},
    {"kind": "cheby2", "order": 5, "band": "lowpass", "edges": [20.0], "rs": 60.0},
    {"kind": "cheby2", "order": 4, "band": "highpass", "edges": [1.0], "rs": 40.0},
    {"kind": "cheby2", "order": 3, "band": "highpass", "edges": [2.5], "rs": 50.0},
    {"kind": "cheby2", "order": 4, "band": "bandpass", "edges": [1.0, 5.0], "rs": 40.0},
    {"kind": "cheby2", "order": 3, "band": "bandpass", "edges": [10.0, 30.0], "rs": 45.0},
    {"kind": "cheby2", "order": 4, "band": "bandstop", "edges": [15.7, 17.7], "rs": 40.0},
    {"kind": "cheby2", "order": 3, "band": "bandstop", "edges": [32.4, 34.4], "rs": 50.0},
    {"kind": "notch", "f0": 16.7, "q": 10.0},
    {"kind": "notch", "f0": 50.1, "q": 30.0},
]

# cheb2ord: the lowest Chebyshev II order for pass and stop edges, and its natural
# frequencies; the neighbouring-train chain's designs among them.
ORDERS = [
    {"band": "highpass", "wp": 1.0, "ws": 0.5, "gpass": 1.0, "gstop": 40.0},
    {"band": "lowpass", "wp": 5.0, "ws": 7.0, "gpass": 1.0, "gstop": 40.0},
    {"band": "lowpass", "wp": 20.0, "ws": 30.0, "gpass": 0.5, "gstop": 60.0},
    {"band": "highpass", "wp": 2.5, "ws": 2.0, "gpass": 3.0, "gstop": 30.0},
    {"band": "bandpass", "wp": [1.0, 5.0], "ws": [0.5, 7.0], "gpass": 1.0, "gstop": 40.0},
    {"band": "bandpass", "wp": [10.0, 30.0], "ws": [8.0, 36.0], "gpass": 1.0, "gstop": 45.0},
]


# firwin: the tracker's anti-alias low-pass and two others (Hamming window, unit gain at DC).
FIRWIN = [
    {"numtaps": 101, "cutoff": 7.0},
    {"numtaps": 31, "cutoff": 20.0},
    {"numtaps": 201, "cutoff": 2.5},
]


def design(case):
    if case["kind"] == "notch":
        b, a = signal.iirnotch(case["f0"], case["q"], fs=FS)
        return np.hstack([b, a]).reshape(1, 6)
    edges = case["edges"] if len(case["edges"]) == 2 else case["edges"][0]
    if case["kind"] == "butter":
        return signal.butter(case["order"], edges, btype=case["band"], fs=FS, output="sos")
    return signal.cheby2(case["order"], case["rs"], edges, btype=case["band"], fs=FS, output="sos")


def main(out):
    n = np.arange(2000)
    x = (np.sin(2 * np.pi * 2.0 * n / FS) + 0.5 * np.sin(2 * np.pi * 16.7 * n / FS)
         + 0.2 * np.sin(2 * np.pi * 40.0 * n / FS) + 0.01 * n / FS)
    cases = []
    for case in CASES:
        sos = design(case)
        cases.append({**case, "sos": sos.tolist(), "filtfilt": signal.sosfiltfilt(sos, x).tolist()})
    orders = []
    for case in ORDERS:
        order, wn = signal.cheb2ord(case["wp"], case["ws"], case["gpass"], case["gstop"], fs=FS)
        sos = signal.cheby2(order, case["gstop"], wn, btype=case["band"], fs=FS, output="sos")
        orders.append({**case, "order": int(order), "wn": np.atleast_1d(wn).tolist(), "sos": sos.tolist()})
    welch = []
    for nperseg in (256, 400):
        freqs, psd = signal.welch(x, fs=FS, nperseg=nperseg)
        welch.append({"nperseg": nperseg, "freqs": freqs.tolist(), "psd": psd.tolist()})
    firwin = []
    for case in FIRWIN:
        taps = signal.firwin(case["numtaps"], case["cutoff"], fs=FS)
        firwin.append({**case, "taps": taps.tolist(), "lfilter": signal.lfilter(taps, 1.0, x).tolist()})
    with open(out, "w") as f:
        json.dump({"fs": FS, "scipy": __import__("scipy").__version__, "x": x.tolist(), "cases": cases, "orders": orders, "welch": welch, "firwin": firwin}, f)
        f.write("\n")


if __name__ == "__main__":
    main(sys.argv[1])
