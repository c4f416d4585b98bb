"""The committed filter golden file is what scipy.signal gives today (the Rust tests compare
the filter module with that file)."""

import json
import subprocess
import sys

import numpy as np

from conftest import ROOT


def test_golden_file_is_current_scipy_output(tmp_path):
    fresh = tmp_path / "golden.json"
    subprocess.run([sys.executable, str(ROOT / "interop" / "make_filter_golden.py"), str(fresh)], check=True)
    ours = json.loads((ROOT / "testdata" / "filters" / "golden.json").read_text())
    theirs = json.loads(fresh.read_text())
    assert np.allclose(ours["x"], theirs["x"], rtol=0, atol=0)
    assert len(ours["cases"]) == len(theirs["cases"])
    for a, b in zip(ours["cases"], theirs["cases"]):
        assert {k: v for k, v in a.items() if k not in ("sos", "filtfilt")} == {
            k: v for k, v in b.items() if k not in ("sos", "filtfilt")
        }
        assert np.allclose(a["sos"], b["sos"], rtol=1e-12, atol=1e-15), a["kind"]
        assert np.allclose(a["filtfilt"], b["filtfilt"], rtol=1e-12, atol=1e-12), a["kind"]
    assert len(ours["orders"]) == len(theirs["orders"])
    for a, b in zip(ours["orders"], theirs["orders"]):
        assert {k: v for k, v in a.items() if k not in ("sos", "wn")} == {
            k: v for k, v in b.items() if k not in ("sos", "wn")
        }
        assert np.allclose(a["wn"], b["wn"], rtol=1e-12, atol=0)
        assert np.allclose(a["sos"], b["sos"], rtol=1e-12, atol=1e-15), a["band"]
    for a, b in zip(ours["welch"], theirs["welch"]):
        assert a["nperseg"] == b["nperseg"]
        assert np.allclose(a["psd"], b["psd"], rtol=1e-12, atol=0)
    assert len(ours["firwin"]) == len(theirs["firwin"])
    for a, b in zip(ours["firwin"], theirs["firwin"]):
        assert (a["numtaps"], a["cutoff"]) == (b["numtaps"], b["cutoff"])
        assert np.allclose(a["taps"], b["taps"], rtol=1e-12, atol=1e-15), a["numtaps"]
        assert np.allclose(a["lfilter"], b["lfilter"], rtol=1e-12, atol=1e-12), a["numtaps"]
