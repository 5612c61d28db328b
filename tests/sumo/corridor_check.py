#!/usr/bin/env python3
"""Cross-check of all-human traffic on an arterial against Eclipse SUMO.

    corridor_check.py --work DIR [--fleet fleets/arterial.toml] [--models idm,krauss]
                      [--plant PATH] [--seed 0] [--sumo-seed 42] [--sumo-bin DIR]
                      [--human [MODEL.]KEY=VALUE]... [--reuse] [--drop-recordings]
                      [--json-out FILE] [--verbose]

For each car-following model it makes an all-human fleet from the arterial (every car
`kind = "hv"`, the model and its parameters in `[human]`, the vehicle limits relaxed to
what SUMO has), records it with `plant run`, rebuilds the same corridor, signal plans and
demand (each car's release time, lane, entry speed and position, read from the fleet the
recording released) in SUMO, runs SUMO with the same model and parameters, and compares
what both measure with the same definitions:

- mean travel time over the trips both finished (from the actual entry to the front
  bumper `exit_distance_m` past the last stop line), within 5 %;
- mean stops per car (speed below 0.1 m/s after having been above 0.5 m/s), within 10 %;
- cars through each green of each intersection in each lane (a crossing belongs to the
  green whose [start, end + yellow] holds it; a crossing in red to none), within 1.

Exit 0 when every check holds for every model, 1 when one does not, 2 when something
could not be run (plant, netconvert, sumo, a signal plan SUMO does not reproduce, ...).
tests/sumo/README.md ("Corridor: all-human traffic against SUMO") says what is compared,
how, with which SUMO settings, and every known modelling difference.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import re
import shutil
import struct
import subprocess
import sys
import time
import tomllib
import xml.etree.ElementTree as ET
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]

# Tolerances of the check.
TT_TOL = 0.05  # mean travel time, relative
STOPS_TOL = 0.10  # mean stops per car, relative
GREEN_TOL = 1  # cars per green per lane, absolute

# Our stop count (plant/src/inspect/metrics.rs): a stop is the speed falling below
# HALTING after having been above MOVING (hysteresis); HALTING is SUMO's halting speed.
HALTING_MPS = 0.1
MOVING_MPS = 0.5

# The referee's crossing resolution (plant/src/world/mod.rs, CROSSING_RESOLUTION_S) and
# the green window tolerance (shared/src/signal.rs, GreenWindow::EPS_S).
CROSSING_RESOLUTION_S = 1e-3
WINDOW_EPS_S = 1e-6

# The road before the entry position and past the trip's end, so that no car is
# inserted at or arrives at an edge's end (m).
ENTRY_MARGIN_M = 10.0
EXIT_MARGIN_M = 100.0

# FCD period for the stop count, s (see the README: stops sampled at 0.1 s equal those
# at 0.01 s on our side).
FCD_PERIOD_S = 0.1

# The human drivers, as `[human]` in the fleet (shared/src/driver.rs), and what the
# vehicle is given so that nothing but the model acts: no actuator delay, no jerk bound,
# acceleration and deceleration bounds that never clip the models (d_max = SUMO's
# emergencyDecel of a passenger car).
MODELS = {
    # Treiber and Kesting's city driver, but b = 2.5 m/s^2 instead of 1.5: with 1.5 the
    # yellow has a dilemma zone, which our drivers and SUMO's handle differently (README,
    # "The dilemma zone"); `--human decel_mps2=1.5` runs the city driver as it is.
    "idm": {
        "model": "idm",
        "speed_factor": 1.0,
        "accel_mps2": 1.0,
        "decel_mps2": 2.5,
        "headway_s": 1.0,
        "min_gap_m": 2.0,
        "delta": 4.0,
        "sigma": 0.0,
        "reaction_s": 0.0,
    },
    "krauss": {
        "model": "krauss",
        "speed_factor": 1.0,
        "accel_mps2": 2.6,
        "decel_mps2": 4.5,
        "headway_s": 1.0,
        "min_gap_m": 2.5,
        "delta": 4.0,
        "sigma": 0.5,
        "reaction_s": 0.0,
    },
}
VEHICLE = {
    "a_max_mps2": 5.0,
    "d_max_mps2": 9.0,
    "jerk_max_mps3": 1.0e6,
    "actuator_delay_s": 0.0,
}
# The stop line is a standing obstacle this far before the line for our drivers
# (vehicle/src/human.rs, STOP_SHORT_M).
STOP_SHORT_M = 1.0


class Failure(Exception):
    """Something could not be run or read: exit 2."""


def log(msg: str) -> None:
    print(f"corridor_check: {msg}", file=sys.stderr, flush=True)


# --------------------------------------------------------------------------- fleet


def make_fleet(src: str, model: str) -> str:
    """The arterial's text with every flow all-human, the vehicle limits relaxed and
    `[human]` appended (text edits, so every other key stays as written)."""
    out: list[str] = []
    table = None
    done_flows = 0

    def close_table() -> None:
        nonlocal done_flows
        if table == "flow":
            # Drop trailing blank lines of the table, then add the key to it.
            tail = []
            while out and out[-1].strip() == "":
                tail.append(out.pop())
            out.append("kinds = { hv = 1.0 }  # corridor_check: all human")
            out.extend(tail)
            done_flows += 1

    seen_vd = set()
    for line in src.split("\n"):
        m = re.match(r"\s*\[\[?\s*([A-Za-z0-9_.]+)\s*\]\]?", line)
        if m:
            close_table()
            table = m.group(1)
        if table in ("flow",) and re.match(r"\s*kinds\s*=", line):
            raise Failure("the fleet's [[flow]] already has kinds: expected the plain arterial")
        if table == "human":
            raise Failure("the fleet already has a [human] table: expected the plain arterial")
        if table == "vehicle_defaults":
            m2 = re.match(r"(\s*)([A-Za-z_0-9]+)(\s*=\s*)", line)
            if m2 and m2.group(2) in VEHICLE:
                key = m2.group(2)
                line = f"{m2.group(1)}{key}{m2.group(3)}{VEHICLE[key]!r}  # corridor_check"
                seen_vd.add(key)
        out.append(line)
    close_table()
    if done_flows == 0:
        raise Failure("the fleet has no [[flow]]")
    text = "\n".join(out).rstrip("\n") + "\n"
    missing = [k for k in VEHICLE if k not in seen_vd]
    if missing:
        raise Failure(f"the fleet's [vehicle_defaults] lacks {', '.join(missing)}")
    text += "\n[human]  # corridor_check\n"
    for k, v in MODELS[model].items():
        text += f"{k} = {json.dumps(v)}\n"
    parsed = tomllib.loads(text)
    for k, v in VEHICLE.items():
        assert parsed["vehicle_defaults"][k] == v
    assert all(f.get("kinds") == {"hv": 1.0} for f in parsed["flow"])
    return text


# ---------------------------------------------------------------------- recording


def mcap_attachment(path: Path, name: str) -> bytes:
    """The data of the attachment `name` of an MCAP file. Attachments are top-level
    records of the data section (op 0x09), never compressed; chunks are skipped by
    their length, so this reads a few KB of a file of hundreds of MB."""
    with open(path, "rb") as f:
        if f.read(8) != b"\x89MCAP0\r\n":
            raise Failure(f"{path} is not an MCAP file")
        while True:
            head = f.read(9)
            if len(head) < 9:
                break
            op, length = struct.unpack("<BQ", head)
            if op == 0x09:
                body = f.read(length)
                o = 16  # log_time, create_time
                (n,) = struct.unpack_from("<I", body, o)
                o += 4
                att_name = body[o : o + n].decode()
                o += n
                (n,) = struct.unpack_from("<I", body, o)
                o += 4 + n  # media type
                (n,) = struct.unpack_from("<Q", body, o)
                o += 8
                if att_name == name:
                    return body[o : o + n]
            elif op in (0x02, 0x0A, 0x0B):  # footer / data end / attachment index
                break
            else:
                f.seek(length, 1)
    raise Failure(f"{path} has no attachment {name}")


def run(cmd: list[str], log_path: Path, what: str, cwd: Path | None = None) -> None:
    with open(log_path, "w") as lf:
        rc = subprocess.call(cmd, stdout=lf, stderr=subprocess.STDOUT, cwd=cwd)
    if rc != 0:
        sys.stderr.write(log_path.read_text(errors="replace")[-4000:])
        raise Failure(f"{what} failed (exit {rc}); log: {log_path}")


# ------------------------------------------------------------------------ signals


class Plan:
    """shared/src/signal.rs: at t = offset_s the first phase starts; the plan repeats
    with its cycle in both directions of time."""

    def __init__(self, signal: dict):
        self.offset = float(signal["offset_s"])
        self.phases = [(p["state"], float(p["duration_s"])) for p in signal["phases"]]
        self.cycle = sum(d for _, d in self.phases)

    def locate(self, t: float) -> tuple[int, float]:
        """Phase index and its start holding t."""
        n = math.floor((t - self.offset) / self.cycle)
        start = self.offset + n * self.cycle
        for i, (_, d) in enumerate(self.phases):
            if t < start + d or i + 1 == len(self.phases):
                return i, start
            start += d
        raise AssertionError

    def state_at(self, t: float) -> str:
        return self.phases[self.locate(t)[0]][0]

    def window(self, t: float) -> float | None:
        """Start of the green window whose [start, end + yellow] holds t (the yellow
        directly after a green counts for it), else None (red)."""
        # Windows are looked up around t, with the tolerance at both ends.
        for probe in (t, t - WINDOW_EPS_S, t + WINDOW_EPS_S):
            i, start = self.locate(probe)
            state = self.phases[i][0]
            if state == "green":
                return round(start, 6)
            if state == "yellow":
                j = (i - 1) % len(self.phases)
                if self.phases[j][0] == "green":
                    return round(start - self.phases[j][1], 6)
        return None

    def switches(self, t_end: float) -> list[tuple[float, str]]:
        """Every phase start in [0, t_end], and the state at 0."""
        out = [(0.0, self.state_at(0.0))]
        i, start = self.locate(0.0)
        while True:
            start += self.phases[i][1]
            i = (i + 1) % len(self.phases)
            if start > t_end:
                return out
            out.append((round(start, 6), self.phases[i][0]))


SUMO_STATE = {"red": "r", "green": "G", "yellow": "y"}


# --------------------------------------------------------------------------- SUMO


def sumo_home(explicit: str | None) -> Path:
    if explicit:
        return Path(explicit)
    try:
        import sumo  # the eclipse-sumo package

        return Path(sumo.SUMO_HOME) / "bin"
    except ImportError:
        pass
    if os.environ.get("SUMO_HOME"):
        return Path(os.environ["SUMO_HOME"]) / "bin"
    found = shutil.which("sumo")
    if found:
        return Path(found).parent
    raise Failure("no SUMO: install eclipse-sumo==1.28.0 (check_corridor.sh does) or give --sumo-bin")


def vtype_xml(model: str, h: dict, length_m: float, emergency_decel: float, step_s: float) -> str:
    """SUMO's vehicle type for our driver (README: "SUMO's side, and why each setting")."""
    common = (
        f'length="{length_m!r}" minGap="{h["min_gap_m"]!r}" accel="{h["accel_mps2"]!r}" '
        f'decel="{h["decel_mps2"]!r}" emergencyDecel="{emergency_decel!r}" '
        f'apparentDecel="{h["decel_mps2"]!r}" tau="{h["headway_s"]!r}" '
        f'maxSpeed="50" speedFactor="{h["speed_factor"]!r}" speedDev="0" '
        # Standing at red where ours stands: the stop line is an obstacle STOP_SHORT_M
        # before the line, and our drivers keep minGap to it.
        f'jmStoplineGap="{STOP_SHORT_M + h["min_gap_m"]!r}" '
        # No lane changes at all (ours has none for humans).
        'lcStrategic="-1" lcCooperative="-1" lcSpeedGain="0" lcKeepRight="0" '
        'lcOpposite="0" lcOvertakeRight="0"'
    )
    if model == "idm":
        return (
            f'<vType id="hv" carFollowModel="IDM" {common} delta="{h["delta"]!r}" '
            # One IDM update per simulation step, as ours (one evaluation per tick).
            f'stepping="{step_s!r}" sigma="0"/>'
        )
    return f'<vType id="hv" carFollowModel="Krauss" {common} sigma="{h["sigma"]!r}"/>'


def build_sumo(fleet: dict, model: str, step_s: float, work: Path, bins: Path) -> dict:
    """Net, signal plans and demand of the released fleet; returns what the run and
    the measurements need."""
    road = fleet["road"]
    lanes = list(road["lanes"])
    lines = sorted(fleet["intersection"], key=lambda i: i["stop_line_m"])
    first = lines[0]["stop_line_m"]
    entry = float(road["entry_distance_m"])
    exit_m = float(road["exit_distance_m"])
    vmax = float(road["speed_limit_mps"])
    cars = fleet.get("car", [])
    longest = max([entry] + [float(c["distance_m"]) for c in cars])
    in_len = longest + ENTRY_MARGIN_M

    nodes = ['<node id="start" x="%r" y="0" type="priority"/>' % (first - in_len)]
    for k, i in enumerate(lines):
        nodes.append(
            f'<node id="J{k}" x="{float(i["stop_line_m"])!r}" y="0" '
            'type="traffic_light" tlType="static"/>'
        )
    last = lines[-1]["stop_line_m"]
    nodes.append(f'<node id="end" x="{last + exit_m + EXIT_MARGIN_M!r}" y="0" type="priority"/>')
    edges = []
    edge_ids = ["in"] + [f"b{k}" for k in range(1, len(lines))] + ["out"]
    lengths = [in_len]
    lengths += [
        float(lines[k]["stop_line_m"]) - float(lines[k - 1]["stop_line_m"])
        for k in range(1, len(lines))
    ]
    lengths.append(exit_m + EXIT_MARGIN_M)
    ends = ["start"] + [f"J{k}" for k in range(len(lines))] + ["end"]
    for e, (eid, ln) in enumerate(zip(edge_ids, lengths)):
        edges.append(
            f'<edge id="{eid}" from="{ends[e]}" to="{ends[e + 1]}" numLanes="{len(lanes)}" '
            f'speed="{vmax!r}" length="{ln!r}"/>'
        )
    (work / "net.nod.xml").write_text("<nodes>\n  " + "\n  ".join(nodes) + "\n</nodes>\n")
    (work / "net.edg.xml").write_text("<edges>\n  " + "\n  ".join(edges) + "\n</edges>\n")
    run(
        [
            str(bins / "netconvert"),
            "--node-files", "net.nod.xml",
            "--edge-files", "net.edg.xml",
            # No internal lanes: a stop line is the end of an edge and the next edge
            # starts there, so every position is exact (the explicit lengths).
            "--no-internal-links", "true",
            "--no-turnarounds", "true",
            "--offset.disable-normalization", "true",
            "--output-file", "net.net.xml",
        ],
        work / "netconvert.log",
        "netconvert",
        cwd=work,
    )
    net = ET.parse(work / "net.net.xml").getroot()
    for eid, ln in zip(edge_ids, lengths):
        for k in range(len(lanes)):
            lane = net.find(f"./edge[@id='{eid}']/lane[@id='{eid}_{k}']")
            if lane is None or abs(float(lane.get("length")) - ln) > 1e-6:
                raise Failure(f"netconvert built lane {eid}_{k} not {ln} m long")
    for k in range(len(lines)):
        conns = net.findall(f"./connection[@tl='J{k}']")
        pairs = sorted((int(c.get("fromLane")), int(c.get("toLane")), int(c.get("linkIndex"))) for c in conns)
        if pairs != [(j, j, j) for j in range(len(lanes))]:
            raise Failure(f"junction J{k}: connections {pairs}, expected lane j to lane j at link j")

    plans = [Plan(i["signal"]) for i in lines]
    tls = []
    for k, p in enumerate(plans):
        phases = "".join(
            f'<phase duration="{d!r}" state="{SUMO_STATE[s] * len(lanes)}"/>' for s, d in p.phases
        )
        tls.append(
            f'<tlLogic id="J{k}" type="static" programID="corridor_check" '
            f'offset="{p.offset % p.cycle!r}">{phases}</tlLogic>'
        )
        tls.append(f'<timedEvent type="SaveTLSSwitchStates" source="J{k}" dest="tls_states.xml"/>')
    (work / "tls.add.xml").write_text("<additional>\n  " + "\n  ".join(tls) + "\n</additional>\n")

    d = fleet["vehicle_defaults"]
    length = float(d["antenna_to_front_m"]) + float(d["antenna_to_rear_m"])
    # The recording leaves out a [human] equal to the default (IDM's city driver).
    human = dict(MODELS[model])
    for k, v in fleet.get("human", {}).items():
        if human.get(k) != v:
            raise Failure(f"the recording's [human] has {k} = {v!r}, the check asked for {human.get(k)!r}")
    vt = vtype_xml(model, human, length, float(d["d_max_mps2"]), step_s)
    if float(d["d_max_mps2"]) != VEHICLE["d_max_mps2"] or float(d["jerk_max_mps3"]) != VEHICLE["jerk_max_mps3"]:
        raise Failure("the recording's vehicle limits are not the ones the check set")
    route = " ".join(edge_ids)
    demand = []
    for c in cars:
        if c.get("kind") != "hv":
            raise Failure(f"car {c['id']} is not a human (kind {c.get('kind')})")
        if c.get("overrides"):
            raise Failure(f"car {c['id']} has overrides; the SUMO side has one vehicle type")
        enter = float(c.get("enter_s", 0.0))
        # Ours enters on the first tick at or after enter_s (plant/src/world::entry_tick).
        tick = max(0, math.ceil(enter / step_s - 1e-9))
        demand.append((tick, int(c["id"]), c))
    demand.sort(key=lambda x: (x[0], x[1]))
    vehicles = []
    for tick, cid, c in demand:
        lane = lanes.index(c["lane"])
        pos = in_len - float(c["distance_m"])
        vehicles.append(
            f'<vehicle id="{cid}" type="hv" route="r" depart="{round(tick * step_s, 9)!r}" '
            f'departLane="{lane}" departPos="{pos!r}" departSpeed="{float(c["speed_mps"])!r}" '
            f'arrivalPos="{exit_m!r}"/>'
        )
    (work / "routes.rou.xml").write_text(
        "<routes>\n  " + vt + f'\n  <route id="r" edges="{route}"/>\n  '
        + "\n  ".join(vehicles) + "\n</routes>\n"
    )
    return {
        "human": human,
        "lines": lines,
        "plans": plans,
        "lanes": lanes,
        "edges": edge_ids,
        "due": {cid: tick * step_s for tick, cid, _ in demand},
        "depart": {
            cid: {"lane": c["lane"], "pos": in_len - float(c["distance_m"]), "speed": float(c["speed_mps"])}
            for _, cid, c in demand
        },
        "lane_of": {cid: c["lane"] for _, cid, c in demand},
    }


def read_tripinfo_with_sumolib(path: Path, bins: Path) -> dict[int, dict]:
    """Our `inspect export --tripinfo` read by SUMO's own sumolib, as a SUMO user's script
    reads SUMO's tripinfo output."""
    tools = bins.parent / "tools"
    if str(tools) not in sys.path:
        sys.path.append(str(tools))
    try:
        import sumolib  # noqa: PLC0415 (SUMO's, found only under SUMO_HOME/tools)
    except ImportError as e:
        raise Failure(f"sumolib not found under {tools}: {e}")
    trips = {}
    for t in sumolib.xml.parse(str(path), "tripinfo"):
        trips[int(t.id)] = {
            "duration": float(t.duration),
            "time_loss": float(t.timeLoss),
            "waiting_time": float(t.waitingTime),
            "waiting_count": int(t.waitingCount),
            "route_length": float(t.routeLength),
        }
    if not trips:
        raise Failure(f"sumolib read no tripinfo from {path}")
    return trips


def run_sumo(work: Path, bins: Path, step_s: float, seed: int, end_s: float) -> None:
    cmd = [
        str(bins / "sumo"),
        "--net-file", "net.net.xml",
        "--route-files", "routes.rou.xml",
        "--additional-files", "tls.add.xml",
        "--step-length", repr(step_s),
        # SUMO's default (semi-implicit Euler): its speed rules are then the models'
        # own update v(t + dt) = min(...), as ours computes them (README).
        "--step-method.ballistic", "false",
        "--seed", str(seed),
        # The yellow decision with the driver's own decel (ours: GHM with decel_mps2).
        "--tls.yellow.min-decel", "0",
        # Each vehicle's insertion is tried on its own (a held-back car in lane a does
        # not hold back lane b).
        "--eager-insert", "true",
        "--time-to-teleport", "-1",
        "--collision.action", "warn",
        "--collision.check-junctions", "false",
        "--end", repr(end_s),
        "--tripinfo-output", "tripinfo.xml",
        "--vehroute-output", "vehroutes.xml",
        "--vehroute-output.exit-times", "true",
        "--fcd-output", "fcd.xml",
        "--fcd-output.attributes", "speed,lane",
        "--device.fcd.period", repr(FCD_PERIOD_S),
        "--lanechange-output", "lanechanges.xml",
        "--collision-output", "collisions.xml",
        "--no-step-log", "true",
        "--duration-log.statistics", "true",
    ]
    run(cmd, work / "sumo.log", "sumo", cwd=work)


def sumo_measure(work: Path, scen: dict, step_s: float) -> dict:
    """SUMO's side with our definitions."""
    edges = scen["edges"]
    n_lines = len(scen["lines"])
    # Signals: SUMO's own record of its switches against our plans.
    got: dict[str, list[tuple[float, str]]] = {}
    for e in ET.parse(work / "tls_states.xml").getroot().iter("tlsState"):
        got.setdefault(e.get("id"), []).append((float(e.get("time")), e.get("state")))
    end_s = 0.0
    trips = {}
    for t in ET.parse(work / "tripinfo.xml").getroot().iter("tripinfo"):
        cid = int(t.get("id"))
        want = scen["depart"].get(cid)
        if want is None:
            raise Failure(f"SUMO drove a vehicle {cid} we did not release")
        lane_ok = t.get("departLane") == f"in_{scen['lanes'].index(want['lane'])}"
        if not lane_ok or abs(float(t.get("departPos")) - want["pos"]) > 0.01 or abs(
            float(t.get("departSpeed")) - want["speed"]
        ) > 0.01:
            raise Failure(
                f"SUMO inserted vehicle {cid} on {t.get('departLane')} at {t.get('departPos')} m, "
                f"{t.get('departSpeed')} m/s, not as released ({want})"
            )
        trips[cid] = {
            "depart": float(t.get("depart")),
            "arrival": float(t.get("arrival")),
            "duration": float(t.get("duration")),
            "depart_delay": float(t.get("departDelay")),
            "depart_lane": t.get("departLane"),
            "arrival_lane": t.get("arrivalLane"),
            "waiting_count": int(t.get("waitingCount")),
            "time_loss": float(t.get("timeLoss")),
            "waiting_time": float(t.get("waitingTime")),
        }
        end_s = max(end_s, float(t.get("arrival")))
    # Up to a second before the run ended (SUMO stops once the last vehicle arrived).
    horizon = end_s - 1.0
    for k, plan in enumerate(scen["plans"]):
        want = [(t, SUMO_STATE[s] * len(scen["lanes"])) for t, s in plan.switches(horizon)]
        have = [(round(t, 6), s) for t, s in got.get(f"J{k}", []) if t <= horizon]
        if want != have:
            first_bad = next(
                (i for i, (a, b) in enumerate(zip(want, have)) if a != b), min(len(want), len(have))
            )
            raise Failure(
                f"SUMO's signal J{k} (intersection {scen['lines'][k]['id']}) does not follow our plan: "
                f"switch {first_bad}: ours {want[first_bad:first_bad + 2]}, SUMO {have[first_bad:first_bad + 2]}"
            )
    crossings: dict[int, list[float]] = {}
    for v in ET.parse(work / "vehroutes.xml").getroot().iter("vehicle"):
        r = v.find("route")
        times = [float(x) for x in r.get("exitTimes").split()]
        if r.get("edges").split() != edges:
            raise Failure(f"SUMO vehicle {v.get('id')} drove {r.get('edges')}")
        # The exit time of an approach is the step whose move took the front past the
        # stop line. SUMO switches its signals before it moves the vehicles, so that
        # move obeyed the state at the exit time: the crossing is judged there.
        crossings[int(v.get("id"))] = times[:n_lines]
    # Stops from the FCD speeds, with our hysteresis; lanes for the lane-change check.
    stops: dict[int, int] = {}
    moving: dict[int, bool] = {}
    last: dict[int, float] = {}
    lane_seen: dict[int, set] = {}
    for ev, el in ET.iterparse(work / "fcd.xml", events=("end",)):
        if el.tag == "vehicle":
            cid = int(el.get("id"))
            v = float(el.get("speed"))
            lane_seen.setdefault(cid, set()).add(el.get("lane").rsplit("_", 1)[1])
            if v > MOVING_MPS:
                moving[cid] = True
            elif v < HALTING_MPS and moving.get(cid) and last.get(cid, 0.0) >= HALTING_MPS:
                stops[cid] = stops.get(cid, 0) + 1
                moving[cid] = False
            last[cid] = v
            stops.setdefault(cid, 0)
        elif el.tag == "timestep":
            el.clear()
    changed = [cid for cid, s in lane_seen.items() if len(s) > 1]
    text = (work / "sumo.log").read_text(errors="replace")
    red_stops = len(re.findall(r"performs emergency stop at the end of lane .* because of a red traffic light", text))
    emergency = len(re.findall(r"performs emergency braking", text))
    lc = ET.parse(work / "lanechanges.xml").getroot()
    n_lc = len(list(lc.iter("change")))
    coll = ET.parse(work / "collisions.xml").getroot()
    n_coll = len(list(coll.iter("collision")))
    return {
        "trips": trips,
        "crossings": crossings,
        "stops": stops,
        "lane_changers": changed,
        "lane_changes": n_lc,
        "collisions": n_coll,
        "emergency_braking": emergency,
        "red_light_forced_stops": red_stops,
        "end_s": end_s,
    }


# ------------------------------------------------------------------------ compare


def per_green(cars: dict[int, list[float]], lane_of: dict, scen: dict) -> tuple[dict, int, int]:
    """{(intersection, lane, window start): cars}, crossings in red, in yellow."""
    counts: dict[tuple, int] = {}
    red = yellow = 0
    for cid, times in cars.items():
        for k, t in enumerate(times):
            plan = scen["plans"][k]
            w = plan.window(t)
            if w is None:
                red += 1
                continue
            if plan.state_at(t) == "yellow":
                yellow += 1
            key = (scen["lines"][k]["id"], lane_of[cid], w)
            counts[key] = counts.get(key, 0) + 1
    return counts, red, yellow


def ours_crossings(model: str, ours: dict, scen: dict) -> dict[int, list[float]]:
    """Our cars' crossing instants, judged as the referee judges them (1 ms later), after
    checking that binning them by our window rule gives the referee's green_index."""
    lane_of = scen["lane_of"]
    ids = [i["id"] for i in scen["lines"]]
    out = {}
    window_of_index: dict[tuple, float | None] = {}
    for v in ours["vehicles"]:
        cid = int(v["id"])
        if v["lane"] != lane_of.get(cid) or v.get("cross_lane", v["lane"]) != v["lane"]:
            raise Failure(f"{model}: our car {cid} is not in its released lane all along")
        cs = v["trip"]["crossings"]
        if [c["intersection"] for c in cs] != ids[: len(cs)]:
            raise Failure(f"{model}: our car {cid} crossed {[c['intersection'] for c in cs]}")
        out[cid] = [c["t_s"] + CROSSING_RESOLUTION_S for c in cs]
        for k, c in enumerate(cs):
            w = scen["plans"][k].window(out[cid][k])
            key = (k, c["green_index"])
            if (c["green_index"] is None) != (w is None) or window_of_index.setdefault(key, w) != w:
                raise Failure(
                    f"{model}: our green binning disagrees with the referee's for car {cid} at "
                    f"intersection {ids[k]} (t {out[cid][k]:.3f} s, green_index {c['green_index']}, "
                    f"window from {w})"
                )
    return out


def compare_model(model: str, ours: dict, sumo: dict, scen: dict, step_s: float) -> dict:
    lane_of = scen["lane_of"]
    o_veh = {int(v["id"]): v for v in ours["vehicles"]}
    if set(o_veh) != set(scen["lane_of"]):
        raise Failure(f"{model}: the metrics' cars are not the released ones")
    o_trips = {c: v["trip"] for c, v in o_veh.items() if v["trip"] and v["trip"]["exit_s"] is not None}
    s_trips = sumo["trips"]
    both = sorted(set(o_trips) & set(s_trips))
    if not both:
        raise Failure(f"{model}: no trip finished on both sides")
    n = len(both)
    tt_o = sum(o_trips[c]["travel_time_s"] for c in both) / n
    tt_s = sum(s_trips[c]["duration"] for c in both) / n
    d_tt = sorted(o_trips[c]["travel_time_s"] - s_trips[c]["duration"] for c in both)
    st_o = sum(o_veh[c]["stops"] for c in both) / n
    st_s = sum(sumo["stops"].get(c, 0) for c in both) / n
    same_stops = sum(1 for c in both if o_veh[c]["stops"] == sumo["stops"].get(c, 0))
    g_o, red_o, yel_o = per_green(ours_crossings(model, ours, scen), lane_of, scen)
    g_s, red_s, yel_s = per_green(sumo["crossings"], lane_of, scen)
    diffs = []
    worst = None
    rows = {}
    for k, inter in enumerate(scen["lines"]):
        iid, plan = inter["id"], scen["plans"][k]
        for lane in scen["lanes"]:
            used = sorted({w for (i, l, w) in list(g_o) + list(g_s) if i == iid and l == lane})
            if not used:
                continue
            # Every green from the first to the last used on either side, empty ones 0.
            row = []
            count = round((used[-1] - used[0]) / plan.cycle)
            for j in range(count + 1):
                w = round(used[0] + j * plan.cycle, 6)
                a, b = g_o.get((iid, lane, w), 0), g_s.get((iid, lane, w), 0)
                diffs.append(abs(a - b))
                row.append([w, a, b])
                if worst is None or abs(a - b) > worst["abs_diff"]:
                    worst = {"abs_diff": abs(a - b), "intersection": iid, "lane": lane,
                             "green_start_s": w, "ours": a, "sumo": b}
            rows[f"{iid}/{lane}"] = row
    t_o = ours["corridor"]["totals"]
    # Our tripinfo (read by sumolib) holds every finished trip with the metrics' travel
    # time; its time loss and waiting time against SUMO's own.
    o_info = ours["tripinfo"]
    info_ok = set(o_info) == set(o_trips) and all(
        abs(o_info[c]["duration"] - o_trips[c]["travel_time_s"]) <= 0.006 for c in o_trips
    )
    tl_o = sum(o_info[c]["time_loss"] for c in both) / n
    tl_s = sum(s_trips[c]["time_loss"] for c in both) / n
    wt_o = sum(o_info[c]["waiting_time"] for c in both) / n
    wt_s = sum(s_trips[c]["waiting_time"] for c in both) / n
    res = {
        "model": model,
        "human": scen["human"],
        "cars": len(o_veh),
        "trips": {"ours": len(o_trips), "sumo": len(s_trips), "both": n},
        "travel_time_s": {"ours": tt_o, "sumo": tt_s, "rel": (tt_o - tt_s) / tt_s},
        "per_car_travel_time_diff_s": {
            "mean": sum(d_tt) / n,
            "min": d_tt[0],
            "max": d_tt[-1],
            "over_10_s": sum(1 for d in d_tt if abs(d) > 10.0),
        },
        "stops_per_car": {
            "ours": st_o,
            "sumo": st_s,
            "rel": (st_o - st_s) / st_s if st_s else (0.0 if st_o == 0 else math.inf),
            "cars_with_equal_stops": same_stops,
        },
        "per_green_lane": {
            "max_abs_diff": max(diffs),
            "mean_abs_diff": sum(diffs) / len(diffs),
            "greens": len(diffs),
            "worst": worst,
            "rows": rows,
        },
        "red_crossings": {"ours": red_o, "sumo": red_s},
        "yellow_crossings": {"ours": yel_o, "sumo": yel_s},
        "ours_human_red_light_violations": ours["totals"].get("human_red_light_violations"),
        "sumo_red_light_forced_stops": sumo["red_light_forced_stops"],
        "sumo_emergency_braking": sumo["emergency_braking"],
        "delayed_entries": {
            "ours": t_o["delayed_entries"],
            "ours_max_s": t_o["max_entry_delay_s"],
            "sumo": sum(1 for t in s_trips.values() if t["depart_delay"] > step_s / 2),
            "sumo_max_s": max([t["depart_delay"] for t in s_trips.values()] + [0.0]),
        },
        "collisions": {"ours": ours["totals"].get("collisions"), "sumo": sumo["collisions"]},
        "tripinfo": {
            "read_by_sumolib": len(o_info),
            "time_loss_s": {"ours": tl_o, "sumo": tl_s, "rel": (tl_o - tl_s) / tl_s if tl_s else 0.0},
            "waiting_time_s": {"ours": wt_o, "sumo": wt_s,
                               "rel": (wt_o - wt_s) / wt_s if wt_s else (0.0 if wt_o == 0 else math.inf)},
        },
    }
    res["ok"] = {
        "all_trips": n == len(o_veh) == len(o_trips) == len(s_trips),
        "travel_time": abs(res["travel_time_s"]["rel"]) <= TT_TOL,
        "stops": abs(res["stops_per_car"]["rel"]) <= STOPS_TOL,
        "per_green": res["per_green_lane"]["max_abs_diff"] <= GREEN_TOL,
        "tripinfo": info_ok,
        "time_loss": abs(res["tripinfo"]["time_loss_s"]["rel"]) <= TT_TOL,
        "waiting_time": abs(res["tripinfo"]["waiting_time_s"]["rel"]) <= STOPS_TOL,
    }
    return res


def print_result(r: dict, verbose: bool) -> None:
    tt, st, g, ok = r["travel_time_s"], r["stops_per_car"], r["per_green_lane"], r["ok"]

    def mark(b: bool) -> str:
        return "OK" if b else "FAIL"

    if verbose or not all(ok.values()):
        for key, row in g["rows"].items():
            print(
                f"  {r['model']} intersection/lane {key}: cars per green, ours/SUMO: "
                + " ".join(f"{a}/{b}" for _, a, b in row),
                file=sys.stderr,
            )
        d = r["per_car_travel_time_diff_s"]
        print(
            f"  {r['model']}: per car travel time ours - SUMO: mean {d['mean']:+.2f} s, "
            f"min {d['min']:+.2f} s, max {d['max']:+.2f} s, {d['over_10_s']} car(s) beyond 10 s; "
            f"{st['cars_with_equal_stops']} of {r['trips']['both']} cars stop as often on both sides; "
            f"SUMO: {r['sumo_emergency_braking']} emergency braking(s), "
            f"{r['sumo_red_light_forced_stops']} forced stop(s) at a red line; collisions "
            f"{r['collisions']['ours']} vs {r['collisions']['sumo']}",
            file=sys.stderr,
        )
    print(
        f"{r['model']}: {r['trips']['both']} of {r['cars']} trips finished on both sides "
        f"{mark(ok['all_trips'])}; travel time {tt['ours']:.2f} s vs SUMO {tt['sumo']:.2f} s "
        f"({100 * tt['rel']:+.2f} %, tolerance {100 * TT_TOL:.0f} % {mark(ok['travel_time'])}); "
        f"stops/car {st['ours']:.3f} vs {st['sumo']:.3f} ({100 * st['rel']:+.2f} %, tolerance "
        f"{100 * STOPS_TOL:.0f} % {mark(ok['stops'])}); cars per green per lane max |diff| "
        f"{g['max_abs_diff']}, mean {g['mean_abs_diff']:.3f} over {g['greens']} greens (tolerance "
        f"{GREEN_TOL} {mark(ok['per_green'])}); crossings in red {r['red_crossings']['ours']} vs "
        f"{r['red_crossings']['sumo']}, in yellow {r['yellow_crossings']['ours']} vs "
        f"{r['yellow_crossings']['sumo']}; delayed entries {r['delayed_entries']['ours']} vs "
        f"{r['delayed_entries']['sumo']}",
        flush=True,
    )
    ti = r["tripinfo"]
    print(
        f"{r['model']}: our tripinfo read by sumolib, {ti['read_by_sumolib']} trips with the metrics' "
        f"travel times {mark(ok['tripinfo'])}; time loss {ti['time_loss_s']['ours']:.2f} s vs SUMO "
        f"{ti['time_loss_s']['sumo']:.2f} s ({100 * ti['time_loss_s']['rel']:+.2f} %, tolerance "
        f"{100 * TT_TOL:.0f} % {mark(ok['time_loss'])}), waiting time "
        f"{ti['waiting_time_s']['ours']:.2f} s vs {ti['waiting_time_s']['sumo']:.2f} s "
        f"({100 * ti['waiting_time_s']['rel']:+.2f} %, tolerance {100 * STOPS_TOL:.0f} % "
        f"{mark(ok['waiting_time'])})",
        flush=True,
    )


# --------------------------------------------------------------------------- main


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--fleet", default=str(ROOT / "fleets" / "arterial.toml"))
    ap.add_argument("--models", default="idm,krauss")
    ap.add_argument("--plant", default=os.environ.get("PLANT", str(ROOT / "target" / "release" / "plant")))
    ap.add_argument("--work", required=True, help="work directory")
    ap.add_argument("--seed", type=int, default=0, help="our run's seed")
    ap.add_argument("--sumo-seed", type=int, default=42)
    ap.add_argument("--sumo-bin", default=None, help="directory holding sumo and netconvert")
    ap.add_argument("--reuse", action="store_true", help="reuse the recordings already in --work")
    ap.add_argument("--drop-recordings", action="store_true",
                    help="delete each recording once read (they are 300 MB each)")
    ap.add_argument("--human", action="append", default=[], metavar="[MODEL.]KEY=VALUE",
                    help="change a [human] parameter (of one model, or of every one), on both sides")
    ap.add_argument("--json-out", default=None, help="write every figure as JSON")
    ap.add_argument("--verbose", action="store_true", help="per-green rows even when all is well")
    args = ap.parse_args()

    for kv in args.human:
        key, _, value = kv.partition("=")
        which, _, key = key.rpartition(".")
        if key not in MODELS["idm"] or key == "model" or (which and which not in MODELS):
            log(f"--human {kv}: no such [human] parameter")
            return 2
        try:
            for name, m in MODELS.items():
                if which in ("", name):
                    m[key] = float(value)
        except ValueError:
            log(f"--human {kv}: not a number")
            return 2
    work = Path(args.work)
    work.mkdir(parents=True, exist_ok=True)
    results = []
    try:
        bins = sumo_home(args.sumo_bin)
        for tool in ("sumo", "netconvert"):
            if not (bins / tool).exists():
                raise Failure(f"{bins / tool} is missing")
        src = Path(args.fleet).read_text()
        for model in [m.strip() for m in args.models.split(",") if m.strip()]:
            if model not in MODELS:
                raise Failure(f"unknown model {model!r} (idm, krauss)")
            results.append(check_model(model, src, work / model, bins, args))
            print_result(results[-1], args.verbose)
    except Failure as e:
        log(str(e))
        return 2
    if args.json_out:
        Path(args.json_out).write_text(json.dumps(results, indent=1))
    return 0 if all(all(r["ok"].values()) for r in results) else 1


def check_model(model: str, src: str, mdir: Path, bins: Path, args) -> dict:
    mdir.mkdir(parents=True, exist_ok=True)
    fleet_path = mdir / f"hv_{model}.toml"
    fleet_path.write_text(make_fleet(src, model))
    mcap = mdir / f"hv_{model}.mcap"
    t0 = time.time()
    if not (args.reuse and mcap.exists()):
        run(
            [args.plant, "run", str(fleet_path), "--policy", "ego", "--seed", str(args.seed),
             "--quiet", "--force", "--out", str(mcap)],
            mdir / "plant.log", f"{model}: plant run", cwd=ROOT,
        )
    metrics_path = mdir / "ours_metrics.json"
    with open(metrics_path, "w") as mf, open(mdir / "metrics.log", "w") as ml:
        rc = subprocess.call([args.plant, "inspect", "metrics", str(mcap), "--json"], stdout=mf, stderr=ml)
    if rc != 0:
        raise Failure(f"{model}: 'plant inspect metrics' failed (exit {rc}); log: {mdir / 'metrics.log'}")
    ours = json.loads(metrics_path.read_text())
    tripinfo_path = mdir / "ours_tripinfo.xml"
    run(
        [args.plant, "inspect", "export", str(mcap), "--tripinfo", str(tripinfo_path)],
        mdir / "tripinfo.log", f"{model}: plant inspect export --tripinfo",
    )
    ours["tripinfo"] = read_tripinfo_with_sumolib(tripinfo_path, bins)
    released = tomllib.loads(mcap_attachment(mcap, "fleet.toml").decode())
    if args.drop_recordings:
        mcap.unlink()
    t_ours = time.time() - t0
    step_s = float(ours["step_s"])
    sdir = mdir / "sumo"
    if sdir.exists():
        shutil.rmtree(sdir)
    sdir.mkdir()
    t1 = time.time()
    scen = build_sumo(released, model, step_s, sdir, bins)
    # Long enough for every trip; SUMO ends earlier once every vehicle has arrived.
    run_sumo(sdir, bins, step_s, args.sumo_seed, float(ours["sim_duration_s"]) + 600.0)
    sumo = sumo_measure(sdir, scen, step_s)
    if sumo["lane_changes"] or sumo["lane_changers"]:
        raise Failure(
            f"{model}: SUMO changed lanes ({sumo['lane_changes']} change(s), cars {sumo['lane_changers'][:5]})"
        )
    res = compare_model(model, ours, sumo, scen, step_s)
    res["runtime_s"] = {"ours": t_ours, "sumo": time.time() - t1}
    return res


if __name__ == "__main__":
    sys.exit(main())
