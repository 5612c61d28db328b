#!/usr/bin/env bash
# Cross-check of recorded runs against Eclipse SUMO (tests/sumo/README.md).
#
#   bash tests/sumo/check_recording.sh        (after `cargo build --release`)
#
# 1. makes a virtualenv at ${SUMO_VENV:-/tmp/sumo-venv} with eclipse-sumo==1.28.0 unless
#    it already has exactly that version (the only install),
# 2. records the paper fleet with Ego-EAD and with Coop-EAD (`plant run`),
# 3. exports each recording (`plant inspect export FILE --csv DIR`: car_<id>.csv and
#    emissions.json; `--long-csv` and `--fcd`: every car in one CSV and as SUMO FCD
#    XML) and runs cross_check.py on it,
# 4. reads the FCD and the long CSV back with SUMO's sumolib (fcd_check.py),
# 5. prints the summary lines per recording and exits 1 if any car's fuel or CO2
#    differs from SUMO by more than 5 % or fcd_check finds a difference, 2 if
#    something could not be run.
#
# Environment: SUMO_VENV (the virtualenv), PLANT (default target/release/plant),
# CHECK_RECORDING_DIR (work here and keep the files; default a temp dir, removed),
# VERBOSE=1 (print cross_check's per-car lines even when all is well).
set -euo pipefail

TOLERANCE=0.05 # the 5 % of the README
TOLERANCE_PCT=5

die() {
    echo "check_recording: $*" >&2
    exit 2
}

ROOT=$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)
PLANT=${PLANT:-$ROOT/target/release/plant}
VENV=${SUMO_VENV:-/tmp/sumo-venv}
CROSS_CHECK=$ROOT/tests/sumo/cross_check.py
FCD_CHECK=$ROOT/tests/sumo/fcd_check.py

# shellcheck source=../common.sh
source "$ROOT/tests/common.sh"
require_binaries "$PLANT" export

# 1. SUMO's tools.
PY=$VENV/bin/python
ensure_sumo_venv "$VENV" check_recording

# Work directory: kept if the caller chose it, else removed on any exit.
if [[ -n ${CHECK_RECORDING_DIR:-} ]]; then
    WORK=$CHECK_RECORDING_DIR
    mkdir -p "$WORK"
else
    WORK=$(mktemp -d "${TMPDIR:-/tmp}/check-recording.XXXXXX")
    trap 'rm -rf "$WORK"' EXIT
    trap 'exit 130' INT
    trap 'exit 143' TERM
fi

status=0
for policy in ego coop; do
    name=paper-$policy
    mcap=$WORK/$name.mcap
    dir=$WORK/$name
    log=$WORK/$name.log
    cc_log=$WORK/$name.cross_check.log
    rm -rf "$dir" "$mcap" "$mcap.run.json" "$log" "$cc_log" "$WORK/$name".{long.csv,fcd.xml,fcd_check.log}

    # 2. The run (the paper fleet is the default; the table goes to the log).
    if ! (cd "$ROOT" && "$PLANT" run --quiet --policy "$policy" --out "$mcap") >"$log" 2>&1; then
        cat "$log" >&2
        die "$name: 'plant run --policy $policy' failed"
    fi

    # 3. Export, then SUMO on the same trajectories.
    if ! "$PLANT" inspect export "$mcap" --csv "$dir" --long-csv "$WORK/$name.long.csv" \
        --fcd "$WORK/$name.fcd.xml" >>"$log" 2>&1; then
        cat "$log" >&2
        die "$name: 'plant inspect export' failed"
    fi
    [[ -f $dir/emissions.json ]] || die "$name: the export wrote no $dir/emissions.json"
    read -r class step < <("$PY" - "$dir/emissions.json" <<'EOF'
import json, sys
d = json.load(open(sys.argv[1]))
print(d.get("class") or "-", d["step_s"])
EOF
    ) || die "$name: cannot read class and step_s from $dir/emissions.json"
    args=(--ours "$dir/emissions.json" --dt "$step" --tolerance "$TOLERANCE")
    # A mixed fleet has no common class: cross_check then takes each car's own.
    shown_class=$class
    if [[ $class == - ]]; then
        shown_class="per car"
    else
        args+=(--class "$class")
    fi

    rc=0
    "$PY" "$CROSS_CHECK" "$dir" "${args[@]}" >"$cc_log" 2>&1 || rc=$?
    summary=$(grep '^summary: ' "$cc_log" | tail -n 1 || true)
    if ((rc != 0)) || [[ ${VERBOSE:-0} == 1 ]]; then
        # The per-car lines and the reasons, for the CI log.
        echo "--- $name: cross_check.py (exit $rc) ---" >&2
        grep -v '^summary: ' "$cc_log" >&2 || true
    fi
    summary=${summary#summary: }
    echo "$name (class $shown_class, step $step s): ${summary:-no summary from cross_check.py}"
    if ((rc == 1)); then
        status=$((status > 1 ? status : 1))
    elif ((rc != 0)); then
        [[ -n $summary ]] || echo "$name: cross_check.py failed (exit $rc)" >&2
        status=2
    fi

    # 4. The long CSV and the FCD XML, read back by SUMO's sumolib.
    rc=0
    "$PY" "$FCD_CHECK" --fcd "$WORK/$name.fcd.xml" --long-csv "$WORK/$name.long.csv" --csv-dir "$dir" \
        >"$WORK/$name.fcd_check.log" 2>&1 || rc=$?
    if ((rc != 0)) || [[ ${VERBOSE:-0} == 1 ]]; then
        echo "--- $name: fcd_check.py (exit $rc) ---" >&2
        cat "$WORK/$name.fcd_check.log" >&2
    fi
    fcd_summary=$(grep '^summary: ' "$WORK/$name.fcd_check.log" | tail -n 1 || true)
    echo "$name, FCD and long CSV read by sumolib: ${fcd_summary#summary: }"
    if ((rc == 1)); then
        status=$((status > 1 ? status : 1))
    elif ((rc != 0)); then
        status=2
    fi
done

if ((status == 0)); then
    echo "check_recording: OK, every car within $TOLERANCE_PCT % of SUMO"
else
    echo "check_recording: FAILED (exit $status)" >&2
fi
exit "$status"
