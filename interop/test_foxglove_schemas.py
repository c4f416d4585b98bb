"""Our copies of foxglove.LocationFix and foxglove.Log are Foxglove's published schemas, and
every schema a recording or track.mcap carries is one Foxglove can read for its panels."""

import json
import subprocess

from mcap.reader import make_reader

from conftest import NODE_DIR, ROOT


def published(*names):
    out = subprocess.run(
        ["node", str(NODE_DIR / "export_foxglove_schemas.mjs"), *names],
        check=True, capture_output=True, text=True, cwd=NODE_DIR,
    )
    return json.loads(out.stdout)


def test_location_fix_and_log_match_field_for_field():
    theirs = published("LocationFix", "Log")
    for name in ("LocationFix", "Log"):
        ours = json.loads((ROOT / "schemas" / f"foxglove.{name}.json").read_text())
        assert ours == theirs[name], name
        assert ours["title"] == f"foxglove.{name}"


def foxglove_takes(schema: dict, where: str) -> list:
    """What Foxglove's JSON Schema support (parseJsonSchema of Foxglove Studio's mcap-support,
    which Lichtblick keeps) refuses in `schema`: an object whose every property has one `type`
    (boolean, string with no or base64 encoding, number, integer, object, array of those) or a
    `oneOf` of numeric constants. One refusal and the channel is not shown at all."""
    if schema.get("type") != "object":
        return [f"{where}: not an object ({schema.get('type')!r})"]
    refused = []
    for name, field in schema.get("properties", {}).items():
        at = f"{where}.{name}"
        if "oneOf" in field:
            if not all(isinstance(a.get("const"), (int, float)) and not isinstance(a.get("const"), bool)
                       for a in field["oneOf"]):
                refused.append(f"{at}: oneOf of anything but numeric constants")
            continue
        kind = field.get("type")
        if kind == "object":
            refused += foxglove_takes(field, at)
        elif kind == "array":
            item = field.get("items", {})
            if item.get("type") == "object":
                refused += foxglove_takes(item, f"{at}[]")
            elif item.get("type") not in ("boolean", "string", "number", "integer"):
                refused.append(f"{at}[]: item type {item.get('type')!r}")
        elif kind == "string":
            if field.get("contentEncoding") not in (None, "base64"):
                refused.append(f"{at}: contentEncoding {field['contentEncoding']!r}")
        elif kind not in ("boolean", "number", "integer"):
            refused.append(f"{at}: type {kind!r} (one of boolean, string, number, integer, object, array)")
    return refused


def test_every_schema_a_file_carries_is_one_foxglove_reads(sample_recording):
    carried = {}
    with open(sample_recording, "rb") as f:
        for schema in make_reader(f).get_summary().schemas.values():
            carried[schema.name] = json.loads(schema.data)
    # The tracker's (track.mcap) and the IMU's, which the test pattern's recording may lack.
    for name in ("msas.TrackEstimate", "msas.Imu", "msas.GnssVelocity"):
        carried.setdefault(name, json.loads((ROOT / "schemas" / f"{name}.json").read_text()))
    assert {"msas.MagneticField", "msas.Imu", "foxglove.LocationFix", "msas.GnssVelocity"} <= set(carried)
    refused = [r for name, schema in carried.items() for r in foxglove_takes(schema, name)]
    assert refused == []


def test_the_rules_refuse_what_foxglove_refuses():
    nullable = {"type": "object", "properties": {"gyro": {"oneOf": [{"type": "null"}, {"type": "object"}]},
                                                 "course": {"type": ["number", "null"]}}}
    assert len(foxglove_takes(nullable, "m")) == 2
