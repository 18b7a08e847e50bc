"""Plan-layer figures: load and validate a 10,000-goal plan, and update the board's ready set.

Targets (thesis-scale fleets re-decide on every status change, so these sit on
the agent's hot path): load + validate under 1 s; one status change (post_done
on a leaf) under 1 ms. Times are CPU seconds of this process (best of a few
runs for load and validate), which a busy shared machine disturbs far less
than wall-clock time. The figures are printed, not asserted; record them with
the machine in BENCHMARKS.md.

    .venv/bin/python benchmarks/bench_plan.py [--goals N] [--changes N] [--seed S]
"""

from __future__ import annotations

import argparse
import os
import platform
import random
import statistics
import tempfile
import time

from delphis.board import Board, Provenance, Status
from delphis.plan.lint import validate_file
from delphis.plan.model import Completed, Goal, Plan, Waypoint
from delphis.plan.vignettes import _target_template
from delphis.plan.xml import load_plan, save_plan


def big_plan(goals: int) -> Plan:
    """Areas of locked legs of waypoints, each area after the first leg of the one before it."""
    per_leg, legs_per_area = 9, 25
    per_area = 1 + legs_per_area * (1 + per_leg)
    areas = max(1, -(-(goals - 2) // per_area))
    root = Goal("Survey Mission")
    n = 0
    for a in range(areas):
        area = Goal(f"Area {a}", priority=a % 5,
                    dependency=Completed(f"Area {a - 1} Leg 0") if a else None)
        for leg_index in range(legs_per_area):
            leg = Goal(f"Area {a} Leg {leg_index}", execution_lock=True, completion_lock=True,
                       payloads=frozenset({"sidescan"}))
            for w in range(per_leg):
                op = Waypoint(x=a * 300.0 + leg_index * 10.0, y=w * 10.0, z=5.0, tolerance_m=2.0,
                              refs=(("tolerance_m", "stdPTol"),))
                leg.children.append(Goal(f"Area {a} Leg {leg_index} Waypoint {w}", operation=op))
                n += 1
            area.children.append(leg)
        root.children.append(area)
    root.children.append(Goal("Targets", priority=10, target_template="Target"))
    return Plan(root, name="Benchmark", constants={"stdPTol": 2.0}, templates={"Target": _target_template()})


def timed(fn, *args):
    """Result and the CPU time ``fn`` took (this process only, so other work on a shared machine
    does not count against it)."""
    start = time.process_time()
    result = fn(*args)
    return result, time.process_time() - start


def best_of(repeats: int, fn, *args):
    """Result and the fastest of ``repeats`` runs (the least disturbed by other work on the machine)."""
    runs = [timed(fn, *args) for _ in range(repeats)]
    return runs[-1][0], min(t for _, t in runs)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--goals", type=int, default=10_000)
    parser.add_argument("--changes", type=int, default=1000)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--repeats", type=int, default=3, help="load/validate runs; the fastest is shown")
    args = parser.parse_args()

    plan = big_plan(args.goals)
    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "big.xml")
        save_plan(plan, path)
        size = os.path.getsize(path)
        loaded, load_s = best_of(args.repeats, load_plan, path)
        problems, validate_s = best_of(args.repeats, validate_file, path)
    assert loaded == plan, "the benchmark plan did not round-trip"
    assert not problems, problems[:3]

    board, build_s = timed(Board, loaded)
    rng = random.Random(args.seed)
    leaves = [g.name for g in loaded.leaves()]
    rng.shuffle(leaves)
    post, retract = [], []
    for i, name in enumerate(leaves[:args.changes]):
        status = Status(Provenance.REPORTED, float(i), 1 + i % 4)
        start = time.perf_counter()
        board.post_done(name, status)
        post.append(time.perf_counter() - start)
    for name in leaves[:args.changes // 10]:
        start = time.perf_counter()
        board.retract(name)
        retract.append(time.perf_counter() - start)

    print(f"machine: {platform.machine()} {platform.processor() or ''} python {platform.python_version()}".strip())
    print(f"plan: {len(plan)} goals, {len(leaves)} leaves, {size / 1e6:.2f} MB of XML")
    print(f"load:              {load_s * 1e3:8.1f} ms   (best of {args.repeats})")
    print(f"validate:          {validate_s * 1e3:8.1f} ms   (best of {args.repeats})")
    print(f"load + validate:   {(load_s + validate_s) * 1e3:8.1f} ms   (target < 1000 ms)")
    print(f"board build:       {build_s * 1e3:8.1f} ms")
    print(f"post_done update:  median {statistics.median(post) * 1e6:7.1f} us, "
          f"p99 {sorted(post)[int(len(post) * 0.99) - 1] * 1e6:7.1f} us, max {max(post) * 1e6:7.1f} us "
          f"over {len(post)} changes   (target median < 1000 us)")
    print(f"retract update:    median {statistics.median(retract) * 1e6:7.1f} us over {len(retract)} rollbacks")


if __name__ == "__main__":
    main()
