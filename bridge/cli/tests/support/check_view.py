"""Checks what a person sees in a Rerun view of a run, read back with Rerun's own reader
(rerun-sdk 0.36.3), and prints a JSON report on stdout.

Usage: check_view.py FILE
       check_view.py --self-test DIR   (writes a deliberately bad view and checks that every
                                        kind of problem below is reported; exit 1 if one is not)

The blueprint the viewer shows is the last one sent (each is sent activated; the view sends a
new one when its views with data change): the reader lists blueprint stores by id, not in file
order, so the last one is the one logged last (its chunks' `log_time`). The report:
  {"rerun_version", "recording_name", "blueprints",
   "views": [{"class", "name", "origin", "entities": [paths with data it shows]}],
   "problems": ["<kind>: <what>", ...]}
Problem kinds:
  combining     a label (view or container name, entity path part, series name, point label,
                event text) holds a combining character, which the viewer drops
  empty_view    a view shows no entity with data, or a time-series view shows a series entity
                without values
  unshown       a series with values that no time-series view of the active blueprint shows
  no_unit       a series name or time-series view name without a trailing [unit]
  same_name     two series of one time-series view with the same name
  same_color    two series of one time-series view with the same colour
  raw_event     an event text that is not a sentence with its time ("t = … s: …"), e.g. a
                Rust Debug dump
  no_up_axis    a 3-D view whose origin has no ViewCoordinates
"""

import json
import re
import sys
import unicodedata
import uuid
from pathlib import Path

import rerun as rr

EXPECTED_VERSION = "0.36.3"
# Components whose strings a person reads in the viewer.
LABEL_COLUMNS = (
    "Points2D:labels",
    "Points3D:labels",
    "Arrows2D:labels",
    "Arrows3D:labels",
    "LineStrips2D:labels",
    "LineStrips3D:labels",
    "TextLog:text",
)
UNIT = re.compile(r"\[[^\[\]]+\]$")
EVENT_SENTENCE = re.compile(r"^t = -?\d+\.\d+ s: \S")
DEBUG_DUMP = re.compile(r"\b[A-Z][a-z]+[A-Z]\w* \{")


def combining(text: str) -> list:
    return [f"U+{ord(c):04X}" for c in text if unicodedata.combining(c)]


def column(batch, name):
    return batch.column(name).to_pylist() if name in batch.schema.names else []


def flat(values):
    for v in values:
        if isinstance(v, list):
            yield from flat(v)
        elif v is not None:
            yield v


def read_recording(reader):
    """Per entity: temporal rows, the series style, the strings shown."""
    entities = {}
    name = None
    for chunk in reader.stream().to_chunks():
        path = chunk.entity_path.lstrip("/")
        batch = chunk.to_record_batch()
        if path == "__properties":
            names = list(flat(column(batch, "RecordingInfo:name")))
            name = names[-1] if names else name
            continue
        e = entities.setdefault(
            path, {"rows": 0, "scalars": 0, "series_names": [], "series_colors": [], "labels": [], "static": set()}
        )
        if chunk.is_static:
            e["static"].update(batch.schema.names)
            e["series_names"] += list(flat(column(batch, "SeriesLines:names")))
            e["series_colors"] += list(flat(column(batch, "SeriesLines:colors")))
        else:
            e["rows"] += chunk.num_rows
            e["scalars"] += sum(1 for v in column(batch, "Scalars:scalars") if v)
        for label_column in LABEL_COLUMNS:
            e["labels"] += [(label_column, s) for s in flat(column(batch, label_column))]
    return name, entities


def sent_at(reader, store):
    """When a blueprint store was sent: the latest `log_time` of its chunks (ns)."""
    latest = 0
    for chunk in reader.stream(store=store).to_chunks():
        batch = chunk.to_record_batch()
        if "log_time" in batch.schema.names:
            latest = max([latest] + [t for t in batch.column("log_time").cast("int64").to_pylist() if t is not None])
    return latest


def read_blueprint(reader, store):
    """The views of a blueprint store, in layout order, and its container names."""
    rows = {}
    for chunk in reader.stream(store=store).to_chunks():
        batch = chunk.to_record_batch()
        row = rows.setdefault(chunk.entity_path.lstrip("/"), {})
        # Component columns only (`Archetype:field`; the time columns need no reading).
        for name in (n for n in batch.schema.names if ":" in n):
            values = column(batch, name)
            if values and values[-1] is not None:
                row[name] = values[-1]
    root = rows.get("viewport", {}).get("ViewportBlueprint:root_container")
    views, container_names = [], []

    def visit(path):
        path = path.lstrip("/")
        row = rows.get(path, {})
        if path.startswith("container/"):
            container_names.extend(flat([row.get("ContainerBlueprint:display_name")]))
            for child in row.get("ContainerBlueprint:contents") or []:
                visit(child)
        elif path.startswith("view/"):
            queries = rows.get(f"{path}/ViewContents", {}).get("ViewContents:query") or ["$origin/**"]
            views.append(
                {
                    "class": first(row.get("ViewBlueprint:class_identifier")),
                    "name": first(row.get("ViewBlueprint:display_name")) or "",
                    "origin": (first(row.get("ViewBlueprint:space_origin")) or "/").lstrip("/"),
                    "queries": list(queries),
                }
            )

    if root is not None:
        visit(f"container/{uuid.UUID(bytes=bytes(first_list(root)))}")
    return views, container_names


def first(value):
    return value[0] if isinstance(value, list) and value else value


def first_list(value):
    """A UUID as stored: 16 ints, possibly wrapped in one more list."""
    return value[0] if value and isinstance(value[0], list) else value


def shown_by(view, path):
    """Whether the view's entity filter (`+ a/**`, `- b`, `$origin/**`) includes `path`."""
    included = excluded = False
    for query in view["queries"]:
        for line in query.splitlines():
            line = line.strip()
            if not line:
                continue
            sign, _, pattern = line.partition(" ") if line[0] in "+-" else ("+", "", line)
            pattern = pattern.replace("$origin", view["origin"]).strip().lstrip("/").rstrip("/")
            if pattern.endswith("/**") or pattern == "**":
                base = pattern[:-3].rstrip("/") if pattern != "**" else ""
                hit = base == "" or path == base or path.startswith(base + "/")
            else:
                hit = path == pattern
            if hit and sign == "-":
                excluded = True
            elif hit:
                included = True
    return included and not excluded


def check(path: Path) -> dict:
    reader = rr.experimental.RrdReader(str(path))
    problems = []
    recording_name, entities = read_recording(reader)
    blueprints = reader.blueprints()
    active = max(blueprints, key=lambda store: sent_at(reader, store), default=None)
    views, container_names = read_blueprint(reader, active) if active is not None else ([], [])

    def label(kind, text):
        marks = combining(text)
        if marks:
            problems.append(f"combining: {kind} {text!r} holds {', '.join(marks)}")

    for name in container_names:
        label("container name", name)
    for path_, e in entities.items():
        for part in path_.split("/"):
            label("entity path part", part)
        for name in e["series_names"]:
            label(f"series name of {path_}", name)
            if not UNIT.search(name):
                problems.append(f"no_unit: series name {name!r} of {path_}")
        for label_column, text in e["labels"]:
            label(f"{label_column} of {path_}", text)
            if label_column == "TextLog:text" and (not EVENT_SENTENCE.match(text) or DEBUG_DUMP.search(text)):
                problems.append(f"raw_event: {text!r}")

    report_views = []
    for view in views:
        label(f"{view['class']} view name", view["name"])
        shown = sorted(p for p, e in entities.items() if e["rows"] > 0 and shown_by(view, p))
        report_views.append({"class": view["class"], "name": view["name"], "origin": view["origin"], "entities": shown})
        if not shown:
            problems.append(f"empty_view: {view['class']} view {view['name']!r} (origin {view['origin']}) shows nothing")
        if view["class"] == "TimeSeries":
            if not UNIT.search(view["name"]):
                problems.append(f"no_unit: time-series view name {view['name']!r}")
            series = [p for p in shown if entities[p]["series_names"]]
            if not series:
                problems.append(f"empty_view: time-series view {view['name']!r} shows no series")
            for p in (p for p in entities if shown_by(view, p) and entities[p]["series_names"]):
                if entities[p]["scalars"] == 0:
                    problems.append(f"empty_view: {view['name']!r} shows {p}, which has no values")
            for what, key in (("same_name", "series_names"), ("same_color", "series_colors")):
                seen = {}
                for p in series:
                    for value in entities[p][key]:
                        if value in seen:
                            problems.append(f"{what}: {seen[value]} and {p} in {view['name']!r} ({value!r})")
                        seen.setdefault(value, p)
        if view["class"] == "3D":
            origin = entities.get(view["origin"], {"static": set()})
            if not any(c.startswith("ViewCoordinates:") for c in origin["static"]):
                problems.append(f"no_up_axis: 3-D view {view['name']!r} (origin {view['origin']})")
    time_series_views = [v for v in views if v["class"] == "TimeSeries"]
    for p, e in entities.items():
        if e["scalars"] > 0 and not any(shown_by(v, p) for v in time_series_views):
            problems.append(f"unshown: {p} has values but no time-series view shows it")
    return {
        "rerun_version": rr.__version__,
        "recording_name": recording_name,
        "blueprints": len(blueprints),
        "views": report_views,
        "problems": problems,
    }


def self_test(directory: Path) -> None:
    """A view with every problem ⇒ each kind must be reported."""
    import rerun.blueprint as rrb

    path = directory / "bad-view.rrd"
    rec = rr.RecordingStream("handsim-check-self-test", recording_id="bad")
    blueprint = rrb.Blueprint(
        rrb.Vertical(
            rrb.TimeSeriesView(name="Object angle θ̂", origin="series/object"),
            rrb.TimeSeriesView(name="Nothing here [N]", origin="series/none"),
            rrb.Spatial3DView(name="Scene", origin="scene"),
            rrb.TextLogView(name="Events", origin="events"),
        )
    )
    rec.save(str(path), default_blueprint=blueprint)
    rec.set_time("step", sequence=0)
    for entity, name in (("theta", "θ̂ (clockwise)"), ("theta_raw", "θ [rad]")):
        rec.log(f"series/object/{entity}", rr.SeriesLines(names=name, colors=[31, 119, 180]), static=True)
        rec.log(f"series/object/{entity}", rr.Scalars(0.1))
    rec.log("series/object/theta_twin", rr.SeriesLines(names="θ [rad]", colors=[1, 2, 3]), static=True)
    rec.log("series/object/theta_twin", rr.Scalars(0.2))
    rec.log("series/hidden/x", rr.SeriesLines(names="x [m]", colors=[1, 2, 3]), static=True)
    rec.log("series/hidden/x", rr.Scalars(1.0))
    rec.log("scene/tip", rr.Points3D([[0.0, 0.0, 0.0]], labels=["left tip"]))
    rec.log("events", rr.TextLog("LinkInsideObject { finger: \"left\" }", level="WARN"))
    rec.flush()
    del rec
    found = {p.split(":", 1)[0] for p in check(path)["problems"]}
    expected = {"combining", "empty_view", "unshown", "no_unit", "same_name", "same_color", "raw_event", "no_up_axis"}
    missing = expected - found
    if missing:
        sys.exit(f"the check missed {sorted(missing)} in {path} (found {sorted(found)})")
    print(json.dumps({"reported": sorted(found)}))


def main() -> None:
    if rr.__version__ != EXPECTED_VERSION:
        sys.exit(f"rerun-sdk {rr.__version__} installed, {EXPECTED_VERSION} expected")
    args = sys.argv[1:]
    if args[:1] == ["--self-test"]:
        self_test(Path(args[1]))
        return
    json.dump(check(Path(args[0])), sys.stdout, ensure_ascii=False)


if __name__ == "__main__":
    main()
