#!/usr/bin/env python3
"""Summarise a Rerun .rrd or .rbl file with Rerun's own decoder, as one JSON object on stdout.

An independent check of quadtwin's Rerun output: the file is read chunk by chunk with the
Python SDK's RRD reader (`rerun.experimental.RrdReader`, rerun-sdk 0.36.3 — the version of the
`rerun` crate quadtwin logs with). Install it with scripts/setup-test-tools.sh.

For each recording store: per entity path, the rows of temporal data (`rows`, summed over its
chunks), of static data (`static_rows`), the timelines, the components with their row counts
and instance counts (`instances`; several per row for a multi-series `Scalars`), the first row
of `Scalars:scalars` (`first_scalars`), the flight-time span, for text logs every entry
(time, level, text), and for the Overview's lanes (`/overview/deviation/…`) every point
(`points`: [flight time s, lane height]).
For each blueprint store: the views (class, name, origin, contents query, per-entity visible
time ranges, y range) and the container tree from the viewport's root (with each tabs
container's active tab).

Usage: rrd_summary.py FILE.rrd|FILE.rbl
"""

import json
import sys
import uuid

import pyarrow as pa
from rerun.experimental import RrdReader

CONTAINER_KINDS = {1: "Tabs", 2: "Horizontal", 3: "Vertical", 4: "Grid"}


def first(value):
    """The first element of a list cell (components are lists of instances), else None."""
    if isinstance(value, list):
        return value[0] if value else None
    return value


def flight_time_s(value):
    """A duration cell (ns, as int64) as seconds."""
    return None if value is None else value / 1e9


def to_pydict(batch):
    """The columns of a record batch as Python lists, times as int64 ns (Python's datetime has
    only microseconds)."""
    out = {}
    for field, column in zip(batch.schema, batch.columns):
        if pa.types.is_timestamp(field.type) or pa.types.is_duration(field.type):
            column = column.cast(pa.int64())
        out[field.name] = column.to_pylist()
    return out


def summarize_recording(reader, store):
    entities = {}
    for chunk in reader.stream(store=store):
        path = chunk.entity_path
        entry = entities.setdefault(
            path,
            {
                "rows": 0,
                "static_rows": 0,
                "timelines": [],
                "components": {},
                "instances": {},
                "static_components": [],
            },
        )
        batch = chunk.to_record_batch()
        data_columns = [
            f.name for f in batch.schema if (f.metadata or {}).get(b"rerun:kind") == b"data"
        ]
        if chunk.is_static:
            entry["static_rows"] += chunk.num_rows
            entry["static_components"] = sorted(set(entry["static_components"]) | set(data_columns))
        else:
            entry["rows"] += chunk.num_rows
            for name in data_columns:
                entry["components"][name] = entry["components"].get(name, 0) + chunk.num_rows
        entry["timelines"] = sorted(set(entry["timelines"]) | set(chunk.timeline_names))

        columns = to_pydict(batch)
        if not chunk.is_static:
            for name in data_columns:
                count = sum(len(cell) for cell in columns[name] if isinstance(cell, list))
                entry["instances"][name] = entry["instances"].get(name, 0) + count
            scalars = columns.get("Scalars:scalars")
            if scalars and "first_scalars" not in entry:
                entry["first_scalars"] = scalars[0]
        if "flight_time" in columns:
            times = [flight_time_s(t) for t in columns["flight_time"] if t is not None]
            if times:
                lo, hi = min(times), max(times)
                span = entry.get("flight_time_s")
                entry["flight_time_s"] = [lo, hi] if span is None else [min(span[0], lo), max(span[1], hi)]
        if "TextLog:text" in columns:
            levels = columns.get("TextLog:level", [None] * chunk.num_rows)
            times = columns.get("flight_time", [None] * chunk.num_rows)
            entry.setdefault("text_log", [])
            for text, level, t in zip(columns["TextLog:text"], levels, times):
                entry["text_log"].append(
                    {"flight_time_s": flight_time_s(t), "level": first(level), "text": first(text)}
                )
        if path.startswith("/overview/deviation/") and "Scalars:scalars" in columns:
            # The Overview's lanes (bars of points): every point, (flight time, lane height).
            times = columns.get("flight_time", [None] * chunk.num_rows)
            entry.setdefault("points", [])
            for value, t in zip(columns["Scalars:scalars"], times):
                entry["points"].append([flight_time_s(t), first(value)])
        if "TextDocument:text" in columns:
            entry["text_document"] = first(columns["TextDocument:text"][-1])
    for entry in entities.values():
        if "points" in entry:
            entry["points"].sort()
        if "text_log" in entry:
            entry["text_log"].sort(key=lambda e: (e["flight_time_s"] is None, e["flight_time_s"]))
    return {
        "application_id": store.application_id,
        "recording_id": store.recording_id,
        "entities": dict(sorted(entities.items())),
    }


def summarize_blueprint(reader, store):
    # Latest value of each component per blueprint entity (the blueprint timeline is constant).
    values = {}
    for chunk in reader.stream(store=store):
        columns = to_pydict(chunk.to_record_batch())
        entity = values.setdefault(chunk.entity_path, {})
        for name, cells in columns.items():
            if ":" in name and cells:
                entity[name] = cells[-1]

    views = {}
    for path, comps in values.items():
        parts = path.strip("/").split("/")
        if len(parts) == 2 and parts[0] == "view":
            contents = values.get(f"{path}/ViewContents", {}).get("ViewContents:query") or []
            views[path.strip("/")] = {
                "class": first(comps.get("ViewBlueprint:class_identifier")),
                "name": first(comps.get("ViewBlueprint:display_name")),
                "origin": first(comps.get("ViewBlueprint:space_origin")),
                "contents": contents,
                "visible_time_ranges": {},
                "y_range": first(values.get(f"{path}/ScalarAxis", {}).get("ScalarAxis:range")),
            }
    for path, comps in values.items():
        ranges = comps.get("VisibleTimeRanges:ranges")
        marker = "/ViewContents/overrides/"
        if ranges is None or marker not in path:
            continue
        view_path, entity = path.strip("/").split(marker, 1)
        entity = "/" + entity.removesuffix("/visualizers")
        if view_path in views:
            views[view_path]["visible_time_ranges"][entity] = ranges

    def node(content):
        content = content.strip("/")
        if content.startswith("view/"):
            view = views.get(content)
            return {"view": view} if view else {"missing": content}
        comps = values.get("/" + content, {})
        children = comps.get("ContainerBlueprint:contents") or []
        active = first(comps.get("ContainerBlueprint:active_tab"))
        return {
            "container": CONTAINER_KINDS.get(first(comps.get("ContainerBlueprint:container_kind")), "?"),
            "name": first(comps.get("ContainerBlueprint:display_name")),
            "children": [node(c) for c in children],
            # The index of the tab shown first, when the blueprint sets one.
            "active_tab": next(
                (i for i, c in enumerate(children) if active is not None and c.strip("/") == active.strip("/")),
                None,
            ),
        }

    root = first(values.get("/viewport", {}).get("ViewportBlueprint:root_container"))
    tree = node(f"container/{uuid.UUID(bytes=bytes(root))}") if root is not None else None
    return {
        "application_id": store.application_id,
        "recording_id": store.recording_id,
        "entities": len(values),
        "views": sorted(views.values(), key=lambda v: (v["class"] or "", v["name"] or "")),
        "root": tree,
        "time_panel_timeline": first(values.get("/time_panel", {}).get("TimePanelBlueprint:timeline")),
    }


def summarize(path):
    reader = RrdReader(path)
    return {
        "file": str(path),
        "recordings": [summarize_recording(reader, s) for s in reader.recordings()],
        "blueprints": [summarize_blueprint(reader, s) for s in reader.blueprints()],
    }


def main():
    if len(sys.argv) != 2:
        print(__doc__, file=sys.stderr)
        return 2
    json.dump(summarize(sys.argv[1]), sys.stdout, indent=1, default=str)
    print()
    return 0


if __name__ == "__main__":
    sys.exit(main())
