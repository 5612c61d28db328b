#!/usr/bin/env python3
"""Our long-format exports read by SUMO's own sumolib (from the PyPI eclipse-sumo package).

Inputs (what `plant inspect export FILE --csv DIR --long-csv F --fcd F` writes):
  --fcd F        the trajectories as SUMO floating car data XML
  --long-csv F   one row per car and tick: time_s,id,kind,x_m,lane,speed_mps,...
  --csv-dir D    the per-car CSVs (car_<id>.csv) and emissions.json

Checks, each a line of output:
  1. sumolib reads every <vehicle> of every <timestep> of the FCD (as a SUMO user's
     script reads `sumo --fcd-output`), one per long-CSV row, with the same time, id,
     type, x, lane, speed and acceleration;
  2. the long CSV holds exactly the per-car CSVs' samples (same times and speeds, car
     by car);
  3. each car's fuel_g and co2_g columns sum to its trip totals in emissions.json (the
     metrics' numbers) within 1e-9, relative.

The last line is `summary: N vehicle elements, M cars: OK|FAIL`. Exit 0 when all hold,
1 when one fails, 2 on a usage or tool error. sumolib is found under the eclipse-sumo
package's SUMO_HOME/tools, else $SUMO_HOME/tools.
"""

import argparse
import csv
import json
import os
import sys
from collections import defaultdict
from pathlib import Path


def import_sumolib():
    homes = []
    try:
        import sumo  # the eclipse-sumo pip package

        homes.append(Path(sumo.SUMO_HOME))
    except ImportError:
        pass
    if os.environ.get("SUMO_HOME"):
        homes.append(Path(os.environ["SUMO_HOME"]))
    for home in homes:
        tools = home / "tools"
        if tools.is_dir() and str(tools) not in sys.path:
            sys.path.append(str(tools))
    try:
        import sumolib  # noqa: PLC0415 (found only under SUMO_HOME/tools)
    except ImportError as e:
        print(f"fcd_check: sumolib not found (eclipse-sumo installed?): {e}", file=sys.stderr)
        sys.exit(2)
    return sumolib


def same(a: str, b: str) -> bool:
    """Two numbers as written by the export: equal as floats."""
    return float(a) == float(b)


def check_fcd(sumolib, fcd: Path, rows: list[dict]) -> list[str]:
    problems = []
    n = 0
    for step in sumolib.xml.parse(str(fcd), "timestep"):
        for v in step.vehicle or []:
            if n >= len(rows):
                problems.append(f"the FCD has more vehicle elements than the long CSV's {len(rows)} rows")
                return problems
            r = rows[n]
            n += 1
            pairs = [
                ("time", step.time, r["time_s"]),
                ("x", v.x, r["x_m"]),
                ("speed", v.speed, r["speed_mps"]),
                ("acceleration", v.acceleration, r["accel_mps2"]),
            ]
            bad = [f"{name} {a} != {b}" for name, a, b in pairs if not same(a, b)]
            if v.id != r["id"] or v.type != r["kind"] or v.lane != r["lane"]:
                bad.append(f"id/type/lane {v.id}/{v.type}/{v.lane} != {r['id']}/{r['kind']}/{r['lane']}")
            if bad and len(problems) < 5:
                problems.append(f"vehicle element {n} (car {r['id']} at {r['time_s']} s): " + "; ".join(bad))
    if n != len(rows):
        problems.append(f"sumolib read {n} vehicle elements, the long CSV has {len(rows)} rows")
    print(f"1. sumolib read {n} vehicle elements from {fcd.name}: {'OK' if not problems else 'FAIL'}")
    return problems


def check_per_car(rows: list[dict], csv_dir: Path) -> list[str]:
    by_car = defaultdict(list)
    for r in rows:
        by_car[r["id"]].append((r["time_s"], r["speed_mps"]))
    problems = []
    files = sorted(csv_dir.glob("car_*.csv"))
    for f in files:
        car = f.stem.removeprefix("car_")
        with f.open(newline="") as fh:
            theirs = [(r["time_s"], r["speed_mps"]) for r in csv.DictReader(fh)]
        if by_car.get(car, []) != theirs:
            problems.append(f"car {car}: the long CSV's {len(by_car.get(car, []))} samples differ from {f.name}'s {len(theirs)}")
    missing = set(by_car) - {f.stem.removeprefix("car_") for f in files}
    if missing:
        problems.append(f"cars in the long CSV without a per-car CSV: {sorted(missing)}")
    print(f"2. the long CSV holds the {len(files)} per-car CSVs' samples: {'OK' if not problems else 'FAIL'}")
    return problems


def check_totals(rows: list[dict], emissions: Path) -> list[str]:
    totals = json.loads(emissions.read_text())["cars"]
    sums = defaultdict(lambda: [0.0, 0.0])
    for r in rows:
        s = sums[r["id"]]
        s[0] += float(r["fuel_g"])
        s[1] += float(r["co2_g"])
    problems = []
    worst = 0.0
    for car, t in totals.items():
        for (name, ours), total in zip((("fuel_g", sums[car][0]), ("co2_g", sums[car][1])), (t["fuel_g"], t["co2_g"])):
            rel = abs(ours - total) / abs(total) if total else abs(ours)
            worst = max(worst, rel)
            if rel > 1e-9:
                problems.append(f"car {car}: {name} sums to {ours}, the trip total is {total}")
    print(f"3. per-step fuel and CO2 sum to the trip totals (worst {worst:.1e}, relative): {'OK' if not problems else 'FAIL'}")
    return problems


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--fcd", type=Path, required=True)
    ap.add_argument("--long-csv", type=Path, required=True)
    ap.add_argument("--csv-dir", type=Path, required=True)
    args = ap.parse_args()
    for p in (args.fcd, args.long_csv, args.csv_dir / "emissions.json"):
        if not p.is_file():
            print(f"fcd_check: {p}: no such file", file=sys.stderr)
            return 2
    sumolib = import_sumolib()
    with args.long_csv.open(newline="") as fh:
        rows = list(csv.DictReader(fh))
    problems = check_fcd(sumolib, args.fcd, rows)
    problems += check_per_car(rows, args.csv_dir)
    problems += check_totals(rows, args.csv_dir / "emissions.json")
    for p in problems:
        print(f"   {p}")
    cars = len({r["id"] for r in rows})
    print(f"summary: {len(rows)} vehicle elements, {cars} cars: {'OK' if not problems else 'FAIL'}")
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
