#!/usr/bin/env python3
"""Read a plant recording with the official Python MCAP reader (PyPI `mcap`).

    python read_mcap.py [--allow-nan-null] RECORDING.mcap

For every message: its channel and schema must exist, the channel's message
encoding must be "json" and the schema's encoding "jsonschema"; the message must
decode as strict JSON (no NaN/Infinity literals) and validate against its schema
with `jsonschema` (the draft the schema's `$schema` names, Draft 7 if none).
The summary section's statistics must agree with what was read: message_count,
every channel's message count, channel_count, schema_count, the first and last
log times, and the chunk, attachment and metadata counts against their
indexes. Chunk CRCs are checked while reading.

--allow-nan-null accepts `null` in a field whose schema is `"type": "number",
"format": "double"`: serde_json writes an f64 NaN as null, while schemars
declares the field a plain number, so strictly such a message is invalid. The
accepted nulls are counted per schema and field in the result line.

Prints one line and exits 0 when all is well; otherwise prints each failure
(the first MAX_SHOWN individually with topic, log time and error, then a count
per schema, field and error) and exits 1. Exit 2: the file cannot be read.
See tests/interop/README.md.
"""

import json
import sys
from collections import Counter, defaultdict

import jsonschema
from jsonschema.validators import validator_for
from mcap.reader import make_reader

MAX_SHOWN = 10


def strict_constant(name):
    # json.loads accepts NaN, Infinity and -Infinity by default; JSON does not.
    raise ValueError(f"non-JSON constant {name}")


def json_path(error):
    path = "".join(f"[{p}]" if isinstance(p, int) else f".{p}" for p in error.absolute_path)
    return path.lstrip(".") or "(root)"


def generic_path(error):
    # Array indices folded, so that events[0] and events[3] count together.
    path = "".join("[]" if isinstance(p, int) else f".{p}" for p in error.absolute_path)
    return path.lstrip(".") or "(root)"


def is_nan_null(error):
    """A null where the schema wants a double: serde_json's encoding of NaN."""
    return (error.validator == "type" and error.validator_value == "number"
            and error.instance is None and error.schema.get("format") in ("double", "float"))


def describe(error):
    """The error to show: for a oneOf/anyOf that no branch matched, the reason the
    closest branch failed (the one with the fewest errors that are not a `const`
    mismatch, such as an enum's tag), followed down to the deepest error."""
    if error.validator not in ("oneOf", "anyOf") or not error.context:
        return error
    branches = defaultdict(list)
    for sub in error.context:
        branches[sub.relative_schema_path[0]].append(sub)
    def cost(errs):
        return (any(e.validator == "const" for e in errs), len(errs))
    ranked = sorted(branches.values(), key=cost)
    if len(ranked) > 1 and cost(ranked[0]) == cost(ranked[1]):
        return error  # no branch is closer than the others
    return describe(ranked[0][0])


def short(value, limit=80):
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def main(argv):
    args = argv[1:]
    allow_nan_null = "--allow-nan-null" in args
    args = [a for a in args if a != "--allow-nan-null"]
    if len(args) != 1 or args[0].startswith("-"):
        print("usage: read_mcap.py [--allow-nan-null] RECORDING.mcap", file=sys.stderr)
        return 2
    path = args[0]
    tolerated = Counter()  # (schema name, field) -> nulls accepted for NaN
    invalid = 0  # messages with at least one schema error

    failures = []  # (topic, log_time, text)
    groups = defaultdict(lambda: {"count": 0, "topics": set(), "first": None})
    counts = Counter()
    n = 0
    first_log = last_log = None

    def fail(topic, log_time, text, group_key=None, label=""):
        failures.append((topic, log_time, text))
        g = groups[group_key or (topic, text)]
        g["label"] = label
        g["count"] += 1
        g["topics"].add(topic)
        if g["first"] is None:
            g["first"] = (topic, log_time, text)

    try:
        f = open(path, "rb")
    except OSError as e:
        print(f"python mcap: cannot open {path}: {e}")
        return 2
    with f:
        reader = make_reader(f, validate_crcs=True)
        try:
            header = reader.get_header()
            summary = reader.get_summary()
        except Exception as e:  # noqa: BLE001 - any reader error is a failure
            print(f"python mcap: {path}: cannot read header/summary: {type(e).__name__}: {e}")
            return 2
        if summary is None:
            print(f"python mcap: {path}: no summary section")
            return 1
        if summary.statistics is None:
            print(f"python mcap: {path}: the summary section has no Statistics record")
            return 1

        validators = {}  # schema id -> validator, or None if the schema itself is bad
        for sid, schema in summary.schemas.items():
            if schema.encoding != "jsonschema":
                continue
            try:
                doc = json.loads(schema.data, parse_constant=strict_constant)
                cls = validator_for(doc, default=jsonschema.Draft7Validator)
                cls.check_schema(doc)
                validators[sid] = cls(doc, format_checker=cls.FORMAT_CHECKER)
            except Exception as e:  # noqa: BLE001
                fail("-", 0, f"schema {schema.name} (id {sid}) is not a valid JSON Schema: {e}")
                validators[sid] = None

        try:
            for schema, channel, message in reader.iter_messages(log_time_order=False):
                n += 1
                counts[message.channel_id] += 1
                t = message.log_time
                first_log = t if first_log is None else min(first_log, t)
                last_log = t if last_log is None else max(last_log, t)
                topic = channel.topic
                if channel.message_encoding != "json":
                    fail(topic, t, f"message encoding {channel.message_encoding!r}, not 'json'")
                    continue
                if schema is None:
                    fail(topic, t, f"channel {channel.id} has no schema (schema_id {channel.schema_id})")
                    continue
                if schema.encoding != "jsonschema":
                    fail(topic, t, f"schema {schema.name} encoding {schema.encoding!r}, not 'jsonschema'")
                    continue
                try:
                    obj = json.loads(message.data, parse_constant=strict_constant)
                except ValueError as e:
                    fail(topic, t, f"not JSON: {e}")
                    continue
                v = validators.get(schema.id)
                if v is None:
                    continue  # the schema's own failure was reported above
                bad = False
                for error in v.iter_errors(obj):
                    e = describe(error)
                    if allow_nan_null and is_nan_null(error):
                        tolerated[(schema.name, generic_path(e))] += 1
                        continue
                    bad = True
                    message = e.message if len(e.message) <= 200 else e.message[:197] + "..."
                    text = f"{json_path(e)}: {message} (keyword {e.validator}: {short(e.validator_value)})"
                    key = (schema.name, generic_path(e), e.validator, repr(e.validator_value),
                           type(e.instance).__name__)
                    fail(topic, t, text, key, label=f"schema {schema.name} ")
                invalid += bad
        except Exception as e:  # noqa: BLE001
            print(f"python mcap: {path}: reading failed after {n} messages: {type(e).__name__}: {e}")
            return 1

    # The summary section against what was read.
    st = summary.statistics
    if st.message_count != n:
        fail("(summary)", 0, f"statistics message_count {st.message_count}, read {n}")
    if st.channel_count != len(summary.channels):
        fail("(summary)", 0, f"statistics channel_count {st.channel_count}, summary has {len(summary.channels)} channels")
    if st.schema_count != len(summary.schemas):
        fail("(summary)", 0, f"statistics schema_count {st.schema_count}, summary has {len(summary.schemas)} schemas")
    for what, want, got in [
        ("chunk_count", st.chunk_count, len(summary.chunk_indexes)),
        ("attachment_count", st.attachment_count, len(summary.attachment_indexes)),
        ("metadata_count", st.metadata_count, len(summary.metadata_indexes)),
    ]:
        if want != got:
            fail("(summary)", 0, f"statistics {what} {want}, the summary section indexes {got}")
    for cid in sorted(set(st.channel_message_counts) | set(counts) | set(summary.channels)):
        want = st.channel_message_counts.get(cid, 0)
        got = counts.get(cid, 0)
        topic = summary.channels[cid].topic if cid in summary.channels else f"channel {cid}"
        if cid not in summary.channels:
            fail(topic, 0, "channel is not in the summary section")
        if want != got:
            fail(topic, 0, f"statistics count {want}, read {got}")
    if n and (st.message_start_time != first_log or st.message_end_time != last_log):
        fail("(summary)", 0, f"statistics time range [{st.message_start_time}, {st.message_end_time}], "
                             f"read [{first_log}, {last_log}]")

    nan_note = ""
    if tolerated:
        fields = ", ".join(f"{name}.{field} {c}" for (name, field), c in sorted(tolerated.items()))
        nan_note = (f" (with --allow-nan-null: {sum(tolerated.values())} nulls for NaN in "
                    f"'type: number' fields accepted: {fields})")
    if not failures:
        print(f"python mcap: {n} messages on {len(summary.channels)} channels, "
              f"all decoded and valid against their schemas{nan_note}")
        return 0

    print(f"python mcap: FAILED: {len(failures)} failure(s), {invalid} of {n} messages invalid "
          f"against their schemas, on {len(summary.channels)} channels of {path} "
          f"(writer: {header.library!r}){nan_note}")
    for topic, t, text in failures[:MAX_SHOWN]:
        print(f"  {topic} log_time {t}: {text}")
    if len(failures) <= MAX_SHOWN:
        return 1
    print(f"  ... {len(failures) - MAX_SHOWN} more; all {len(failures)} by kind:")
    for key, g in sorted(groups.items(), key=lambda kv: -kv[1]["count"]):
        topic, t, text = g["first"]
        topics = sorted(g["topics"])
        where = topics[0] if len(topics) == 1 else f"{len(topics)} topics ({topics[0]} ...)"
        print(f"  {g['count']} x {g['label']}on {where}: first {topic} log_time {t}: {text}")
    return 1


if __name__ == "__main__":
    sys.exit(main(sys.argv))
