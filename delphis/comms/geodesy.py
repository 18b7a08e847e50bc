"""Geodetic fixes to and from the plan's local frame (thesis 7.4.1: positions about a common origin).

The local frame has x east and y north in metres on the tangent plane at the
plan origin (WGS-84, via pymap3d's ENU conversion), and z down: depth below
the origin's altitude, measured along the vertical of the point itself. So a
vehicle holding 10 m depth reports z = 10 anywhere in the area, not 10 m plus
the drop of the tangent plane (about 2 m at 5 km), which a pure ENU "down"
would give and which would be wrong for depth-keeping vehicles.

``origin`` is ``(lat, lon)`` or ``(lat, lon, alt)`` in degrees and metres,
as :attr:`delphis.plan.Plan.origin` holds it.
"""

from __future__ import annotations

import math

import pymap3d

from delphis.comms.errors import CommsError


def _origin(origin) -> tuple[float, float, float]:
    if origin is None:
        raise CommsError("the plan has no geodetic origin; set one to convert between "
                         "latitude/longitude and the local frame")
    try:
        values = tuple(float(v) for v in origin)
    except (TypeError, ValueError):
        raise CommsError(f"origin must be (lat, lon) or (lat, lon, alt), not {origin!r}") from None
    if len(values) == 2:
        values = values + (0.0,)
    if len(values) != 3 or not all(math.isfinite(v) for v in values):
        raise CommsError(f"origin must be (lat, lon) or (lat, lon, alt), not {origin!r}")
    lat, lon, _ = values
    if not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0):
        raise CommsError(f"origin ({lat}, {lon}) is not a latitude and longitude in degrees")
    return values


def _finite(*values: float) -> None:
    for v in values:
        if not math.isfinite(v):
            raise CommsError(f"coordinates must be finite numbers, not {v}")


def geodetic_to_local(lat: float, lon: float, alt: float, origin) -> tuple[float, float, float]:
    """(x east, y north, z depth) in metres of a geodetic fix about ``origin``."""
    lat0, lon0, alt0 = _origin(origin)
    lat, lon, alt = float(lat), float(lon), float(alt)
    _finite(lat, lon, alt)
    if not -90.0 <= lat <= 90.0:
        raise CommsError(f"latitude {lat} is outside -90..90 degrees")
    e, n, _u = pymap3d.geodetic2enu(lat, lon, alt, lat0, lon0, alt0)
    return float(e), float(n), alt0 - alt


def local_to_geodetic(x: float, y: float, z: float, origin) -> tuple[float, float, float]:
    """(lat, lon, alt) of the local-frame point (x east, y north, z depth) about ``origin``.

    The inverse of :func:`geodetic_to_local`: the point with east/north
    ``x, y`` on the tangent plane and altitude ``alt0 - z``, found by
    adjusting the plane's up coordinate until the altitude matches (it
    converges to well under a micrometre in a few steps).
    """
    lat0, lon0, alt0 = _origin(origin)
    x, y, z = float(x), float(y), float(z)
    _finite(x, y, z)
    want = alt0 - z
    u = -z
    for _ in range(8):
        lat, lon, h = pymap3d.enu2geodetic(x, y, u, lat0, lon0, alt0)
        miss = want - float(h)
        if abs(miss) < 1e-9:
            break
        u += miss
    return float(lat), float(lon), want
