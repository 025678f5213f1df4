#!/usr/bin/env python3
"""Validates a manipulens session log with tools that did not write it.

* the Python `mcap` reader reads every record (summary present unless --unfinished);
* every protobuf message decodes with `mcap-protobuf-support` from the schema embedded in the
  file AND with the official `foxglove-schemas-protobuf` class of the same name;
* every JSON message parses strictly (no NaN/Infinity) and validates against its embedded JSON
  schema (`jsonschema`);
* `/frame/status` holds each frame exactly once, in order, and matches the end metadata.

Usage: validate_mcap.py LOG.mcap [--unfinished]; exits non-zero with a message on failure.
"""
import importlib
import json
import sys

import jsonschema
from mcap.reader import make_reader, NonSeekingReader
from mcap_protobuf.decoder import DecoderFactory


def strict_json(data: bytes):
    def bad(token):
        raise ValueError(f"non-finite number {token} in a JSON message")
    return json.loads(data, parse_constant=bad)


def main() -> int:
    path = sys.argv[1]
    unfinished = "--unfinished" in sys.argv
    counts, frames, end_meta = {}, [], {}
    decoders = DecoderFactory()
    with open(path, "rb") as f:
        reader = NonSeekingReader(f) if unfinished else make_reader(f)
        if not unfinished:
            summary = reader.get_summary()
            assert summary is not None, "finished log has a summary section"
            for m in reader.iter_metadata():
                if m.name == "manipulens.end":
                    end_meta = m.metadata
        for schema, channel, message in reader.iter_messages():
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            if schema.encoding == "protobuf":
                assert schema.name.startswith("foxglove."), schema.name
                decoded = decoders.decoder_for(channel.message_encoding, schema)(message.data)
                name = schema.name.split(".", 1)[1]
                cls = getattr(importlib.import_module(f"foxglove_schemas_protobuf.{name}_pb2"), name)
                official = cls()
                official.ParseFromString(message.data)
                assert official.SerializeToString(deterministic=True) == decoded.SerializeToString(deterministic=True), \
                    f"{channel.topic}: embedded and official schema disagree"
                if hasattr(official, "timestamp") and official.HasField("timestamp"):
                    ns = official.timestamp.seconds * 1_000_000_000 + official.timestamp.nanos
                    assert ns == message.log_time, f"{channel.topic}: message time {ns} != log time {message.log_time}"
            elif schema.encoding == "jsonschema":
                assert channel.message_encoding == "json"
                value = strict_json(message.data)
                jsonschema.validate(value, json.loads(schema.data))
                if channel.topic == "/frame/status":
                    frames.append(value["frame"])
            else:
                raise AssertionError(f"unexpected schema encoding {schema.encoding} on {channel.topic}")
    assert frames == list(range(len(frames))), "each frame once, in order"
    if end_meta:
        assert int(end_meta["frames_in"]) == len(frames), (end_meta["frames_in"], len(frames))
    print(json.dumps({"log": path, "frames": len(frames), "messages": counts}, sort_keys=True))
    return 0


if __name__ == "__main__":
    sys.exit(main())
