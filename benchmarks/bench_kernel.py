"""Throughput of the simulator's inner loop: kernel events, vehicle steps, sensor checks, channel queries.

Run: .venv/bin/python benchmarks/bench_kernel.py

A thesis-sized run (4 vehicles, 2 h, 0.5 s steps, 3 s beacons) is roughly
60 000 events and 60 000 vehicle steps, so these figures bound how many
missions a minute one core can simulate.
"""

from __future__ import annotations

import platform
import random
import time

from delphis import build_info
from delphis.comms.channels import BlackoutChannel
from delphis.sim.kernel import EventKernel
from delphis.sim.vehicle import SimVehicle, VehicleParams
from delphis.sim.world import DetectionSensor, World


def best_of(repeats, fn):
    return min(fn() for _ in range(repeats))


def bench_kernel_periodic(n_events=400_000, timers=20):
    """Steady state: ``timers`` periodic timers, each callback re-arming itself (an agent's pattern)."""
    def once():
        k = EventKernel()
        left = [n_events]

        def make(period):
            def tick():
                left[0] -= 1
                if left[0] > 0:
                    k.call_later(period, tick)
            return tick

        for i in range(timers):
            k.schedule(i * 0.01, make(0.5 + 0.1 * i))
        t0 = time.perf_counter()
        k.run()
        return (time.perf_counter() - t0) / n_events
    return 1.0 / best_of(3, once)


def bench_kernel_with_cancellation(n_events=200_000):
    """Each event re-arms a timeout and cancels the previous one (a watchdog per peer)."""
    def once():
        k = EventKernel()
        state = {"left": n_events, "timeout": None}

        def tick():
            state["left"] -= 1
            if state["timeout"] is not None:
                state["timeout"].cancel()
            state["timeout"] = k.call_later(30.0, lambda: None)
            if state["left"] > 0:
                k.call_later(1.0, tick)

        k.schedule(0.0, tick)
        t0 = time.perf_counter()
        k.run(until=n_events + 1.0)
        return (time.perf_counter() - t0) / n_events
    return 1.0 / best_of(3, once)


def bench_vehicle(n_steps=300_000):
    rng = random.Random(1)
    goals = [(rng.uniform(-40, 40), rng.uniform(-40, 40)) for _ in range(64)]

    def once():
        v = SimVehicle(params=VehicleParams(speed_mps=1.0, endurance_s=1e9))
        g = 0
        t0 = time.perf_counter()
        for i in range(n_steps):
            if i % 200 == 0:
                gx, gy = goals[g % 64]
                g += 1
                v.goto(gx, gy, 0.0, 1.0, 2.0)
            v.step(0.5)
        return (time.perf_counter() - t0) / n_steps
    return 1.0 / best_of(3, once)


def bench_sensor(n_checks=300_000):
    rng = random.Random(2)
    world = World([(rng.uniform(0, 40), rng.uniform(0, 50), 0.0) for _ in range(5)])
    segments = []
    x, y = 0.0, -10.0
    for _ in range(1000):
        nx, ny = x + rng.uniform(-0.5, 0.5), y + rng.uniform(-0.5, 0.5)
        segments.append((x, y, nx, ny))
        x, y = nx, ny

    def once():
        sensor = DetectionSensor(world, 5.0)
        check = sensor.check
        t0 = time.perf_counter()
        for i in range(n_checks):
            x0, y0, x1, y1 = segments[i % 1000]
            check(1 + i % 4, x0, y0, x1, y1, 0.0)
        return (time.perf_counter() - t0) / n_checks
    return 1.0 / best_of(3, once)


def bench_blackout(n_queries=300_000):
    def once():
        ch = BlackoutChannel(0.7, 60.0, random.Random(3))
        t0 = time.perf_counter()
        for i in range(n_queries):
            ch.delivers(i * 0.25, 1, 2)
        return (time.perf_counter() - t0) / n_queries
    return 1.0 / best_of(3, once)


def main():
    print(f"python {platform.python_version()} on {platform.machine()} ({platform.processor() or 'cpu'})")
    print(f"build: {build_info.summary()}")
    print(f"kernel, periodic timers       {bench_kernel_periodic():>12,.0f} events/s")
    print(f"kernel, with cancellations    {bench_kernel_with_cancellation():>12,.0f} events/s")
    print(f"vehicle step                  {bench_vehicle():>12,.0f} steps/s")
    print(f"sensor check (5 targets)      {bench_sensor():>12,.0f} checks/s")
    print(f"blackout channel query        {bench_blackout():>12,.0f} queries/s")


if __name__ == "__main__":
    main()
