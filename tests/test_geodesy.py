"""Geodetic fixes to and from the local frame about the plan origin."""

from __future__ import annotations

import math

import pymap3d
import pytest
from hypothesis import given, settings, strategies as st

from delphis.board import Board
from delphis.comms.errors import CommsError
from delphis.comms.frame import FrameCodec
from delphis.comms.geodesy import geodetic_to_local, local_to_geodetic
from delphis.comms.report import StatusReport
from delphis.plan.model import Target
from delphis.plan.vignettes import build_vignette

ORIGINS = [(56.0, -3.0, 0.0), (-33.9, 151.2, 12.0), (0.0, 0.0, 0.0), (70.5, 179.99, -4.0)]


def _metres_apart(a, b, origin) -> float:
    """3-D distance between two geodetic points, through ECEF (independent of the code under test)."""
    pa = pymap3d.geodetic2ecef(*a)
    pb = pymap3d.geodetic2ecef(*b)
    return math.dist(pa, pb)


@settings(max_examples=150, deadline=None)
@given(origin=st.sampled_from(ORIGINS), r=st.floats(0.0, 5000.0), bearing=st.floats(0.0, 2 * math.pi),
       depth=st.floats(0.0, 300.0))
def test_local_geodetic_local_round_trip_below_a_millimetre(origin, r, bearing, depth):
    x, y = r * math.sin(bearing), r * math.cos(bearing)
    lat, lon, alt = local_to_geodetic(x, y, depth, origin)
    back = geodetic_to_local(lat, lon, alt, origin)
    assert math.dist(back, (x, y, depth)) < 1e-3
    assert alt == pytest.approx(origin[2] - depth, abs=1e-9)


@settings(max_examples=150, deadline=None)
@given(origin=st.sampled_from(ORIGINS), r=st.floats(0.0, 5000.0), bearing=st.floats(0.0, 2 * math.pi),
       depth=st.floats(0.0, 300.0))
def test_geodetic_local_geodetic_round_trip_below_a_millimetre(origin, r, bearing, depth):
    lat0, lon0, alt0 = origin
    # A fix about r metres from the origin, stepped in degrees (not through the code under test).
    dn = r * math.cos(bearing) / 111_320.0
    de = r * math.sin(bearing) / (111_320.0 * math.cos(math.radians(lat0)))
    fix = (lat0 + dn, lon0 + de, alt0 - depth)
    x, y, z = geodetic_to_local(*fix, origin)
    assert math.hypot(x, y) < 5100
    assert z == pytest.approx(depth, abs=1e-9)
    back = local_to_geodetic(x, y, z, origin)
    assert _metres_apart(back, fix, origin) < 1e-3


def test_axes_point_east_north_and_down():
    origin = (56.0, -3.0, 0.0)
    x, y, z = geodetic_to_local(56.0, -2.99, 0.0, origin)
    assert x > 600 and abs(y) < 1.0 and z == 0.0
    x, y, z = geodetic_to_local(56.01, -3.0, -20.0, origin)
    assert y > 1100 and abs(x) < 1e-6 and z == 20.0
    # Depth is along the point's own vertical: 10 m deep 5 km away is z = 10, not 12.
    lat, lon, alt = local_to_geodetic(5000.0, 0.0, 10.0, origin)
    assert alt == pytest.approx(-10.0)
    assert geodetic_to_local(lat, lon, -10.0, origin)[2] == pytest.approx(10.0)


def test_a_two_element_origin_means_altitude_zero():
    assert geodetic_to_local(56.001, -3.0, -5.0, (56.0, -3.0)) == geodetic_to_local(56.001, -3.0, -5.0,
                                                                                    (56.0, -3.0, 0.0))


@pytest.mark.parametrize("origin", [None, (95.0, 0.0), (1.0,), ("a", "b"), (float("nan"), 0.0)])
def test_bad_origins_raise_comms_error(origin):
    with pytest.raises(CommsError):
        geodetic_to_local(56.0, -3.0, 0.0, origin)


def test_non_finite_coordinates_raise_comms_error():
    with pytest.raises(CommsError):
        local_to_geodetic(float("inf"), 0.0, 0.0, (56.0, -3.0))
    with pytest.raises(CommsError):
        geodetic_to_local(float("nan"), 0.0, 0.0, (56.0, -3.0))


def test_one_target_seen_by_two_vehicles_half_a_metre_apart_is_merged():
    """Two geodetic fixes 0.5 m apart 3 km out land within the 3 m merge radius, even through the frame."""
    origin = (56.0, -3.0, 0.0)
    lat, lon, alt = local_to_geodetic(2100.0, -2100.0, 15.0, origin)
    north = 0.5 / 111_320.0  # half a metre of latitude, in degrees
    fix_a = (lat, lon, alt)
    fix_b = (lat + north * 0.6, lon + north * 0.8 / math.cos(math.radians(lat)), alt)
    assert _metres_apart(fix_a, fix_b, origin) == pytest.approx(0.5, abs=0.01)
    a = geodetic_to_local(*fix_a, origin)
    b = geodetic_to_local(*fix_b, origin)
    assert math.dist(a, b) == pytest.approx(0.5, abs=0.01)

    plan = build_vignette("mcm").plan
    codec = FrameCodec(plan, 2, x_range=(-4096.0, 4096.0))
    sent = StatusReport(2, "intervention", 0.0, 0.0, 0.0, targets=(Target(2, 1, b[0], b[1], b[2]),))
    heard = codec.decode(codec.encode(sent)).targets[0]
    board = Board(plan)
    first, new_a = board.learn_target(Target(1, 1, *a), merge_radius_m=3.0)
    second, new_b = board.learn_target(heard, merge_radius_m=3.0)
    assert new_a and not new_b
    assert second == first
