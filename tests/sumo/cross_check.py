#!/usr/bin/env python3
"""Cross-check our per-trip fuel and CO2 against Eclipse SUMO's emissionsDrivingCycle.

Inputs:
  TRAJ_DIR   a directory of trajectory CSVs, one per car, named car_<id>.csv (what
             `plant inspect export FILE --csv DIR` writes) or <id>.csv, with a header
             holding at least  time_s,speed_mps,accel_mps2  (s, m/s, m/s^2); other
             columns (lane, distance_to_stop_line_m, mode, ...) are ignored
  --ours F   our per-car totals as JSON, either the export's emissions.json
             {"class": .., "step_s": .., "cars": {"<id>": {"fuel_g": .., "co2_g": .., "class": ..}}}
             or the bare {"<id>": {"fuel_g": .., "co2_g": .., ...}}

The emission class of a car is its "class" in --ours, else --class, else the top-level
"class" of --ours, else PC_petrol_Euro-4. The step is --dt, else "step_s" of --ours,
else taken from the time column.

For each car the script writes SUMO's timeline input (`time;speed;accel`, no header),
runs `emissionsDrivingCycle -e HBEFA4/<class>`, reads the per-row rates (mg/s) and
integrates them itself over the trajectory's own time steps (the tool's printed sums
assume 1 s rows): row k holds for t[k+1] - t[k], the last row for the step before it,
which on a uniform grid is exactly our `integrate` (sum of rate * dt).

With --ours the last line is a summary, `summary: N car(s), max |ours - SUMO| / SUMO:
fuel_g X % (car A), co2_g Y % (car B), tolerance T % -> OK|FAIL`.

Exit status: 0 when every car's fuel and CO2 agree within --tolerance (default 5 %),
1 when any differs, 2 on a usage or tool error. Without --ours it only prints (and with
--json-out writes) SUMO's totals.

The tool is found in the `eclipse-sumo` pip package (`import sumo; sumo.SUMO_HOME`),
else under $SUMO_HOME/bin, else on PATH; --sumo-bin overrides.
"""

import argparse
import csv
import json
import math
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

# Columns of emissionsDrivingCycle's -o output (SUMO 1.28.0):
# time;speed;accel;slope;CO;CO2;HC;PMx;NOx;fuel;electricity  (rates in mg/s, fuel in mg/s)
DEFAULT_CLASS = "PC_petrol_Euro-4"
COLUMNS = ["time", "speed", "accel", "slope", "CO", "CO2", "HC", "PMx", "NOx", "fuel", "electricity"]
POLLUTANTS = {"fuel_g": "fuel", "co2_g": "CO2", "co_g": "CO", "hc_g": "HC", "nox_g": "NOx", "pm_g": "PMx"}


def find_tool(explicit):
    if explicit:
        return explicit
    candidates = []
    try:
        import sumo  # the eclipse-sumo pip package

        candidates.append(Path(sumo.SUMO_HOME) / "bin" / "emissionsDrivingCycle")
    except ImportError:
        pass
    if os.environ.get("SUMO_HOME"):
        candidates.append(Path(os.environ["SUMO_HOME"]) / "bin" / "emissionsDrivingCycle")
    for c in candidates:
        if c.is_file():
            return str(c)
    found = shutil.which("emissionsDrivingCycle")
    if found:
        return found
    sys.exit("cross_check: emissionsDrivingCycle not found; pip install eclipse-sumo, or pass --sumo-bin")


def car_id(path):
    """`car_7.csv` (the export's name) and `7.csv` are both car "7"."""
    stem = path.stem
    return stem[len("car_"):] if stem.startswith("car_") else stem


def read_ours(path):
    """(per-car totals, top-level class or None, step_s or None) from --ours."""
    doc = json.loads(path.read_text())
    if not isinstance(doc, dict):
        raise ValueError(f"{path}: expected a JSON object")
    if isinstance(doc.get("cars"), dict):
        return doc["cars"], doc.get("class"), doc.get("step_s")
    return doc, None, None


def read_trajectory(path, dt):
    with open(path, newline="") as f:
        reader = csv.DictReader(f)
        want = {"time_s", "speed_mps", "accel_mps2"}
        if not reader.fieldnames or not want.issubset(reader.fieldnames):
            raise ValueError(f"{path}: header must contain {sorted(want)}, has {reader.fieldnames}")
        try:
            rows = [(float(r["time_s"]), float(r["speed_mps"]), float(r["accel_mps2"])) for r in reader]
        except (TypeError, ValueError) as e:
            raise ValueError(f"{path}: line {reader.line_num}: {e}") from None
    if len(rows) < (1 if dt is not None else 2):
        raise ValueError(f"{path}: needs at least {1 if dt is not None else 2} row(s) (has {len(rows)})")
    for (t0, _, _), (t1, _, _) in zip(rows, rows[1:]):
        if not t1 > t0:
            raise ValueError(f"{path}: time must increase ({t0} then {t1})")
    return rows


def step_lengths(times, dt):
    if dt is not None:
        return [dt] * len(times)
    steps = [b - a for a, b in zip(times, times[1:])]
    return steps + [steps[-1]]


def sumo_totals(tool, emission_class, rows, dt, workdir, car):
    if not rows:  # a trip with no sample (only possible with a known --dt): nothing emitted
        return {k: 0.0 for k in POLLUTANTS}
    timeline = workdir / f"{car}.timeline.csv"
    out = workdir / f"{car}.out.csv"
    # repr keeps every digit of speed and acceleration, so SUMO sees our exact samples.
    timeline.write_text("".join(f"{t:.6f};{v!r};{a!r}\n" for t, v, a in rows))
    cmd = [tool, "--timeline-file", str(timeline), "--emission-class", f"HBEFA4/{emission_class}",
           "--output", str(out), "--no-warnings"]
    done = subprocess.run(cmd, capture_output=True, text=True)
    if done.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} failed ({done.returncode}):\n{done.stdout}{done.stderr}")
    with open(out) as f:
        out_rows = [line.strip().split(";") for line in f if line.strip()]
    if len(out_rows) != len(rows):
        raise RuntimeError(f"{car}: SUMO wrote {len(out_rows)} rows for {len(rows)} input rows")
    totals = {k: 0.0 for k in POLLUTANTS}
    for (t, v, a), r, step in zip(rows, out_rows, step_lengths([t for t, _, _ in rows], dt)):
        if len(r) != len(COLUMNS):
            raise RuntimeError(f"{car}: unexpected SUMO output row {r} (expected {COLUMNS})")
        # Guard against a change of column order: SUMO echoes speed and acceleration.
        if abs(float(r[1]) - v) > 1e-4 * max(1.0, abs(v)) or abs(float(r[2]) - a) > 1e-4 * max(1.0, abs(a)):
            raise RuntimeError(f"{car}: SUMO row {r} does not echo speed {v} / accel {a}")
        for key, col in POLLUTANTS.items():
            totals[key] += float(r[COLUMNS.index(col)]) / 1000.0 * step  # mg/s * s -> g
    return totals


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("traj_dir", type=Path, help="directory of car_<id>.csv (or <id>.csv) trajectories")
    p.add_argument("--ours", type=Path, help="JSON of our per-car totals to compare with")
    p.add_argument("--class", dest="emission_class",
                   help="HBEFA4 class without the HBEFA4/ prefix, for cars whose class --ours does "
                        f"not give (default: the class of --ours, else {DEFAULT_CLASS})")
    p.add_argument("--dt", type=float,
                   help="constant step in s (default: step_s of --ours, else from the time column)")
    p.add_argument("--tolerance", type=float, default=0.05, help="relative tolerance (default 0.05)")
    p.add_argument("--sumo-bin", help="path to emissionsDrivingCycle")
    p.add_argument("--json-out", type=Path, help="write SUMO's per-car totals (g) here")
    p.add_argument("--keep", type=Path, help="keep SUMO's input and output files in this directory")
    args = p.parse_args()

    tool = find_tool(args.sumo_bin)
    files = sorted(args.traj_dir.glob("*.csv"))
    if not files:
        print(f"cross_check: no *.csv in {args.traj_dir}", file=sys.stderr)
        return 2
    ours, ours_class, ours_step = None, None, None
    if args.ours:
        try:
            ours, ours_class, ours_step = read_ours(args.ours)
        except (ValueError, OSError) as e:
            print(f"cross_check: --ours {args.ours}: {e}", file=sys.stderr)
            return 2
    dt = args.dt if args.dt is not None else (float(ours_step) if ours_step is not None else None)
    fallback_class = args.emission_class or ours_class or DEFAULT_CLASS
    ids = [car_id(f) for f in files]
    if len(set(ids)) != len(ids):
        print(f"cross_check: two trajectories name the same car in {args.traj_dir}", file=sys.stderr)
        return 2

    workdir = args.keep or Path(tempfile.mkdtemp(prefix="sumo-cross-check-"))
    workdir.mkdir(parents=True, exist_ok=True)
    sumo = {}
    failures = []
    worst = {}  # key -> (relative difference, car)
    try:
        for path, car in zip(files, ids):
            rows = read_trajectory(path, dt)
            mine = ours.get(car) if ours is not None else None
            emission_class = (mine or {}).get("class") or fallback_class
            sumo[car] = sumo_totals(tool, emission_class, rows, dt, workdir, car)
            s = sumo[car]
            line = f"{car}: SUMO fuel {s['fuel_g']:.4f} g  CO2 {s['co2_g']:.4f} g"
            if emission_class != fallback_class:
                line += f"  ({emission_class})"
            if ours is not None:
                if car not in ours:
                    failures.append(f"{car}: missing from {args.ours}")
                    print(line + "  (no totals of ours)")
                    continue
                parts = []
                # Fuel and CO2 always; CO, HC, NOx and PM where our totals have them.
                for key in [k for k in POLLUTANTS if k in ("fuel_g", "co2_g") or k in ours[car]]:
                    o, t = float(ours[car][key]), s[key]
                    signed = (o - t) / abs(t) if t != 0 else (0.0 if o == 0 else math.inf)
                    rel = abs(signed)
                    if key not in worst or not rel <= worst[key][0]:
                        worst[key] = (rel, car)
                    parts.append(f"{key} ours {o:.4f} ({100 * signed:+.4f} %)")
                    if not rel <= args.tolerance:
                        failures.append(f"{car}: {key} ours {o} vs SUMO {t} ({100 * rel:.3f} %)")
                line += "  |  " + "  ".join(parts)
            print(line)
        if ours is not None:
            for car in sorted(set(ours) - set(sumo)):
                failures.append(f"{car}: in {args.ours} but no trajectory")
    except (ValueError, RuntimeError, OSError, KeyError, TypeError, AttributeError) as e:
        print(f"cross_check: {e}", file=sys.stderr)
        return 2
    finally:
        if args.keep is None:
            shutil.rmtree(workdir, ignore_errors=True)

    if args.json_out:
        args.json_out.write_text(json.dumps(sumo, indent=1, sort_keys=True) + "\n")
    if failures:
        print(f"FAIL (tolerance {100 * args.tolerance:g} %):", *failures, sep="\n  ")
    if ours is not None:
        spread = ", ".join(f"{key} {100 * rel:.4g} % (car {car})" for key in POLLUTANTS if key in worst
                           for rel, car in [worst[key]])
        print(f"summary: {len(sumo)} car(s), max |ours - SUMO| / SUMO: {spread or '-'}, "
              f"tolerance {100 * args.tolerance:g} % -> {'FAIL' if failures else 'OK'}")
    if failures:
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
