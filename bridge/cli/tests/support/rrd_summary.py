"""Summarises an .rrd with Rerun's own reader (rerun-sdk 0.36.3), as JSON on stdout.

Usage: rrd_summary.py [--no-footer] FILE [ENTITY:COLUMN ...]

Output: {"rerun_version", "recordings", "blueprints",
         "entities": {path: {"rows", "static_rows", "timelines", "columns"}},
         "values": {"ENTITY:COLUMN": {"step": [...], "sim_time_ns": [...], "values": [...]}}}
with the requested temporal columns sorted by step. Opening the store needs the file's footer
(manifest), so a file that was not closed cleanly fails here; `--no-footer` scans the file
instead (for what `rerun --save` writes, which has none).
"""

import json
import sys

import rerun as rr

EXPECTED_VERSION = "0.36.3"


def main() -> None:
    if rr.__version__ != EXPECTED_VERSION:
        sys.exit(f"rerun-sdk {rr.__version__} installed, {EXPECTED_VERSION} expected")
    args = sys.argv[1:]
    no_footer = args[:1] == ["--no-footer"]
    path, wanted = (args[1], args[2:]) if no_footer else (args[0], args[1:])
    reader = rr.experimental.RrdReader(path)
    chunks = (reader.stream() if no_footer else reader.store().stream()).to_chunks()
    entities: dict = {}
    values: dict = {key: [] for key in wanted}
    for chunk in chunks:
        entity = entities.setdefault(
            chunk.entity_path, {"rows": 0, "static_rows": 0, "timelines": [], "columns": []}
        )
        batch = chunk.to_record_batch()
        entity["static_rows" if chunk.is_static else "rows"] += chunk.num_rows
        entity["timelines"] = sorted(set(entity["timelines"]) | set(chunk.timeline_names))
        entity["columns"] = sorted(set(entity["columns"]) | set(batch.schema.names))
        for key in wanted:
            entity_path, column = key.split(":", 1)
            if chunk.entity_path != entity_path or chunk.is_static or column not in batch.schema.names:
                continue
            steps = batch.column("step").to_pylist()
            times = batch.column("sim_time").cast("int64").to_pylist()
            column_values = batch.column(column).to_pylist()
            values[key].extend(zip(steps, times, column_values))
    out_values = {}
    for key, rows in values.items():
        rows.sort(key=lambda row: row[0])
        out_values[key] = {
            "step": [row[0] for row in rows],
            "sim_time_ns": [row[1] for row in rows],
            "values": [row[2] for row in rows],
        }
    json.dump(
        {
            "rerun_version": rr.__version__,
            "recordings": len(reader.recordings()),
            "blueprints": len(reader.blueprints()),
            "entities": entities,
            "values": out_values,
        },
        sys.stdout,
    )


if __name__ == "__main__":
    main()
