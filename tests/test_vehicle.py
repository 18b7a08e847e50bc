"""The kinematic vehicle: it always arrives, respects its limits and runs out of battery."""

import math
import random

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from delphis.sim.vehicle import SimVehicle, VehicleParams

EPS = 1e-9


def time_bound(distance, p: VehicleParams) -> float:
    """Straight run + a half turn + speeding up and braking + slack for the final creep."""
    return distance / p.speed_mps + 180.0 / p.max_turn_rate_dps + 2.0 * p.speed_mps / p.max_accel_mps2 + 20.0


def drive_until_arrived(v: SimVehicle, dt: float, limit_s: float) -> float:
    t = 0.0
    while not v.arrived:
        v.step(dt)
        t += dt
        if t > limit_s:
            raise AssertionError(f"not arrived after {t:.0f} s at ({v.x:.2f}, {v.y:.2f}), goal "
                                 f"({v.goal_x:.2f}, {v.goal_y:.2f}) tol {v.tolerance_m}")
    return t


params_st = st.builds(
    VehicleParams,
    speed_mps=st.sampled_from([0.3, 0.5, 1.0, 2.0]),
    max_turn_rate_dps=st.sampled_from([5.0, 15.0, 30.0, 90.0]),
    max_accel_mps2=st.sampled_from([0.05, 0.2, 1.0]),
    endurance_s=st.just(1e6),
)


@settings(max_examples=150, deadline=None)
@given(params=params_st,
       heading=st.floats(0, 360),
       speed_frac=st.floats(0, 1),
       goal=st.tuples(st.floats(-60, 60), st.floats(-60, 60)),
       tolerance=st.floats(1.0, 5.0),
       dt=st.sampled_from([0.1, 0.5, 1.0]))
def test_vehicle_always_reaches_the_tolerance_circle_in_bounded_time(params, heading, speed_frac, goal,
                                                                     tolerance, dt):
    v = SimVehicle(0.0, 0.0, 0.0, heading, params)
    v.speed_mps = speed_frac * params.speed_mps
    v.goto(goal[0], goal[1], 0.0, params.speed_mps, tolerance)
    drive_until_arrived(v, dt, time_bound(math.hypot(*goal), params))


def test_a_close_goal_behind_is_reached_from_every_start_heading():
    """The classic orbit trap: a fast, slow-turning vehicle and a tight circle just off the beam."""
    p = VehicleParams(speed_mps=2.0, max_turn_rate_dps=10.0, max_accel_mps2=0.2, endurance_s=1e6)
    rng = random.Random(5)
    for heading in range(0, 360, 3):
        v = SimVehicle(0.0, 0.0, 0.0, float(heading), p)
        v.speed_mps = 2.0
        angle = rng.uniform(0, 2 * math.pi)
        gx, gy = 4.0 * math.sin(angle), 4.0 * math.cos(angle)
        v.goto(gx, gy, 0.0, 2.0, 1.0)
        drive_until_arrived(v, 0.2, time_bound(4.0, p))


@settings(max_examples=60, deadline=None)
@given(params=params_st,
       heading=st.floats(0, 360),
       goal=st.tuples(st.floats(-60, 60), st.floats(-60, 60)),
       tolerance=st.floats(1.0, 5.0),
       dt=st.sampled_from([0.1, 0.5, 1.0]))
def test_from_rest_the_vehicle_brakes_and_stays_inside_the_circle(params, heading, goal, tolerance, dt):
    """A final waypoint is not overshot: after entering the circle the vehicle comes to rest inside it."""
    v = SimVehicle(0.0, 0.0, 0.0, heading, params)
    v.goto(goal[0], goal[1], 0.0, params.speed_mps, tolerance)
    drive_until_arrived(v, dt, time_bound(math.hypot(*goal), params))
    for _ in range(int(60 / dt)):
        v.step(dt)
        assert math.hypot(v.x - goal[0], v.y - goal[1]) <= tolerance
    assert v.speed_mps == 0.0


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 10_000), params=params_st, dt=st.sampled_from([0.1, 0.5, 1.0]))
def test_turn_rate_acceleration_and_top_speed_are_never_exceeded(seed, params, dt):
    rng = random.Random(seed)
    v = SimVehicle(0.0, 0.0, 0.0, rng.uniform(0, 360), params)
    max_turn = params.max_turn_rate_dps * dt + 1e-6
    max_dv = params.max_accel_mps2 * dt + 1e-9
    for _ in range(400):
        if rng.random() < 0.03:
            v.goto(rng.uniform(-50, 50), rng.uniform(-50, 50), rng.uniform(0, 10),
                   rng.uniform(0.1, 3.0), rng.uniform(0.5, 3.0))
        elif rng.random() < 0.01:
            v.hold()
        h0, s0, z0 = v.heading_deg, v.speed_mps, v.z
        x0, y0, x1, y1 = v.step(dt)
        turned = abs((v.heading_deg - h0 + 180.0) % 360.0 - 180.0)
        assert turned <= max_turn
        assert abs(v.speed_mps - s0) <= max_dv
        assert v.speed_mps <= params.speed_mps + EPS
        assert abs(v.z - z0) <= params.depth_rate_mps * dt + EPS
        assert math.hypot(x1 - x0, y1 - y0) <= params.speed_mps * dt + EPS


def test_commanded_speed_above_top_speed_is_capped():
    v = SimVehicle(params=VehicleParams(speed_mps=0.5))
    v.goto(0.0, 1000.0, 0.0, 5.0, 1.0)
    top = 0.0
    for _ in range(200):
        v.step(0.5)
        top = max(top, v.speed_mps)
    assert top == pytest.approx(0.5)


def test_step_returns_the_segment_and_the_odometer_adds_it_up():
    v = SimVehicle(params=VehicleParams(speed_mps=1.0))
    v.goto(30.0, 30.0, 0.0, 1.0, 1.0)
    total = 0.0
    for _ in range(100):
        x, y = v.x, v.y
        x0, y0, x1, y1 = v.step(0.5)
        assert (x0, y0) == (x, y) and (x1, y1) == (v.x, v.y)
        total += math.hypot(x1 - x0, y1 - y0)
    assert v.distance_m == pytest.approx(total)
    assert v.distance_m > 20.0


def test_heading_convention_is_nautical():
    v = SimVehicle(0.0, 0.0, 0.0, 90.0, VehicleParams(speed_mps=1.0, max_accel_mps2=10.0))
    v.goto(100.0, 0.0, 0.0, 1.0, 1.0)
    for _ in range(10):
        v.step(1.0)
    assert v.x > 8.0 and abs(v.y) < 1e-9
    assert v.heading_deg == pytest.approx(90.0)


def test_depth_follows_the_commanded_depth_at_a_bounded_rate():
    p = VehicleParams(depth_rate_mps=0.25)
    v = SimVehicle(params=p)
    v.goto(0.0, 100.0, 5.0, 0.5, 1.0)
    v.step(4.0)
    assert v.z == pytest.approx(1.0)
    for _ in range(30):
        v.step(1.0)
    assert v.z == pytest.approx(5.0)


def test_hold_slows_to_a_stop_and_still_drains_the_battery():
    p = VehicleParams(speed_mps=1.0, max_accel_mps2=0.2, endurance_s=1000.0)
    v = SimVehicle(params=p)
    v.goto(0.0, 1000.0, 0.0, 1.0, 1.0)
    for _ in range(20):
        v.step(1.0)
    assert v.speed_mps == pytest.approx(1.0)
    v.hold()
    v.step(1.0)
    assert v.speed_mps == pytest.approx(0.8)
    for _ in range(10):
        v.step(1.0)
    assert v.speed_mps == 0.0
    y = v.y
    for _ in range(69):
        v.step(1.0)
    assert v.y == y
    assert v.battery_fraction == pytest.approx(0.9)


def test_battery_drains_linearly_and_exhaustion_stops_the_vehicle_for_good():
    p = VehicleParams(speed_mps=1.0, endurance_s=100.0)
    v = SimVehicle(params=p)
    v.goto(0.0, 1000.0, 0.0, 1.0, 1.0)
    v.payload("sidescan", True)
    for _ in range(50):
        v.step(1.0)
    assert v.battery_fraction == pytest.approx(0.5)
    assert not v.exhausted
    v.step(60.0)  # crosses the end: moves only for the 50 s left
    assert v.exhausted and v.battery_fraction == 0.0
    assert v.speed_mps == 0.0 and not v.payloads_on
    assert v.elapsed_s == pytest.approx(100.0)
    where = (v.x, v.y)
    v.goto(50.0, 50.0, 0.0, 1.0, 1.0)
    v.payload("camera", True)
    for _ in range(10):
        assert v.step(1.0)[2:] == where
    assert (v.x, v.y) == where and not v.payloads_on


def test_a_stopped_vehicle_stays_still_and_stops_draining():
    v = SimVehicle(params=VehicleParams(endurance_s=100.0))
    v.goto(0.0, 50.0, 0.0, 0.5, 1.0)
    v.payload("camera", True)
    for _ in range(10):
        v.step(1.0)
    v.stop()
    battery, where = v.battery_fraction, (v.x, v.y)
    v.goto(10.0, 10.0, 0.0, 0.5, 1.0)
    for _ in range(50):
        v.step(1.0)
    assert v.stopped and (v.x, v.y) == where
    assert v.battery_fraction == battery == pytest.approx(0.9)
    assert not v.payloads_on


def test_payloads_switch_on_and_off():
    v = SimVehicle()
    v.payload("sidescan", True)
    v.payload("camera", True)
    v.payload("sidescan", False)
    assert v.payloads_on == {"camera"}


def test_nav_fix_reports_the_state():
    v = SimVehicle(3.0, 4.0, 1.0, 45.0, VehicleParams(endurance_s=10.0))
    v.step(1.0)
    fix = v.nav_fix(12.0)
    assert (fix.t, fix.x, fix.y, fix.z) == (12.0, 3.0, 4.0, 1.0)
    assert fix.heading_deg == pytest.approx(45.0) and fix.battery_fraction == pytest.approx(0.9)


@pytest.mark.parametrize("field", ["speed_mps", "max_turn_rate_dps", "max_accel_mps2", "endurance_s"])
def test_params_must_be_positive(field):
    with pytest.raises(ValueError, match=field):
        VehicleParams(**{field: 0.0})
