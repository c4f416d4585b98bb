"""Our copies of foxglove.LocationFix and foxglove.Log are Foxglove's published schemas."""

import json
import subprocess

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
