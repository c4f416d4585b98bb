"""The calibration's least squares equals numpy's lstsq on the same averaged data."""

import json
import os
import pathlib
import subprocess

import numpy as np
import pytest

from conftest import ROOT, record

SIM = os.environ.get("MSAS_SIM", str(ROOT / "target" / "debug" / "msas-sim"))
ANALYZE = os.environ.get("MSAS_ANALYZE", str(ROOT / "target" / "debug" / "msas-analyze"))


@pytest.fixture(scope="module")
def calibration(tmp_path_factory) -> dict:
    d = tmp_path_factory.mktemp("calibration")
    subprocess.run(
        [SIM, "calibration", "--poses", "12", "--still-s", "1", "--turn-s", "0.5", "--seed", "3", "-o", str(d)],
        check=True, capture_output=True,
    )
    mcap = record(d / "capture.txt", d / "calibration.mcap")
    out = d / "calibration.json"
    subprocess.run(
        [ANALYZE, "calibrate", str(mcap), "--reference", str(d / "poses.csv"), "-o", str(out), "--quiet"],
        check=True, capture_output=True,
    )
    return json.loads(out.read_text())


def test_every_sensor_equals_numpy_lstsq(calibration):
    poses = calibration["poses"]
    assert len(calibration["sensors"]) == 22
    for key, sensor in calibration["sensors"].items():
        means = np.array(sensor["pose_means_ut"])
        reference = np.array([poses[i]["reference_ut"] for i in sensor["pose_indices"]])
        design = np.hstack([means, np.ones((len(means), 1))])
        theta, *_ = np.linalg.lstsq(design, reference, rcond=None)
        a_numpy, b_numpy = theta[:3].T, theta[3]
        a, b = np.array(sensor["A"]), np.array(sensor["b"])
        assert np.allclose(a, a_numpy, rtol=1e-9, atol=1e-12), key
        # Offsets can be small; compare relative to the size of the fitted field.
        assert np.allclose(b, b_numpy, rtol=1e-9, atol=1e-9 * 48.0), key
        # The statistics in the file follow from A and b.
        corrected = means @ a.T + b
        errors = np.linalg.norm(corrected, axis=1) - np.linalg.norm(reference, axis=1)
        assert abs(np.max(np.abs(errors)) - sensor["norm_error_after_max_ut"]) < 1e-9
