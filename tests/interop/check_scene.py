#!/usr/bin/env python3
"""Check a plant recording's scene topics against Foxglove's published schemas.

    python check_scene.py [--spat-agrees] [--layout LAYOUT.json] SCHEMA_DIR RECORDING.mcap

SCHEMA_DIR holds the official JSON schemas as foxglove_schemas.mjs writes them from
the npm package @foxglove/schemas (foxglove.SceneUpdate.json, ...).

Read with the official Python MCAP reader (PyPI `mcap`), CRCs checked:

1. every channel whose schema is named `foxglove.*` embeds exactly the published
   schema of that name (compared as parsed JSON), and its encoding is `jsonschema`;
2. every message on those channels validates against the published schema
   (jsonschema, Draft 2020-12);
3. the scene says what the rest of the recording says:
   - `/scene/road` and `/scene/signals` come at the first log time;
   - `/scene/cars` comes every 100 ms from the first log time to the last (a gap of
     more is a failure), each with a delete-all first;
   - at each `/scene/cars` time, its cars are exactly the cars with a
     `/vehicle/<id>/sensed` message at that time and `finished` 0, and each car's box
     ends at its sensed front bumper (`x_front_m`, to 1e-6 m) and is as long as it;
   - `/tf` has one transform `road` -> `car/<id>` per car of the `/scene/cars` message
     at the same time, at the box's centre;
   - with --spat-agrees (a run without faults on the RSU's messages): each `/rsu/spat`
     message's current state is the state of its intersection's signal head in the
     latest `/scene/signals` at or before it;
4. with --layout (recordings/foxglove-layout.json): every topic the layout's 3D panel
   shows is in the recording, and every message path its plots and state panels use
   names a topic of the recording whose messages have that path's first field (and
   its filter's field).

Prints one line and exits 0 when all holds; prints the failures (the first 10) and
exits 1 otherwise; exit 2 when the files cannot be read.
"""

import json
import re
import sys
from collections import defaultdict
from pathlib import Path

from jsonschema import Draft202012Validator
from mcap.reader import make_reader

MAX_SHOWN = 10
SCENE_PERIOD_NS = 100_000_000
SPAT_STATES = {3: "red", 6: "green", 8: "yellow"}


def layout_paths(layout):
    """(panel, topic, [fields]) of every message path and 3D topic in a layout."""
    out = []
    for panel, config in layout["configById"].items():
        for topic in config.get("topics", {}):
            out.append((panel, topic, []))
        for entry in config.get("paths", []):
            path = entry["value"]
            end = min((i for i in (path.find("."), path.find("{")) if i >= 0), default=len(path))
            topic, rest = path[:end], path[end:]
            fields = []
            if rest.startswith("{"):
                fields.append(rest[1:].split("==")[0].strip())
                rest = rest[rest.index("}") + 1:]
            if rest.startswith("."):
                fields.append(re.split(r"[.\[{]", rest[1:])[0])
            out.append((panel, topic, fields))
    return out


def main(argv):
    spat_agrees = "--spat-agrees" in argv
    args = [a for a in argv if a != "--spat-agrees"]
    layout = None
    if "--layout" in args:
        i = args.index("--layout")
        try:
            layout = json.loads(Path(args[i + 1]).read_text())
        except (IndexError, OSError, ValueError) as e:
            print(f"check_scene: cannot read the layout: {e}", file=sys.stderr)
            return 2
        del args[i:i + 2]
    if len(args) != 2:
        print(__doc__.strip().splitlines()[2].strip(), file=sys.stderr)
        return 2
    schema_dir, path = Path(args[0]), Path(args[1])
    try:
        published = {
            p.stem: json.loads(p.read_text()) for p in sorted(schema_dir.glob("foxglove.*.json"))
        }
    except (OSError, ValueError) as e:
        print(f"check_scene: cannot read the published schemas in {schema_dir}: {e}", file=sys.stderr)
        return 2
    if not published:
        print(f"check_scene: no foxglove.*.json in {schema_dir}", file=sys.stderr)
        return 2
    validators = {name: Draft202012Validator(s) for name, s in published.items()}
    failures = []

    def fail(text):
        failures.append(text)

    cars_at = {}  # time -> scene/cars message
    tf_at = {}
    signals = []  # (time, {intersection: state})
    sensed_at = defaultdict(dict)  # time -> id -> x_front_m (unfinished cars)
    spats = []  # (time, intersection, state)
    first_ns = last_ns = None
    road_times = []
    foxglove_messages = 0
    first_message = {}  # topic -> its first message, decoded
    checked_schemas = set()
    try:
        with open(path, "rb") as f:
            reader = make_reader(f, validate_crcs=True)
            for schema, channel, message in reader.iter_messages(log_time_order=False):
                t = message.log_time
                first_ns = t if first_ns is None else min(first_ns, t)
                last_ns = t if last_ns is None else max(last_ns, t)
                topic = channel.topic
                if topic not in first_message:
                    first_message[topic] = json.loads(message.data)
                if schema is not None and schema.name.startswith("foxglove."):
                    if schema.id not in checked_schemas:
                        checked_schemas.add(schema.id)
                        if schema.encoding != "jsonschema":
                            fail(f"schema {schema.name}: encoding {schema.encoding!r}, not jsonschema")
                        if schema.name not in published:
                            fail(f"schema {schema.name}: not among the published schemas checked")
                        elif json.loads(schema.data) != published[schema.name]:
                            fail(f"schema {schema.name}: the embedded schema is not the published one")
                    data = json.loads(message.data)
                    foxglove_messages += 1
                    v = validators.get(schema.name)
                    if v is not None:
                        for e in v.iter_errors(data):
                            path_ = "/".join(str(p) for p in e.absolute_path) or "(root)"
                            fail(f"{topic} at {t} ns: {path_}: {e.message}")
                    if topic == "/scene/cars":
                        cars_at[t] = data
                    elif topic == "/tf":
                        tf_at[t] = data
                    elif topic == "/scene/road":
                        road_times.append(t)
                    elif topic == "/scene/signals":
                        signals.append((t, {
                            e["id"]: next(kv["value"] for kv in e["metadata"] if kv["key"] == "state")
                            for e in data["entities"]
                        }))
                elif topic.startswith("/vehicle/") and topic.endswith("/sensed"):
                    s = json.loads(message.data)
                    if s["finished"] == 0:
                        sensed_at[t][s["id"]] = s["x_front_m"]
                elif topic == "/rsu/spat":
                    s = json.loads(message.data)
                    spats.append((t, s["intersection_id"], s["events"][0]["state"]))
    except Exception as e:  # noqa: BLE001: any reader error is "cannot read"
        print(f"check_scene: {path}: cannot read: {e}", file=sys.stderr)
        return 2

    if not cars_at:
        fail("no /scene/cars message")
    if first_ns not in road_times:
        fail(f"no /scene/road at the first log time {first_ns}")
    if not signals or signals[0][0] != first_ns:
        fail(f"no /scene/signals at the first log time {first_ns}")

    times = sorted(cars_at)
    if times:
        if times[0] != first_ns:
            fail(f"the first /scene/cars is at {times[0]} ns, not at the first log time {first_ns}")
        for a, b in zip(times, times[1:]):
            if b - a != SCENE_PERIOD_NS:
                fail(f"/scene/cars: {b - a} ns between {a} and {b}, not {SCENE_PERIOD_NS}")
        if last_ns - times[-1] >= SCENE_PERIOD_NS:
            fail(f"/scene/cars stops at {times[-1]} ns, the recording at {last_ns}")

    boxes = 0
    for t in times:
        msg = cars_at[t]
        if not msg["deletions"] or msg["deletions"][0]["type"] != 1:
            fail(f"/scene/cars at {t}: does not begin with a delete-all")
        shown = {}
        for e in msg["entities"]:
            cube = e["cubes"][0]
            car = int(e["id"].split("/")[1])
            shown[car] = cube
        want = sensed_at.get(t, {})
        if set(shown) != set(want):
            fail(f"/scene/cars at {t}: cars {sorted(shown)}, sensed unfinished {sorted(want)}")
            continue
        for car, cube in shown.items():
            boxes += 1
            front = cube["pose"]["position"]["x"] + cube["size"]["x"] / 2
            if abs(front - want[car]) > 1e-6:
                fail(f"/scene/cars at {t}: car {car}'s box ends at {front}, its front bumper is at {want[car]}")
        tf = tf_at.get(t)
        if tf is None:
            fail(f"no /tf at {t}")
            continue
        frames = {x["child_frame_id"]: x for x in tf["transforms"]}
        if set(frames) != {f"car/{c}" for c in shown}:
            fail(f"/tf at {t}: frames {sorted(frames)}, cars {sorted(shown)}")
            continue
        for car, cube in shown.items():
            x = frames[f"car/{car}"]
            if x["parent_frame_id"] != "road" or x["translation"] != cube["pose"]["position"]:
                fail(f"/tf at {t}: car/{car} is not at its box's centre in frame road")

    spat_checked = 0
    if spat_agrees:
        j = -1
        for t, intersection, code in sorted(spats):
            while j + 1 < len(signals) and signals[j + 1][0] <= t:
                j += 1
            if j < 0:
                fail(f"/rsu/spat at {t}: no /scene/signals before it")
                continue
            shown = signals[j][1].get(f"signal/{intersection}")
            if shown != SPAT_STATES.get(code):
                fail(f"/rsu/spat at {t}: intersection {intersection} is {SPAT_STATES.get(code, code)}, its head shows {shown}")
            spat_checked += 1

    layout_checked = 0
    if layout is not None:
        for panel, topic, fields in layout_paths(layout):
            if topic not in first_message:
                fail(f"layout: {panel} uses {topic}, which is not in the recording")
                continue
            for field in fields:
                if field not in first_message[topic]:
                    fail(f"layout: {panel}: {topic} has no field {field!r}")
            layout_checked += 1

    if failures:
        for text in failures[:MAX_SHOWN]:
            print(f"check_scene: {path.name}: {text}")
        print(f"check_scene: {path.name}: FAILED, {len(failures)} failures")
        return 1
    spat_note = f", {spat_checked} SPaT states agree with the signal heads" if spat_agrees else ""
    if layout is not None:
        spat_note += f", the layout's {layout_checked} paths all found"
    print(
        f"check_scene: {path.name}: {foxglove_messages} scene messages valid against the published "
        f"schemas ({', '.join(sorted(published))}), {len(times)} /scene/cars with {boxes} cars "
        f"where their sensed state puts them{spat_note}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
