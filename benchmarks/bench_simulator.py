"""Simulator speed: one 4-vehicle MCM mission at 30 % communication (issue: executive and simulator).

Prints the wall time of a mission, kernel events per second and the speed-up over
real time (simulated mission seconds per wall second), as the median of several
seeded runs on one core. Usage: python benchmarks/bench_simulator.py [--runs N]
"""

import argparse
import platform
import statistics
import time

from delphis import build_info
from delphis.sim.run import simulate
from delphis.sim.scenario import scenario_from_options


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=20)
    ap.add_argument("--auvs", type=int, default=4)
    ap.add_argument("--comms", type=float, default=0.3)
    ap.add_argument("--vignette", default="mcm")
    args = ap.parse_args()
    walls, cpus, sims, events = [], [], [], []
    simulate(scenario_from_options(vignette=args.vignette, auvs=args.auvs, comms=args.comms, seed=0))  # warm
    for seed in range(args.runs):
        scenario = scenario_from_options(vignette=args.vignette, auvs=args.auvs, comms=args.comms, seed=seed)
        t0, c0 = time.perf_counter(), time.process_time()
        s = simulate(scenario)
        walls.append(time.perf_counter() - t0)
        cpus.append(time.process_time() - c0)
        sims.append(s["mission_time_s"])
        events.append(s["events"])
    wall = statistics.median(walls)
    print(f"machine: {platform.processor() or platform.machine()}, python {platform.python_version()}")
    print(f"build: {build_info.summary()}")
    print(f"mission: {args.vignette}, {args.auvs} AUVs, {args.comms:.0%} comms (blackout model), {args.runs} seeds")
    cpu = statistics.median(cpus)
    print(f"median wall time per mission: {wall * 1000:.1f} ms (min {min(walls) * 1000:.1f} ms); "
          f"CPU time {cpu * 1000:.1f} ms")
    print(f"median simulated mission time: {statistics.median(sims):.0f} s")
    print(f"kernel events per second: {statistics.median(e / w for e, w in zip(events, walls)):,.0f}")
    print(f"speed-up over real time: {statistics.median(s / w for s, w in zip(sims, walls)):,.0f}x wall, "
          f"{statistics.median(s / c for s, c in zip(sims, cpus)):,.0f}x CPU (target >= 10,000x)")


if __name__ == "__main__":
    main()
