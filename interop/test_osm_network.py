"""`msas-analyze network --osm` on OpenStreetMap files the test writes as OSM XML and Debian's
osmium-tool (an independent writer) converts to PBF: a station throat with switches 20 m
apart, a double track with a crossover, a line that crosses both on a bridge (no shared node,
no junction), ways that meet end to end without a switch, and things that are not railway
lines. The lines must be the stretches between switches, each end that is a switch on
another line's node, and the bridge must join nothing."""

import json
import math
import shutil
import subprocess

import pytest

from conftest import ANALYZE

OSMIUM = shutil.which("osmium")
pytestmark = pytest.mark.skipif(OSMIUM is None, reason="no osmium (cargo xtask interop installs osmium-tool)")

LAT0, LON0 = 48.0, 11.0
M_PER_DEG_LAT = 111_320.0
M_PER_DEG_LON = 111_320.0 * math.cos(math.radians(LAT0))


def latlon(x, y):
    return LAT0 + y / M_PER_DEG_LAT, LON0 + x / M_PER_DEG_LON


class Osm:
    def __init__(self):
        self.nodes, self.ways = {}, []

    def node(self, id, x, y, **tags):
        self.nodes[id] = (x, y, tags)
        return id

    def way(self, id, nodes, **tags):
        self.ways.append((id, nodes, tags))

    def xml(self):
        out = ["<?xml version='1.0' encoding='UTF-8'?>", '<osm version="0.6" generator="msas-test">']
        for id, (x, y, tags) in sorted(self.nodes.items()):
            lat, lon = latlon(x, y)
            body = "".join(f'<tag k="{k}" v="{v}"/>' for k, v in tags.items())
            out.append(f'<node id="{id}" version="1" lat="{lat:.8f}" lon="{lon:.8f}">{body}</node>')
        for id, nodes, tags in self.ways:
            body = "".join(f'<nd ref="{n}"/>' for n in nodes)
            body += "".join(f'<tag k="{k}" v="{v}"/>' for k, v in tags.items())
            out.append(f'<way id="{id}" version="1">{body}</way>')
        out.append("</osm>")
        return "\n".join(out) + "\n"


def region():
    osm = Osm()
    # A station throat: main line 100 (0-600 m, y = 0); a switch at 200 m (tagged) to siding
    # 101, which has a switch of its own 20 m on (at 220 m) to siding 102.
    main = [osm.node(1000 + i, x, 0.0) for i, x in enumerate([0, 100, 150, 250, 400, 600])]
    sw1 = osm.node(1100, 200.0, 0.0, railway="switch")
    main.insert(3, sw1)
    osm.way(100, main, railway="rail", name="Station line", ref="S1")
    sw2 = osm.node(1101, 220.0, 0.6, railway="switch")
    s1 = [sw1, sw2, osm.node(1102, 250.0, 4.5), osm.node(1103, 500.0, 4.5)]
    osm.way(101, s1, railway="rail", name="Station line")
    osm.way(102, [sw2, osm.node(1104, 260.0, 9.0), osm.node(1105, 500.0, 9.0)], railway="rail")
    # A double track 200 m to the north: A (y = 200) as two ways meeting end to end at 150 m
    # (no switch there), B (y = 204.5); a crossover 103 from A at 300 m to B at 340 m.
    a = [osm.node(2000 + i, x, 200.0) for i, x in enumerate([0, 150, 300, 450, 600])]
    osm.way(200, a[:2], railway="rail", name="Double track")
    osm.way(201, a[1:], railway="rail", name="Double track")
    b = [osm.node(3000 + i, x, 204.5) for i, x in enumerate([0, 200, 340, 600])]
    osm.way(300, b, railway="rail", name="Double track")
    osm.way(103, [a[2], b[2]], railway="rail", service="crossover")
    # A line that crosses both tracks on a bridge at x = 100: its own nodes, one of them right
    # above track A, none shared.
    bridge = [osm.node(4000, 100.0, 150.0), osm.node(4001, 100.0, 200.0), osm.node(4002, 100.0, 260.0)]
    osm.way(400, bridge, railway="rail", bridge="yes", layer="1", name="Branch")
    # Not railway lines: a road over the station and an abandoned track.
    osm.way(500, [osm.node(5000, 50.0, -20.0), osm.node(5001, 50.0, 20.0)], highway="primary")
    osm.way(501, [osm.node(5002, 0.0, 300.0), osm.node(5003, 300.0, 300.0)], railway="abandoned")
    return osm


def to_pbf(osm, d, name):
    xml = d / f"{name}.osm"
    xml.write_text(osm.xml())
    pbf = d / f"{name}.osm.pbf"
    subprocess.run([OSMIUM, "cat", str(xml), "-o", str(pbf), "--overwrite"], check=True, capture_output=True)
    return pbf


def network(pbf, out, *args):
    return subprocess.run([ANALYZE, "network", "--osm", str(pbf), "-o", str(out), *args],
                          capture_output=True, text=True)


def test_railway_ways_become_the_stretches_between_switches(tmp_path):
    osm = region()
    pbf = to_pbf(osm, tmp_path, "region")
    out = tmp_path / "tracks.geojson"
    run = network(pbf, out)
    assert run.returncode == 0, run.stderr
    doc = json.loads(out.read_text())
    assert doc["type"] == "FeatureCollection"
    lines = {f["properties"]["id"]: f for f in doc["features"]}
    assert set(lines) == {
        # The station throat: the main line cut at its switch, the first siding at its own.
        "w100:1", "w100:2", "w101:1", "w101:2", "w102",
        # The double track: A's two ways joined, then cut at the crossover; B cut there too.
        "w200+w201:1", "w201:2", "w300:1", "w300:2", "w103",
        # The bridge: one line, and A and B are not cut beneath it.
        "w400",
    }
    assert all(f["geometry"]["type"] == "LineString" for f in doc["features"])
    assert lines["w100:1"]["properties"] == {"id": "w100:1", "osm_ref": "S1", "name": "Station line"}
    assert lines["w400"]["properties"]["name"] == "Branch"

    def xy(coordinate):
        lon, lat = coordinate
        return ((lon - LON0) * M_PER_DEG_LON, (lat - LAT0) * M_PER_DEG_LAT)

    def ends(id):
        c = lines[id]["geometry"]["coordinates"]
        return [xy(c[0]), xy(c[-1])]

    def near(p, q, m=0.05):
        return math.dist(p, q) <= m

    # The switches 20 m apart in the throat: w101:1 runs from the first to the second.
    first, second = ends("w101:1")
    assert near(first, (200.0, 0.0)) and near(second, (220.0, 0.6))
    assert math.dist(first, second) < 30.0
    for id in ("w100:1", "w100:2"):
        assert any(near(e, (200.0, 0.0)) for e in ends(id)), id
    for id in ("w101:2", "w102"):
        assert near(ends(id)[0], (220.0, 0.6)), id
    # The crossover joins A at 300 m and B at 340 m, where both are cut.
    assert [tuple(round(v, 1) for v in e) for e in ends("w103")] == [(300.0, 200.0), (340.0, 204.5)]
    assert near(ends("w200+w201:1")[1], (300.0, 200.0)) and near(ends("w300:1")[1], (340.0, 204.5))
    # A's line keeps the node where its two ways met (150 m), inside it.
    assert [round(xy(c)[0]) for c in lines["w200+w201:1"]["geometry"]["coordinates"]] == [0, 150, 300]
    # The bridge passes over A at (100, 200) and no line ends within 1 m of it.
    assert near(xy(lines["w400"]["geometry"]["coordinates"][1]), (100.0, 200.0))
    all_ends = [e for id in lines for e in ends(id)]
    assert not any(math.dist(e, (100.0, 200.0)) < 1.0 for e in all_ends)
    assert not any(near(e, (100.0, 150.0), 1.0) for id in lines if id != "w400" for e in ends(id))
    # The summary: lines, kilometres, switches.
    assert "ways → 11 lines" in run.stdout, run.stdout
    assert "4 switches" in run.stdout, run.stdout

    # The box around the double track keeps its lines (and the bridge, which has a node in it).
    boxed = tmp_path / "double.geojson"
    lat_s, lon_w = latlon(-10.0, 190.0)
    lat_n, lon_e = latlon(610.0, 210.0)
    run = network(pbf, boxed, "--bbox", f"{lon_w},{lat_s},{lon_e},{lat_n}")
    assert run.returncode == 0, run.stderr
    ids = {f["properties"]["id"] for f in json.loads(boxed.read_text())["features"]}
    assert ids == {"w200+w201:1", "w201:2", "w300:1", "w300:2", "w103", "w400"}

    # The output is not overwritten without --force, and is with it.
    before = out.read_text()
    again = network(pbf, out)
    assert again.returncode == 1 and "already exists" in again.stderr and len(again.stderr.splitlines()) == 1
    assert out.read_text() == before
    assert network(pbf, out, "--force").returncode == 0


def test_a_file_without_railways_or_not_osm_is_one_line_and_writes_nothing(tmp_path):
    osm = Osm()
    osm.way(1, [osm.node(1, 0.0, 0.0), osm.node(2, 10.0, 0.0)], highway="residential")
    pbf = to_pbf(osm, tmp_path, "roads")
    out = tmp_path / "tracks.geojson"
    run = network(pbf, out)
    assert run.returncode == 1
    assert len(run.stderr.strip().splitlines()) == 1 and "no railway=rail way" in run.stderr, run.stderr
    assert not out.exists()
    text = tmp_path / "notes.osm.pbf"
    text.write_text("not a PBF file\n")
    run = network(text, out)
    assert run.returncode == 1
    assert len(run.stderr.strip().splitlines()) == 1 and "OpenStreetMap PBF" in run.stderr, run.stderr
    assert not out.exists()
    run = network(pbf, out, "--bbox", "11,48,10,49")
    assert run.returncode == 2 or (run.returncode == 1 and "--bbox" in run.stderr), run.stderr
