"""Every analysis's report.html in a real browser: headless Chromium (Debian's package, which
`cargo xtask interop` installs) loads the page offline, takes a screenshot, logs no console
error, and the figures are drawn at a useful size (measured on the pixels)."""

import os
import pathlib
import shutil
import subprocess

import pytest
from PIL import Image

from conftest import ROOT, record

SIM = os.environ.get("MSAS_SIM", str(ROOT / "target" / "debug" / "msas-sim"))
ANALYZE = os.environ.get("MSAS_ANALYZE", str(ROOT / "target" / "debug" / "msas-analyze"))
CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")

# The charts' first colours (core::plot's palette): blue, orange, green.
PALETTE = [(0x1F, 0x77, 0xB4), (0xFF, 0x7F, 0x0E), (0x2C, 0xA0, 0x2C)]


def screenshot(page: pathlib.Path, png: pathlib.Path) -> str:
    """Loads `page` offline in headless Chromium; returns what the browser logged."""
    done = subprocess.run(
        [CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--hide-scrollbars",
         "--enable-logging=stderr", "--v=0", "--window-size=1200,6000",
         f"--screenshot={png}", page.resolve().as_uri()],
        capture_output=True, text=True, timeout=120,
    )
    assert done.returncode == 0, done.stderr
    return done.stderr


def coloured_box(png: pathlib.Path):
    """The bounding box of the pixels in the charts' colours."""
    image = Image.open(png).convert("RGB")
    width, height = image.size
    pixels = image.load()
    xs, ys = [], []
    for y in range(0, height, 2):
        for x in range(0, width, 2):
            r, g, b = pixels[x, y]
            if any(abs(r - p[0]) + abs(g - p[1]) + abs(b - p[2]) < 40 for p in PALETTE):
                xs.append(x)
                ys.append(y)
    if not xs:
        return None
    return min(xs), min(ys), max(xs), max(ys), len(xs)


@pytest.fixture(scope="module")
def reports(tmp_path_factory):
    d = tmp_path_factory.mktemp("reports")
    sim = ROOT / "testdata" / "sim"
    pages = {}
    cal = record(sim / "calibration" / "capture.txt", d / "cal.mcap")
    subprocess.run([ANALYZE, "calibrate", str(cal), "--reference", str(sim / "calibration" / "poses.csv"),
                    "-o", str(d / "cal" / "calibration.json"), "-q"], check=True, capture_output=True)
    pages["calibrate"] = d / "cal" / "calibration-report.html"
    station = record(sim / "station" / "capture.txt", d / "station.mcap")
    subprocess.run([ANALYZE, "neighbor-train", str(station), "-o", str(d / "trains"), "-q"],
                   check=True, capture_output=True)
    pages["neighbor-train"] = d / "trains" / "report.html"
    drive_dir = d / "drive"
    out = subprocess.run([SIM, "drive", "--runs", "2", "--length-m", "80", "-o", str(drive_dir)],
                         check=True, capture_output=True, text=True).stderr
    route = out.split("route start ")[1].split(" (")[0]
    start, end = route.split(" end ")
    drive = record(drive_dir / "capture.txt", d / "drive.mcap")
    subprocess.run([ANALYZE, "localize", str(drive), "--start", start, "--end", end, "--lengths", "10,20",
                    "-o", str(d / "loc"), "-q"], check=True, capture_output=True)
    pages["localize"] = d / "loc" / "report.html"
    # track: a small network, mapped from one survey run, a test run tracked on it.
    net = d / "net"
    subprocess.run([SIM, "network", "--length-m", "800", "--switch-m", "300", "--tunnel-m", "200,600",
                    "--survey-runs", "1", "--test-runs", "1", "-o", str(net), "--quiet"],
                   check=True, capture_output=True)
    survey = record(net / "survey-01" / "capture.txt", d / "survey.mcap")
    test = record(net / "test-01" / "capture.txt", d / "test.mcap")
    subprocess.run([ANALYZE, "map", str(survey), "--tracks", str(net / "tracks.geojson"),
                    "-o", str(d / "map"), "-q"], check=True, capture_output=True)
    subprocess.run([ANALYZE, "track", str(test), "--map", str(d / "map"), "-o", str(d / "track"), "-q"],
                   check=True, capture_output=True)
    pages["track"] = d / "track" / "report.html"
    return pages


@pytest.mark.skipif(CHROMIUM is None, reason="no Chromium (cargo xtask interop installs it)")
@pytest.mark.parametrize("command", ["calibrate", "neighbor-train", "localize", "track"])
def test_the_report_renders_in_chromium_with_its_figures(reports, command, tmp_path):
    page = reports[command]
    assert page.exists(), page
    html = page.read_text()
    assert "<script" not in html and "http://" not in html.replace("http://www.w3.org", "")
    png = tmp_path / f"{command}.png"
    log = screenshot(page, png)
    errors = [line for line in log.splitlines()
              if "CONSOLE" in line or "Uncaught" in line or "Failed to load" in line]
    assert not errors, errors
    box = coloured_box(png)
    assert box is not None, "no chart colour on the page"
    x0, y0, x1, y1, count = box
    # The figures span most of the page's width and a good part of its height.
    assert x1 - x0 > 500, box
    assert y1 - y0 > 400, box
    assert count > 300, box
