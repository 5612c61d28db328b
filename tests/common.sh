# Shared by the cross-check scripts (tests/sumo/check_recording.sh,
# tests/sumo/check_corridor.sh, tests/interop/check.sh): sourced, never run. Each
# script defines `die MESSAGE` (print with its own name, exit 2) before sourcing.

# The plant binary and its two siblings are built, and the plant has `inspect SUB`.
require_binaries() {
    local plant=$1 sub=${2:-}
    [[ -x $plant ]] || die "$plant is missing or not executable: build it first with 'cargo build --release'"
    local sibling
    for sibling in rsu vehicle; do
        [[ -x $(dirname "$plant")/$sibling ]] ||
            die "$(dirname "$plant")/$sibling is missing: 'cargo build --release' builds it"
    done
    if [[ -n $sub ]]; then
        "$plant" inspect "$sub" --help >/dev/null 2>&1 ||
            die "$plant has no 'inspect $sub' subcommand: rebuild it from a tree that has one"
    fi
}

# SUMO's release every cross-check is measured with.
SUMO_VERSION=1.28.0

# Make sure the virtualenv VENV holds exactly eclipse-sumo==$SUMO_VERSION (installing
# it if not, about 530 MB); NAME prefixes the progress lines.
ensure_sumo_venv() {
    local venv=$1 name=$2
    local py=$venv/bin/python
    if ! have_sumo "$py"; then
        command -v python3 >/dev/null || die "python3 not found (needed for the SUMO virtualenv)"
        if [[ ! -x $py ]]; then
            echo "$name: creating the virtualenv $venv"
            python3 -m venv "$venv" || die "could not create the virtualenv $venv"
        fi
        echo "$name: installing eclipse-sumo==$SUMO_VERSION into $venv (about 530 MB)"
        "$py" -m pip install --quiet "eclipse-sumo==$SUMO_VERSION" ||
            die "pip could not install eclipse-sumo==$SUMO_VERSION into $venv"
        have_sumo "$py" || die "$venv has no working eclipse-sumo==$SUMO_VERSION after the install"
    fi
}

have_sumo() {
    [[ -x $1 ]] && "$1" - "$SUMO_VERSION" <<'PY' >/dev/null 2>&1
import sys
from importlib.metadata import version
import sumo  # noqa: F401  (the eclipse-sumo package)
sys.exit(0 if version("eclipse-sumo") == sys.argv[1] else 1)
PY
}
