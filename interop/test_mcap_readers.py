"""Our MCAP files, read by the official Python and TypeScript readers."""

import collections
import json
import subprocess

import jsonschema
from mcap.reader import NonSeekingReader, make_reader

from conftest import NODE_DIR, ROOT


def test_python_reader_validates_crcs_and_the_summary_matches_the_messages(recording):
    counted = collections.Counter()
    times = []
    with open(recording, "rb") as f:
        # The linear reader checks every chunk CRC and the data section CRC.
        for _schema, channel, message in NonSeekingReader(f, validate_crcs=True).iter_messages():
            counted[channel.id] += 1
            times.append(message.log_time)
    with open(recording, "rb") as f:
        reader = make_reader(f, validate_crcs=True)
        summary = reader.get_summary()
        stats = summary.statistics
        assert dict(counted) == dict(stats.channel_message_counts)
        assert sum(counted.values()) == stats.message_count
        assert min(times) == stats.message_start_time
        assert max(times) == stats.message_end_time
        assert stats.chunk_count == len(summary.chunk_indexes) > 0
        assert all(c.compression == "zstd" for c in summary.chunk_indexes)
        # The indexed reader, in log-time order, sees the same messages.
        indexed = collections.Counter(
            channel.id for _s, channel, _m in reader.iter_messages(log_time_order=True)
        )
        assert indexed == counted


def test_every_message_validates_against_the_schema_in_the_file(recording):
    validators = {}
    seen_schemas = set()
    with open(recording, "rb") as f:
        for schema, channel, message in make_reader(f).iter_messages():
            assert schema.encoding == "jsonschema"
            assert channel.message_encoding == "json"
            if schema.id not in validators:
                validators[schema.id] = jsonschema.Draft202012Validator(json.loads(schema.data))
            body = json.loads(message.data)
            validators[schema.id].validate(body)
            assert body["timestamp"]["sec"] * 10**9 + body["timestamp"]["nsec"] == message.log_time
            assert message.publish_time == message.log_time
            seen_schemas.add(schema.name)
    assert {"msas.MagneticField", "msas.Imu", "foxglove.LocationFix", "msas.GnssVelocity",
            "msas.NmeaSentence", "msas.RecorderDiagnostics"} <= seen_schemas


def test_the_schemas_in_the_file_are_the_committed_schema_files(sample_recording):
    with open(sample_recording, "rb") as f:
        summary = make_reader(f).get_summary()
    for schema in summary.schemas.values():
        committed = (ROOT / "schemas" / f"{schema.name}.json").read_bytes()
        assert schema.data == committed, schema.name


def test_metadata_holds_the_array_and_the_recording(faulty_recording):
    with open(faulty_recording, "rb") as f:
        metadata = {m.name: m.metadata for m in make_reader(f).iter_metadata()}
    array = json.loads(metadata["msas.array"]["json"])
    assert array == json.loads((ROOT / "schemas" / "array.default.json").read_text())
    recording = metadata["msas.recording"]
    assert recording["time_base"] == "utc"
    assert recording["recorder_version"].startswith("msas-record ")
    assert int(recording["lines_rejected"]) > 0
    assert int(recording["raw.controller"]) == 1
    assert int(recording["raw.extended"]) == 1


def test_typescript_reader_reads_every_message(recording):
    out = subprocess.run(
        ["node", str(NODE_DIR / "read_mcap.mjs"), str(recording)],
        check=True, capture_output=True, text=True, cwd=NODE_DIR,
    )
    result = json.loads(out.stdout)
    assert result["counted"] == result["summary"]
    assert result["ordered"]
    assert result["library"].startswith("msas-record ")
    with open(recording, "rb") as f:
        stats = make_reader(f).get_summary().statistics
    assert sum(result["counted"].values()) == stats.message_count
