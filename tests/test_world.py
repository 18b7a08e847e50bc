"""The target-acquisition stand-in: closest approach, once per vehicle, seeded noise."""

import math
import random

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from delphis.agent.ports import Detection
from delphis.sim.world import DetectionSensor, World

R = 5.0


def passing(offset: float, angle_deg: float) -> tuple[float, float, float, float]:
    """A 20 m segment whose middle passes ``offset`` metres from the origin, heading ``angle_deg``."""
    a = math.radians(angle_deg)
    ux, uy = math.sin(a), math.cos(a)
    nx, ny = uy, -ux
    cx, cy = offset * nx, offset * ny
    return cx - 10 * ux, cy - 10 * uy, cx + 10 * ux, cy + 10 * uy


@pytest.mark.parametrize("angle", [0.0, 37.0, 90.0, 200.0, 315.0])
def test_a_pass_just_inside_the_radius_detects_and_just_outside_does_not(angle):
    inside = DetectionSensor(World([(0.0, 0.0, 3.0)]), R)
    hits = inside.check(1, *passing(R - 0.1, angle), t=12.0)
    assert hits == [Detection(t=12.0, x=0.0, y=0.0, z=3.0, label="target")]
    outside = DetectionSensor(World([(0.0, 0.0, 3.0)]), R)
    assert outside.check(1, *passing(R + 0.1, angle), t=12.0) == []


def test_closest_approach_of_a_segment_that_stops_short_is_its_end_point():
    sensor = DetectionSensor(World([(0.0, 0.0)]), R)
    assert sensor.check(1, 0.0, -20.0, 0.0, -(R + 0.1), 1.0) == []
    assert len(sensor.check(1, 0.0, -(R + 0.1), 0.0, -(R - 0.1), 2.0)) == 1


def test_a_coarse_step_cannot_jump_over_a_target():
    sensor = DetectionSensor(World([(50.0, 0.5)]), 1.0)
    assert len(sensor.check(1, 0.0, 0.0, 100.0, 0.0, 1.0)) == 1


def test_a_stationary_vehicle_detects_within_the_radius():
    sensor = DetectionSensor(World([(3.0, 4.0)]), R)
    assert len(sensor.check(1, 0.0, 0.0, 0.0, 0.0, 0.0)) == 1


def test_each_target_is_reported_once_per_vehicle():
    sensor = DetectionSensor(World([(0.0, 0.0), (0.0, 30.0)]), R)
    seg = (0.0, -10.0, 0.0, 10.0)
    assert len(sensor.check(1, *seg, 1.0)) == 1
    assert sensor.check(1, *seg, 2.0) == []
    assert len(sensor.check(2, *seg, 3.0)) == 1
    assert sensor.reported(1) == frozenset({0}) == sensor.reported(2)
    assert len(sensor.check(1, 0.0, 10.0, 0.0, 40.0, 4.0)) == 1
    assert sensor.reported(1) == frozenset({0, 1})


def test_targets_are_reported_in_the_order_passed():
    world = World([(0.0, 30.0), (1.0, 10.0), (-1.0, 20.0)])
    southbound = DetectionSensor(world, R).check(1, 0.0, 40.0, 0.0, 0.0, 1.0)
    northbound = DetectionSensor(world, R).check(1, 0.0, 0.0, 0.0, 40.0, 1.0)
    assert [d.y for d in southbound] == [30.0, 20.0, 10.0]
    assert [d.y for d in northbound] == [10.0, 20.0, 30.0]


def seg_point_distance(x0, y0, x1, y1, px, py):
    dx, dy = x1 - x0, y1 - y0
    L2 = dx * dx + dy * dy
    u = 0.0 if L2 == 0 else max(0.0, min(1.0, ((px - x0) * dx + (py - y0) * dy) / L2))
    return math.hypot(px - (x0 + u * dx), py - (y0 + u * dy))


coord = st.floats(-60, 60, allow_nan=False)


@settings(max_examples=200, deadline=None)
@given(targets=st.lists(st.tuples(coord, coord), min_size=1, max_size=8),
       seg=st.tuples(coord, coord, coord, coord), radius=st.floats(0.5, 20))
def test_detection_matches_a_brute_force_distance_check(targets, seg, radius):
    sensor = DetectionSensor(World(targets), radius)
    got = sorted((d.x, d.y) for d in sensor.check(1, *seg, 0.0))
    margin = 1e-9
    for tx, ty in targets:
        d = seg_point_distance(*seg, tx, ty)
        if d < radius - margin:
            assert (tx, ty) in got
        elif d > radius + margin:
            assert (tx, ty) not in got


def test_noise_is_drawn_from_the_seeded_rng():
    world = World([(0.0, 0.0), (0.0, 20.0)])
    seg = (0.0, -10.0, 0.0, 30.0)
    a = DetectionSensor(world, R, noise_m=1.0, rng=random.Random(11)).check(1, *seg, 0.0)
    b = DetectionSensor(world, R, noise_m=1.0, rng=random.Random(11)).check(1, *seg, 0.0)
    c = DetectionSensor(world, R, noise_m=1.0, rng=random.Random(12)).check(1, *seg, 0.0)
    assert a == b
    assert a != c
    assert all(d.x != 0.0 for d in a)
    assert abs(a[0].x) < 5.0 and abs(a[1].y - 20.0) < 5.0


def test_noise_has_the_requested_spread():
    rng = random.Random(3)
    errors = []
    for _ in range(400):
        sensor = DetectionSensor(World([(0.0, 0.0)]), R, noise_m=2.0, rng=rng)
        (d,) = sensor.check(1, -1.0, 0.0, 1.0, 0.0, 0.0)
        errors += [d.x, d.y]
    std = math.sqrt(sum(e * e for e in errors) / len(errors))
    assert 1.8 < std < 2.2


def test_a_noise_free_sensor_draws_no_randomness():
    rng = random.Random(4)
    state = rng.getstate()
    sensor = DetectionSensor(World([(0.0, 0.0)]), R, noise_m=0.0, rng=rng)
    assert sensor.check(1, -10.0, 0.0, 10.0, 0.0, 0.0)[0].x == 0.0
    assert rng.getstate() == state


def test_truth_index_maps_a_report_to_the_nearest_target():
    world = World([(0.0, 0.0, 0.0), (10.0, 0.0, 0.0), (10.0, 3.0, 0.0)])
    assert world.truth_index(0.4, -0.3, 1.0) == 0
    assert world.truth_index(10.0, 1.9, 2.0) == 2
    assert world.truth_index(5.0, 0.0, 1.0) is None


def test_an_empty_world_detects_nothing():
    assert DetectionSensor(World([]), R).check(1, -100.0, -100.0, 100.0, 100.0, 0.0) == []


def test_bad_sensor_parameters_are_refused():
    with pytest.raises(ValueError):
        DetectionSensor(World([]), 0.0)
    with pytest.raises(ValueError):
        DetectionSensor(World([]), 1.0, noise_m=-1.0)
    with pytest.raises(ValueError):
        DetectionSensor(World([]), 1.0, noise_m=1.0)
    with pytest.raises(ValueError):
        World([(1.0,)])
