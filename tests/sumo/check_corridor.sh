#!/usr/bin/env bash
# Cross-check of all-human traffic on the example arterial against Eclipse SUMO
# (tests/sumo/README.md, "Corridor: all-human traffic against SUMO").
#
#   bash tests/sumo/check_corridor.sh [corridor_check.py options]   (after `cargo build --release`)
#
# 1. makes a virtualenv at ${SUMO_VENV:-/tmp/sumo-venv} with eclipse-sumo==1.28.0 unless
#    it already has exactly that version (the only install; the recording is read
#    without an MCAP package),
# 2. runs corridor_check.py: for IDM and for Krauss, an all-human fleet made from
#    fleets/arterial.toml is recorded with `plant run` and replayed in SUMO (same net,
#    signals, demand, model and parameters),
# 3. prints one summary line per model and exits 0 when mean travel time (5 %), mean
#    stops per car (10 %) and cars per green per lane (1) agree for both, 1 when one
#    does not, 2 if something could not be run.
#
# Environment: SUMO_VENV (the virtualenv), PLANT (default target/release/plant),
# CHECK_CORRIDOR_DIR (work here and keep the fleets, recordings, SUMO inputs and
# outputs; default a temp dir, removed), VERBOSE=1 (per-green rows and per-car figures
# even when all is well). Options after the script go to corridor_check.py, e.g.
# `--models idm --human decel_mps2=1.5` (Treiber's city driver as it is).
set -euo pipefail

die() {
    echo "check_corridor: $*" >&2
    exit 2
}

ROOT=$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)
PLANT=${PLANT:-$ROOT/target/release/plant}
VENV=${SUMO_VENV:-/tmp/sumo-venv}
CHECK=$ROOT/tests/sumo/corridor_check.py

# shellcheck source=../common.sh
source "$ROOT/tests/common.sh"
require_binaries "$PLANT" metrics

# 1. SUMO's tools.
PY=$VENV/bin/python
ensure_sumo_venv "$VENV" check_corridor
# The check reads TOML with the standard library's tomllib.
"$PY" -c 'import sys; sys.exit(0 if sys.version_info >= (3, 11) else 1)' ||
    die "$PY is older than Python 3.11 (no tomllib): make $VENV with a newer python3"

# Work directory: kept if the caller chose it, else removed on any exit.
args=()
if [[ -n ${CHECK_CORRIDOR_DIR:-} ]]; then
    WORK=$CHECK_CORRIDOR_DIR
    mkdir -p "$WORK"
else
    WORK=$(mktemp -d "${TMPDIR:-/tmp}/check-corridor.XXXXXX")
    trap 'rm -rf "$WORK"' EXIT
    trap 'exit 130' INT
    trap 'exit 143' TERM
    # Each recording is about 300 MB: gone once its figures are read.
    args+=(--drop-recordings)
fi
[[ ${VERBOSE:-0} == 1 ]] && args+=(--verbose)

# 2. and 3.
rc=0
PLANT=$PLANT "$PY" "$CHECK" --work "$WORK" --plant "$PLANT" --json-out "$WORK/corridor_check.json" \
    "${args[@]}" "$@" || rc=$?
case $rc in
0) echo "check_corridor: OK, ours and SUMO agree within the tolerances" ;;
1) echo "check_corridor: FAILED (exit 1): a figure differs from SUMO beyond its tolerance" >&2 ;;
*)
    echo "check_corridor: FAILED (exit $rc): something could not be run" >&2
    rc=2
    ;;
esac
exit "$rc"
