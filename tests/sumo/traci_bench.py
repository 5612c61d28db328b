#!/usr/bin/env python3
"""Our emulator against the peers' way: the paper's 16 cars in SUMO, stepped over TraCI.

    traci_bench.py --work DIR [--plant PATH] [--reps 3] [--sumo-bin DIR]

One invocation, repetitions interleaved, so that the machine's noise falls on both:

- **ours**: `plant run` on the paper fleet under Coop-EAD (recording on, as a user runs
  it): 18 processes in lockstep over iceoryx2. The loop's sim s / wall s from the run's
  manifest, and the whole command's wall time.
- **SUMO over TraCI**: the same road, signal plan and cars (each car's lane, position and
  speed read from the fleet our recording holds), SUMO 1.28 from PyPI driving Krauss, at
  the same 10 ms step, for as many steps as our run took, with a controller in the loop
  as a TraCI user writes one: every step `simulationStep`, then for every vehicle its
  speed, lane position and leader read and a speed command sent (`setSpeed(-1)`: SUMO's
  own model keeps driving, so the traffic is SUMO's; the point is the cost of the
  loop). The loop's sim s / wall s, and the whole script's side (start-up included).
- **SUMO alone**: the same scenario run by the `sumo` binary without TraCI, for the
  cost of the simulation itself.

It prints a Markdown table (medians over the repetitions, min in brackets); BENCHMARKS.md
("Against SUMO over TraCI") keeps the method and the results. Exit 2 when something
could not be run.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import statistics
import sys
import time
import tomllib
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import corridor_check as cc  # noqa: E402  (the corridor builder, shared)

ROOT = cc.ROOT
STEP_S = 0.01


def log(msg: str) -> None:
    print(f"traci_bench: {msg}", file=sys.stderr, flush=True)


def ours(plant: str, work: Path) -> dict:
    """One `plant run` of the paper fleet: the loop's speed, the command's wall time."""
    out = work / "paper.mcap"
    t0 = time.perf_counter()
    cc.run(
        [plant, "run", str(ROOT / "fleets" / "paper.toml"), "--policy", "coop", "--quiet",
         "--force", "--out", str(out)],
        work / "plant.log", "plant run", cwd=ROOT,
    )
    whole = time.perf_counter() - t0
    manifest = json.loads(Path(str(out) + ".run.json").read_text())
    loop = manifest["loop"]
    return {"ticks": int(loop["ticks"]), "loop_speed": float(loop["sim_s_per_wall_s"]), "whole_s": whole}


def scenario(work: Path, bins: Path) -> Path:
    """Our recording's released fleet, built in SUMO (every car driven by Krauss)."""
    fleet = tomllib.loads(cc.mcap_attachment(work / "paper.mcap", "fleet.toml").decode())
    for c in fleet.get("car", []):
        c["kind"] = "hv"
    # SUMO's cars: the corridor check's (Krauss acts, nothing clips it).
    fleet["vehicle_defaults"].update(cc.VEHICLE)
    # The paper's one-signal form, as the corridor form builds it (shared/src/fleet/
    # intersection.rs reads both).
    if "intersection" not in fleet:
        road = fleet["road"]
        fleet["intersection"] = [
            {"id": 1, "stop_line_m": road.get("stop_line_m", 0.0), "signal": fleet.pop("signal")}
        ]
        road.setdefault("entry_distance_m", max(float(c["distance_m"]) for c in fleet["car"]))
    sdir = work / "sumo"
    sdir.mkdir(exist_ok=True)
    cc.build_sumo(fleet, "krauss", STEP_S, sdir, bins)
    return sdir


def sumo_args(bins: Path, sdir: Path, end_s: float) -> list[str]:
    return [
        str(bins / "sumo"),
        "--net-file", str(sdir / "net.net.xml"),
        "--route-files", str(sdir / "routes.rou.xml"),
        "--additional-files", str(sdir / "tls.add.xml"),
        "--step-length", repr(STEP_S),
        "--end", repr(end_s),
        "--time-to-teleport", "-1",
        "--no-step-log", "true",
        "--no-warnings", "true",
    ]


def traci_loop(bins: Path, sdir: Path, steps: int) -> dict:
    """SUMO stepped over TraCI with a controller in the loop (see the module doc)."""
    tools = bins.parent / "tools"
    if str(tools) not in sys.path:
        sys.path.append(str(tools))
    try:
        import traci  # noqa: PLC0415 (SUMO's, under SUMO_HOME/tools)
    except ImportError as e:
        raise cc.Failure(f"traci not found under {tools}: {e}")
    t0 = time.perf_counter()
    # traci prints its connection retries on stdout, which holds the table.
    with contextlib.redirect_stdout(sys.stderr):
        traci.start(sumo_args(bins, sdir, steps * STEP_S + 1.0))
    t_loop = time.perf_counter()
    commands = 0
    for _ in range(steps):
        traci.simulationStep()
        for vid in traci.vehicle.getIDList():
            traci.vehicle.getSpeed(vid)
            traci.vehicle.getLanePosition(vid)
            traci.vehicle.getLeader(vid, 100.0)
            traci.vehicle.setSpeed(vid, -1)
            commands += 1
    loop = time.perf_counter() - t_loop
    traci.close()
    return {
        "loop_speed": steps * STEP_S / loop,
        "whole_s": time.perf_counter() - t0,
        "commands": commands,
    }


def sumo_alone(bins: Path, sdir: Path, steps: int, work: Path) -> dict:
    t0 = time.perf_counter()
    cc.run(sumo_args(bins, sdir, steps * STEP_S), work / "sumo-alone.log", "sumo")
    whole = time.perf_counter() - t0
    return {"loop_speed": steps * STEP_S / whole, "whole_s": whole}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--plant", default=os.environ.get("PLANT", str(ROOT / "target" / "release" / "plant")))
    ap.add_argument("--work", required=True, help="work directory")
    ap.add_argument("--reps", type=int, default=3)
    ap.add_argument("--sumo-bin", default=None, help="directory holding sumo and netconvert")
    args = ap.parse_args()
    if args.reps < 1:
        log("--reps must be at least 1")
        return 2
    work = Path(args.work)
    work.mkdir(parents=True, exist_ok=True)
    rows: dict[str, list[dict]] = {"ours": [], "traci": [], "alone": []}
    try:
        bins = cc.sumo_home(args.sumo_bin)
        sdir = None
        for rep in range(args.reps):
            log(f"repetition {rep + 1} of {args.reps}")
            rows["ours"].append(ours(args.plant, work))
            steps = rows["ours"][-1]["ticks"]
            if sdir is None:
                sdir = scenario(work, bins)
            rows["traci"].append(traci_loop(bins, sdir, steps))
            rows["alone"].append(sumo_alone(bins, sdir, steps, work))
    except cc.Failure as e:
        log(str(e))
        return 2
    steps = rows["ours"][0]["ticks"]
    print(f"The paper scenario, 16 cars, {steps} steps of 10 ms ({steps * STEP_S:.2f} s of sim time), "
          f"{args.reps} repetitions interleaved; median [min]:\n")
    print("| system | loop: sim s / wall s | whole: wall s |")
    print("|---|---|---|")
    names = {
        "ours": "ours: plant run, Coop-EAD, 18 processes, recording on",
        "traci": "SUMO 1.28 over TraCI, a controller reading and commanding every car each step",
        "alone": "SUMO 1.28 alone (no TraCI, no controller)",
    }
    for key, name in names.items():
        speed = [r["loop_speed"] for r in rows[key]]
        whole = [r["whole_s"] for r in rows[key]]
        print(f"| {name} | {statistics.median(speed):.1f} [{min(speed):.1f}] | "
              f"{statistics.median(whole):.2f} [{min(whole):.2f}] |")
    ratio = statistics.median(r["loop_speed"] for r in rows["ours"]) / statistics.median(
        r["loop_speed"] for r in rows["traci"]
    )
    per_step = statistics.median(r["commands"] for r in rows["traci"]) / steps
    print(f"\nours / SUMO over TraCI (loop speed): {ratio:.2f}; the TraCI controller commanded "
          f"{per_step:.1f} cars a step on average (cars leave once their trip ends)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
