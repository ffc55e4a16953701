"""Reads `handsim export --foxglove`'s copy with the independent Python `mcap` reader (CRCs
validated), validates every message against its channel's JSON Schema with `jsonschema`, and
prints what the Rust tests assert on (bridge/cli/tests/foxglove.rs), as one JSON object.

usage: check_foxglove.py FILE VENDORED_SCENE_SCHEMA
"""

import json
import sys

import jsonschema
from mcap.reader import make_reader


def validator(schema_bytes):
    schema = json.loads(schema_bytes)
    cls = jsonschema.validators.validator_for(schema)
    cls.check_schema(schema)
    return cls(schema)


def main(path, vendored_path):
    with open(vendored_path, "rb") as f:
        vendored = json.load(f)
    out = {
        "counts": {},
        # The first few messages failing their schema, and how many did.
        "invalid": [],
        "invalid_count": 0,
        "scene_schema_is_vendored": None,
        "metadata": {},
        "first_log_time": {},
        # Per ground truth: (log time, time_ns, the tip centres); per scene update: its log time,
        # entity timestamp and primitives.
        "ground_truths": [],
        "scenes": [],
        "first_json": {},
        "negative_control_rejected": None,
    }
    validators = {}
    with open(path, "rb") as f:
        reader = make_reader(f, validate_crcs=True)
        summary = reader.get_summary()
        for s in summary.schemas.values():
            if s.name == "foxglove.SceneUpdate":
                out["scene_schema_is_vendored"] = json.loads(s.data) == vendored
        out["metadata"] = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
        for schema, channel, message in reader.iter_messages():
            topic = channel.topic
            out["counts"][topic] = out["counts"].get(topic, 0) + 1
            out["first_log_time"].setdefault(topic, message.log_time)
            value = json.loads(message.data)
            out["first_json"].setdefault(topic, value)
            if schema is not None and schema.id != 0:
                v = validators.get(schema.id)
                if v is None:
                    v = validators[schema.id] = validator(schema.data)
                errors = [e.message for e in v.iter_errors(value)]
                out["invalid_count"] += bool(errors)
                if errors and len(out["invalid"]) < 5:
                    out["invalid"].append({"topic": topic, "sequence": message.sequence, "errors": errors[:3]})
                if topic == "/scene" and out["negative_control_rejected"] is None:
                    # The validator is not a no-op: a scene entity without its id is refused.
                    broken = json.loads(message.data)
                    del broken["entities"][0]["id"]
                    out["negative_control_rejected"] = not v.is_valid(broken)
            if topic.endswith("/ground_truth") or topic.endswith("/ground_truth_spatial"):
                out["ground_truths"].append(
                    {
                        "log_time": message.log_time,
                        "time_ns": value["time_ns"],
                        "tips": [t["tip_center_in_world_m"] for t in value["tips"]],
                        "joints": [t["joints_in_world_m"] for t in value["tips"]],
                    }
                )
            if topic == "/scene":
                out["scenes"].append(
                    {
                        "log_time": message.log_time,
                        "entities": {
                            e["id"]: {
                                "timestamp_ns": e["timestamp"]["sec"] * 10**9 + e["timestamp"]["nsec"],
                                "frame_id": e["frame_id"],
                                "spheres": [
                                    [s["pose"]["position"][c] for c in "xyz"] + [s["size"]["x"]] for s in e["spheres"]
                                ],
                                "lines": [[[p[c] for c in "xyz"] for p in l["points"]] for l in e["lines"]],
                                "arrows": len(e["arrows"]),
                            }
                            for e in value["entities"]
                        },
                    }
                )
    return out


if __name__ == "__main__":
    print(json.dumps(main(sys.argv[1], sys.argv[2])))
