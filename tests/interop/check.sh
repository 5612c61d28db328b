#!/usr/bin/env bash
# Interoperability check of our MCAP recordings against two official MCAP readers
# (tests/interop/README.md).
#
#   bash tests/interop/check.sh        (after `cargo build --release`)
#
# 1. makes a virtualenv at ${INTEROP_VENV:-/tmp/interop-venv} with the pinned mcap,
#    jsonschema and zstandard unless it already has exactly those versions,
# 2. installs @mcap/core and @foxglove/wasm-zstd from package-lock.json (`npm ci`
#    into tests/interop/node_modules),
# 3. records three runs with `plant run`: the paper fleet with Coop-EAD (the
#    default policy), with Ego-EAD, and with Coop-EAD under fleets/faults/urban.toml,
# 4. reads each recording with read_mcap.py (Python `mcap`, every message validated
#    against its JSON Schema) and read_mcap.mjs (TypeScript `@mcap/core`, indexed and
#    streamed), each checking the summary statistics,
# 5. checks each recording's scene topics with check_scene.py: the schemas embedded
#    are the official ones of npm @foxglove/schemas (foxglove_schemas.mjs writes
#    them out), every scene message validates against them, and the scene agrees
#    with the recorded sensed states (and, without faults, with the SPaT), and
#    the paths of recordings/foxglove-layout.json are in the paper recording,
# 6. runs the paper scenario under `plant run --live --realtime 5` with two viewers
#    on npm @foxglove/ws-protocol (live_client.mjs): one checks the scene it gets
#    and leaves mid-run, one stops reading; the run ends as usual, counts the
#    stalled viewer's drops and records the same bytes as the run without --live,
# 7. prints one line per step and exits 1 if any check failed on any recording,
#    2 if something could not be set up or run.
#
# Environment: INTEROP_VENV (the virtualenv), PLANT (default target/release/plant),
# INTEROP_DIR (work here and keep the recordings; default a temp dir, removed),
# INTEROP_ALLOW_NAN_NULL=1 (pass --allow-nan-null to read_mcap.py: accept and count
# the nulls that serde_json writes for NaN in fields the schemas call numbers).
set -euo pipefail

MCAP_VERSION=1.6.0
JSONSCHEMA_VERSION=4.26.0
ZSTANDARD_VERSION=0.26.0

die() {
    echo "interop: $*" >&2
    exit 2
}

ROOT=$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)
HERE=$ROOT/tests/interop
PLANT=${PLANT:-$ROOT/target/release/plant}
VENV=${INTEROP_VENV:-/tmp/interop-venv}
START=$SECONDS

# shellcheck source=../common.sh
source "$ROOT/tests/common.sh"
require_binaries "$PLANT"
command -v node >/dev/null || die "node not found (needed for the TypeScript reader)"
command -v npm >/dev/null || die "npm not found (needed for the TypeScript reader)"

# 1. The Python reader's packages.
PY=$VENV/bin/python
have_python_packages() {
    [[ -x $PY ]] && "$PY" - "$MCAP_VERSION" "$JSONSCHEMA_VERSION" "$ZSTANDARD_VERSION" <<'EOF' >/dev/null 2>&1
import sys
from importlib.metadata import version
import jsonschema, mcap.reader, zstandard  # noqa: F401
want = dict(zip(["mcap", "jsonschema", "zstandard"], sys.argv[1:]))
sys.exit(0 if all(version(p) == v for p, v in want.items()) else 1)
EOF
}
if have_python_packages; then
    echo "interop: python: reusing $VENV (mcap $MCAP_VERSION, jsonschema $JSONSCHEMA_VERSION, zstandard $ZSTANDARD_VERSION)"
else
    command -v python3 >/dev/null || die "python3 not found (needed for the virtualenv)"
    if [[ ! -x $PY ]]; then
        echo "interop: python: creating the virtualenv $VENV"
        python3 -m venv "$VENV" || die "could not create the virtualenv $VENV"
    fi
    echo "interop: python: installing mcap==$MCAP_VERSION jsonschema==$JSONSCHEMA_VERSION zstandard==$ZSTANDARD_VERSION into $VENV"
    "$PY" -m pip install --quiet --disable-pip-version-check \
        "mcap==$MCAP_VERSION" "jsonschema==$JSONSCHEMA_VERSION" "zstandard==$ZSTANDARD_VERSION" ||
        die "pip could not install the pinned packages into $VENV"
    have_python_packages || die "$VENV does not have the pinned packages after the install"
fi

# 2. The TypeScript reader's packages, exactly as package-lock.json has them.
echo "interop: node $(node --version): npm ci in tests/interop"
npm_log=$(mktemp "${TMPDIR:-/tmp}/interop-npm.XXXXXX")
if ! (cd "$HERE" && npm ci --no-audit --no-fund) >"$npm_log" 2>&1; then
    cat "$npm_log" >&2
    rm -f "$npm_log"
    die "npm ci failed in $HERE"
fi
rm -f "$npm_log"
ts_versions=$(cd "$HERE" && node -e '
const v = (p) => JSON.parse(require("fs").readFileSync(`node_modules/${p}/package.json`)).version;
console.log(`@mcap/core ${v("@mcap/core")}, @foxglove/wasm-zstd ${v("@foxglove/wasm-zstd")}, @foxglove/ws-protocol ${v("@foxglove/ws-protocol")}, ws ${v("ws")}`);') ||
    die "cannot read the installed versions under $HERE/node_modules"
echo "interop: typescript: $ts_versions"

# Work directory: kept if the caller chose it, else removed on any exit.
if [[ -n ${INTEROP_DIR:-} ]]; then
    WORK=$INTEROP_DIR
    mkdir -p "$WORK"
else
    WORK=$(mktemp -d "${TMPDIR:-/tmp}/interop.XXXXXX")
    trap 'rm -rf "$WORK"' EXIT
    trap 'exit 130' INT
    trap 'exit 143' TERM
fi

FOXGLOVE_SCHEMAS=$WORK/foxglove-schemas
(cd "$HERE" && node foxglove_schemas.mjs "$FOXGLOVE_SCHEMAS") ||
    die "cannot write the published Foxglove schemas from @foxglove/schemas"

py_args=()
[[ ${INTEROP_ALLOW_NAN_NULL:-0} == 1 ]] && py_args+=(--allow-nan-null)

status=0
# name | plant run arguments | check_scene.py arguments
runs=(
    "paper||--spat-agrees --layout recordings/foxglove-layout.json"
    "paper-ego|--policy ego|--spat-agrees"
    "paper-urban|--faults fleets/faults/urban.toml|"
)
for entry in "${runs[@]}"; do
    name=${entry%%|*}
    rest=${entry#*|}
    read -r -a args <<<"${rest%%|*}"
    read -r -a scene_args <<<"${rest#*|}"
    mcap=$WORK/$name.mcap
    log=$WORK/$name.log
    rm -f "$mcap" "$mcap.run.json" "$log"

    # 3. The run (the paper fleet is the default; the table goes to the log).
    t0=$SECONDS
    if ! (cd "$ROOT" && "$PLANT" run --quiet ${args[@]+"${args[@]}"} --out "$mcap") >"$log" 2>&1; then
        cat "$log" >&2
        die "$name: 'plant run ${args[*]}' failed"
    fi
    [[ -s $mcap ]] || die "$name: 'plant run' wrote no $mcap"
    echo "interop: $name: recorded 'plant run ${args[*]:+${args[*]} }--quiet' ($(du -h "$mcap" | cut -f1), $((SECONDS - t0)) s)"

    # 4. Both readers.
    t0=$SECONDS
    rc=0
    "$PY" "$HERE/read_mcap.py" ${py_args[@]+"${py_args[@]}"} "$mcap" || rc=$?
    echo "interop: $name: python reader exit $rc ($((SECONDS - t0)) s)"
    ((rc == 0)) || status=1
    t0=$SECONDS
    rc=0
    (cd "$HERE" && node read_mcap.mjs "$mcap") || rc=$?
    echo "interop: $name: typescript reader exit $rc ($((SECONDS - t0)) s)"
    ((rc == 0)) || status=1

    # 5. The scene topics against Foxglove's published schemas.
    t0=$SECONDS
    rc=0
    (cd "$ROOT" && "$PY" "$HERE/check_scene.py" ${scene_args[@]+"${scene_args[@]}"} "$FOXGLOVE_SCHEMAS" "$mcap") || rc=$?
    echo "interop: $name: scene check exit $rc ($((SECONDS - t0)) s)"
    ((rc == 0)) || status=1
done

# 6. Live: the paper run again under --live at 5x real time (14 s), watched by two viewers
#    on the published client library: one reads and checks the scene and leaves
#    mid-run, one subscribes to everything and stops reading. The run must end as
#    usual, count what the stalled viewer missed, and record the same bytes as
#    without --live.
t0=$SECONDS
live_mcap=$WORK/paper-live.mcap
live_err=$WORK/paper-live.err
rm -f "$live_mcap" "$live_mcap.run.json"
(cd "$ROOT" && exec "$PLANT" run --quiet --live 127.0.0.1:0 --realtime 5 --out "$live_mcap") \
    >"$WORK/paper-live.log" 2>"$live_err" &
plant_pid=$!
url=""
for _ in $(seq 300); do
    url=$(sed -n 's|^plant: live: \(ws://[^ ]*\) .*|\1|p' "$live_err" | head -1)
    [[ -n $url ]] && break
    kill -0 "$plant_pid" 2>/dev/null || break
    sleep 0.1
done
if [[ -z $url ]]; then
    cat "$live_err" >&2
    kill "$plant_pid" 2>/dev/null || true
    die "paper-live: 'plant run --live' printed no address"
fi
(cd "$HERE" && exec node live_client.mjs stall "$url") >"$WORK/stall.log" 2>&1 &
stall_pid=$!
rc=0
(cd "$HERE" && node live_client.mjs read "$url" "$FOXGLOVE_SCHEMAS" 100) || rc=$?
plant_rc=0
wait "$plant_pid" || plant_rc=$?
kill "$stall_pid" 2>/dev/null || true
wait "$stall_pid" 2>/dev/null || true
report=$(grep '^plant: live: .* client' "$live_err" || true)
dropped=$(sed -n 's/.* sent, \([0-9]*\) dropped.*/\1/p' <<<"$report")
live_ok=1
if ((rc != 0)); then
    echo "interop: paper-live: the reading viewer failed (exit $rc)" >&2
    live_ok=0
fi
if ((plant_rc != 0)); then
    cat "$live_err" >&2
    echo "interop: paper-live: 'plant run --live' exit $plant_rc" >&2
    live_ok=0
fi
if ! cmp -s "$WORK/paper.mcap" "$live_mcap"; then
    echo "interop: paper-live: the recording is not byte-identical to the run without --live" >&2
    live_ok=0
fi
if [[ ! $report =~ ^plant:\ live:\ 2\ client ]] || ! ((${dropped:-0} > 0)); then
    echo "interop: paper-live: expected 2 clients and the stalled one's drops counted: '$report'" >&2
    cat "$WORK/stall.log" >&2
    live_ok=0
fi
echo "interop: paper-live: ${report#plant: live: }; recording byte-identical: $( ((live_ok)) && echo yes || echo NO) ($((SECONDS - t0)) s)"
((live_ok)) || status=1

if ((status == 0)); then
    echo "interop: OK, ${#runs[@]} recordings read by both readers, their scenes valid, a live run watched ($((SECONDS - START)) s)"
else
    echo "interop: FAILED: a reader failed (see above) ($((SECONDS - START)) s)" >&2
fi
exit "$status"
