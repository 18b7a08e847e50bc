"""Synthetic DELPHIS event logs for the viewer's tests.

A deliberately small stand-in for the simulator: vehicles mow lawnmower legs
(execution- and completion-locked), detect world targets when they pass near
them, investigate them, broadcast status every few seconds over a channel
with thesis-style blackouts, register peers, take reported completions and
targets from what they hear, and predict silent peers by dead reckoning along
their current leg. It writes exactly the vocabulary of docs/events.md, so the
viewer can be tested on logs of any size (the 100k-event, 50-vehicle case)
and on edge cases the real simulator will not produce on demand.
"""

from __future__ import annotations

import math
import random
from dataclasses import dataclass, field

from delphis.agent.events import encode_event


@dataclass
class _Vehicle:
    id: int
    x: float
    y: float
    speed: float
    kind: str
    heading: float = 0.0
    battery: float = 1.0
    current: str | None = None
    leg: str | None = None
    dwell: float = 0.0
    stopped: bool = False
    holding: bool = False
    done: dict = field(default_factory=dict)  # goal -> (provenance, by)
    targets: dict = field(default_factory=dict)  # goal -> (x, y)
    heard: dict = field(default_factory=dict)  # peer -> (t, x, y, current)
    last_pred: dict = field(default_factory=dict)  # peer -> t
    seq: int = 0
    found: set = field(default_factory=set)  # world target indexes this vehicle has detected
    observed: list = field(default_factory=list)  # goals this vehicle achieved, in order
    forwarded: dict = field(default_factory=dict)  # peer -> how much of its observed list was taken


def make_plan(legs: int, leg_len: float, spacing: float, wps_per_leg: int, origin=None) -> dict:
    goals = [{"name": "MCM", "parent": None, "leaf": False, "kind": None, "x": None, "y": None, "z": None,
              "priority": 1, "execution_lock": False, "completion_lock": False},
             {"name": "Search", "parent": "MCM", "leaf": False, "kind": None, "x": None, "y": None, "z": None,
              "priority": 1, "execution_lock": False, "completion_lock": False}]
    n = 0
    for i in range(legs):
        goals.append({"name": f"Leg {i}", "parent": "Search", "leaf": False, "kind": None, "x": None,
                      "y": None, "z": None, "priority": 1, "execution_lock": True, "completion_lock": True})
        ys = [leg_len * j / (wps_per_leg - 1) for j in range(wps_per_leg)]
        if i % 2:
            ys.reverse()
        for y in ys:
            goals.append({"name": f"Waypoint {n}", "parent": f"Leg {i}", "leaf": True, "kind": "waypoint",
                          "x": float(i * spacing), "y": float(y), "z": 0.0, "priority": 1,
                          "execution_lock": False, "completion_lock": False})
            n += 1
    goals.append({"name": "Targets", "parent": "MCM", "leaf": False, "kind": None, "x": None, "y": None,
                  "z": None, "priority": 2, "execution_lock": False, "completion_lock": False})
    return {"name": "MCM", "origin": origin, "goals": goals}


def mcm_log(n_auvs: int = 3, legs: int = 6, leg_len: float = 40.0, spacing: float = 10.0,
            wps_per_leg: int = 3, n_targets: int = 4, comms: float = 0.5, max_blackout: float = 60.0,
            seed: int = 3, broadcast_s: float = 3.0, comm_range: float | None = None,
            predict_every_s: float = 3.0, time_limit: float = 5000.0, origin=(56.0, -3.0, 0.0),
            min_events: int = 0) -> list[dict]:
    """Events of one synthetic MCM run, header first.

    ``min_events`` keeps the fleet circling its last legs until the log holds
    at least that many events (for the large-log tests).
    """
    rng = random.Random(seed)
    plan = make_plan(legs, leg_len, spacing, wps_per_leg, list(origin) if origin else None)
    goals = {g["name"]: g for g in plan["goals"]}
    leg_wps: dict[str, list[str]] = {}
    for g in plan["goals"]:
        if g["kind"] == "waypoint":
            leg_wps.setdefault(g["parent"], []).append(g["name"])
    width = (legs - 1) * spacing
    world = [[round(rng.uniform(2, max(3.0, width - 2)), 2), round(rng.uniform(4, leg_len - 4), 2), 0.0]
             for _ in range(n_targets)]
    vehicles = []
    for i in range(n_auvs):
        kind = "intervention" if i % 2 == 0 else "survey"
        payloads = ["sidescan", "camera"] if kind == "intervention" else ["sidescan"]
        vehicles.append({"id": i + 1, "name": f"AUV {i + 1}", "type": kind, "speed_mps": 1.0 + 0.25 * (i % 3),
                         "payloads": payloads, "start": [float(i * 5), -10.0, 0.0]})
    events: list[dict] = [{"t": 0, "auv": None, "event": "run", "seed": seed, "system": "delphis",
                           "vignette": "mcm", "plan": plan, "vehicles": vehicles, "targets": world,
                           "channel": {"model": "blackout", "success": comms, "max_blackout_s": max_blackout}}]

    def emit(t, auv, event, **f):
        events.append({"t": round(t, 3), "auv": auv, "event": event, **f})

    fleet = [_Vehicle(v["id"], v["start"][0], v["start"][1], v["speed_mps"], v["type"]) for v in vehicles]
    by_id = {v.id: v for v in fleet}
    achieved: dict[str, int] = {}
    redundant = 0

    def position(goal):
        if goal in goals and goals[goal]["x"] is not None:
            return goals[goal]["x"], goals[goal]["y"]
        for v in fleet:
            if goal in v.targets:
                return v.targets[goal]
        raise KeyError(goal)

    def complete_on(v, goal):
        return goal in v.done

    def leg_done(v, leg):
        return all(complete_on(v, w) for w in leg_wps[leg])

    def peers_current(v, t):
        out = {}
        for p, (th, _, _, cur) in v.heard.items():
            if t - th < 60 and cur:
                out[p] = cur
        return out

    def choose(v, t):
        if v.leg and not leg_done(v, v.leg):
            for w in leg_wps[v.leg]:
                if not complete_on(v, w):
                    return w
        v.leg = None
        taken = set(peers_current(v, t).values())
        taken_legs = {goals[g]["parent"] for g in taken if g in goals}
        if v.kind == "intervention":
            open_targets = [g for g in v.targets if g not in v.done and g not in taken]
            if open_targets:
                return min(open_targets, key=lambda g: math.dist(position(g), (v.x, v.y)))
        best = None
        for leg, wps in leg_wps.items():
            if leg_done(v, leg) or leg in taken_legs:
                continue
            first = next(w for w in wps if not complete_on(v, w))
            d = math.dist(position(first), (v.x, v.y))
            if best is None or d < best[0]:
                best = (d, leg, first)
        if best is None:
            return None
        v.leg = best[1]
        return best[2]

    def all_done(v):
        return all(leg_done(v, leg) for leg in leg_wps) and all(g in v.done for g in v.targets)

    # Channel: alternate open and blackout periods (thesis 6.4.3).
    blackout_until = -1.0
    open_until = 0.0

    def channel_open(t):
        nonlocal blackout_until, open_until
        if comms >= 1.0:
            return True
        if t < blackout_until:
            return False
        if t >= open_until:
            d = rng.uniform(0, max_blackout)
            if comms <= 0.0:
                blackout_until = t + 1e9
            else:
                blackout_until = t + d
                open_until = blackout_until + d * comms / (1 - comms) + broadcast_s
            emit(t, None, "blackout", until=round(min(blackout_until, time_limit), 3))
            return False
        return True

    t = 0.0
    dt = 1.0
    extra_laps = 0
    while t < time_limit:
        t += dt
        active = [v for v in fleet if not v.stopped]
        if not active:
            if len(events) < min_events:
                # Send the fleet round again (large-log tests): forget the search, keep targets.
                extra_laps += 1
                for v in fleet:
                    v.stopped = False
                    v.done = {g: f for g, f in v.done.items() if g.startswith("Target")}
                    v.observed = []
                    v.forwarded = {}
                    v.leg = None
                achieved = {g: a for g, a in achieved.items() if g.startswith("Target")}
                continue
            break
        for v in active:
            if v.current is None:
                goal = choose(v, t)
                if goal is None:
                    if all_done(v):
                        v.stopped = True
                        emit(t, v.id, "accomplished")
                        continue
                    if not v.holding:
                        v.holding = True
                        emit(t, v.id, "hold")
                else:
                    v.holding = False
                    v.current = goal
                    emit(t, v.id, "execute", goal=goal)
            if v.current is not None:
                gx, gy = position(v.current)
                d = math.dist((gx, gy), (v.x, v.y))
                step = v.speed * dt
                if d > 0.5:
                    v.heading = math.degrees(math.atan2(gx - v.x, gy - v.y)) % 360
                if d <= step:
                    v.x, v.y = gx, gy
                    if v.current.startswith("Target") and v.dwell < 8:
                        v.dwell += dt
                    else:
                        v.dwell = 0.0
                        g = v.current
                        v.current = None
                        emit(t, v.id, "finish", goal=g)
                        if g in achieved:
                            redundant += 1
                        else:
                            achieved[g] = v.id
                        emit(t, v.id, "achieve", goal=g)
                        if v.done.get(g, ("none",))[0] != "observed":
                            v.done[g] = ("observed", v.id)
                            v.observed.append(g)
                            emit(t, v.id, "complete", goal=g, provenance="observed", by=v.id)
                else:
                    v.x += step * (gx - v.x) / d
                    v.y += step * (gy - v.y) / d
                v.battery = max(0.0, v.battery - 0.00004 * v.speed)
            moving = v.current is not None and v.dwell == 0
            emit(t, v.id, "pos", x=round(v.x, 3), y=round(v.y, 3), z=0.0, heading=round(v.heading, 1),
                 speed=v.speed if moving else 0.0, battery=round(v.battery, 4))
            # Detection.
            if "Targets" in goals and v.kind in ("intervention", "survey"):
                for k, (wx, wy, _) in enumerate(world):
                    if k in v.found or math.dist((wx, wy), (v.x, v.y)) > 4.0:
                        continue
                    if any(abs(tx - wx) < 1.5 and abs(ty - wy) < 1.5 for tx, ty in v.targets.values()):
                        v.found.add(k)
                        continue
                    v.found.add(k)
                    v.seq += 1
                    name = f"Target {v.id}.{v.seq}"
                    pos = (round(wx + rng.uniform(-0.5, 0.5), 2), round(wy + rng.uniform(-0.5, 0.5), 2))
                    v.targets[name] = pos
                    emit(t, v.id, "detect", goal=name, x=pos[0], y=pos[1])
        # Broadcasts.
        is_open = channel_open(t)
        for v in fleet:
            if v.stopped and v.current is None and rng.random() < 0.5:
                continue
            if (t + v.id) % broadcast_s >= dt:
                continue
            emit(t, v.id, "send", x=round(v.x, 3), y=round(v.y, 3), current=v.current)
            if not is_open:
                continue
            for r in fleet:
                if r is v:
                    continue
                if comm_range is not None and math.dist((r.x, r.y), (v.x, v.y)) > comm_range:
                    continue
                if rng.random() > 0.9:
                    continue
                emit(t, r.id, "receive", **{"from": v.id}, x=round(v.x, 3), y=round(v.y, 3), current=v.current)
                if v.id not in r.heard:
                    emit(t, r.id, "register", peer=v.id)
                r.heard[v.id] = (t, v.x, v.y, v.current)
                start = r.forwarded.get(v.id, 0)
                r.forwarded[v.id] = len(v.observed)
                for g in v.observed[start:]:
                    if g not in r.done or r.done[g][0] == "predicted":
                        r.done[g] = ("reported", v.id)
                        emit(t, r.id, "complete", goal=g, provenance="reported", by=v.id)
                for g, pos in v.targets.items():
                    if g not in r.targets:
                        r.targets[g] = pos
                        emit(t, r.id, "target", goal=g, x=pos[0], y=pos[1], peer=v.id)
                if r.current is not None and r.current == v.current:
                    keep = r.id < v.id
                    emit(t, r.id, "conflict", goal=r.current, peer=v.id, decision="keep" if keep else "yield")
                    if not keep:
                        emit(t, r.id, "abort", goal=r.current, reason="yielded to AUV %d" % v.id)
                        r.current = None
                        r.leg = None
        # Predictions of silent peers.
        for v in fleet:
            if v.stopped:
                continue
            for p, (th, hx, hy, cur) in v.heard.items():
                if t - th < 2 * broadcast_s or cur is None or by_id[p].stopped:
                    continue
                if t - v.last_pred.get(p, -1e9) < predict_every_s:
                    continue
                v.last_pred[p] = t
                try:
                    gx, gy = position(cur)
                except KeyError:
                    continue
                travel = by_id[p].speed * (t - th)
                d = math.dist((gx, gy), (hx, hy))
                if travel >= d:
                    px, py = gx, gy
                    nxt = None
                    leg = goals.get(cur, {}).get("parent")
                    if leg in leg_wps:
                        wps = leg_wps[leg]
                        i = wps.index(cur)
                        nxt = wps[i + 1] if i + 1 < len(wps) else None
                    emit(t, v.id, "predict", goal=cur, peer=p, next=nxt, x=round(px, 3), y=round(py, 3),
                         from_x=round(hx, 3), from_y=round(hy, 3))
                    if cur not in v.done:
                        v.done[cur] = ("predicted", p)
                        emit(t, v.id, "complete", goal=cur, provenance="predicted", by=p)
                    v.heard[p] = (th, hx, hy, nxt) if nxt else (th, hx, hy, None)
                else:
                    px = hx + travel * (gx - hx) / d
                    py = hy + travel * (gy - hy) / d
                    emit(t, v.id, "predict", goal=None, peer=p, next=cur, x=round(px, 3), y=round(py, 3),
                         from_x=round(hx, 3), from_y=round(hy, 3))
        if len(events) > 3_000_000:
            break
    else:
        for v in fleet:
            if not v.stopped:
                emit(t, v.id, "time_limit")
    total = [g for g in goals if goals[g]["leaf"]]
    targets = sorted({g for v in fleet for g in v.targets})
    missed = [g for g in total + targets if g not in achieved]
    emit(t, None, "end", completed=not missed, mission_time_s=round(t, 3), goals_total=len(total) + len(targets),
         goals_missed=len(missed), goals_redundant=redundant)
    return events


def write_log(path, events: list[dict]) -> None:
    with open(path, "w", encoding="utf-8") as fh:
        for e in events:
            fh.write(encode_event(e) + "\n")
