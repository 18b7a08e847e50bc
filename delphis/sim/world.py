"""The simulated seabed and the target-acquisition sensor (thesis 6.4.4).

The thesis replaced CADCAC with a module that knew where the targets were and
told a vehicle when it came within a threshold of one. :class:`DetectionSensor`
does the same, but tests the whole segment a vehicle travelled during a step
rather than its end point, so a coarse time step cannot jump over a target.
"""

from __future__ import annotations

import math
import random
from typing import Iterable, Sequence

from delphis.agent.ports import Detection


class World:
    """Ground truth: the positions ``(x, y, z)`` of the objects to be found."""

    def __init__(self, targets: Iterable[Sequence[float]]):
        pts = []
        for t in targets:
            if len(t) == 2:
                pts.append((float(t[0]), float(t[1]), 0.0))
            elif len(t) == 3:
                pts.append((float(t[0]), float(t[1]), float(t[2])))
            else:
                raise ValueError(f"a target is (x, y) or (x, y, z), got {t!r}")
        self.targets: tuple[tuple[float, float, float], ...] = tuple(pts)

    def __len__(self) -> int:
        return len(self.targets)

    def truth_index(self, x: float, y: float, tolerance: float) -> int | None:
        """Index of the nearest target within ``tolerance`` metres (horizontally) of (x, y), else None.

        Used to score a run: a reported or investigated position is credited to
        the real target it stands for.
        """
        best = None
        best_d2 = tolerance * tolerance
        for i, (tx, ty, _tz) in enumerate(self.targets):
            d2 = (tx - x) ** 2 + (ty - y) ** 2
            if d2 <= best_d2:
                best, best_d2 = i, d2
        return best


class DetectionSensor:
    """Reports each target once per vehicle when the vehicle's track passes within ``radius_m``.

    The reported position is the true one plus Gaussian noise of standard
    deviation ``noise_m`` on x and y, drawn from the run's seeded ``rng``. A
    noise-free sensor draws nothing, so switching noise on is the only thing
    that changes the rest of a run's random sequence.
    """

    def __init__(self, world: World, radius_m: float, noise_m: float = 0.0,
                 rng: random.Random | None = None, label: str = "target"):
        if not radius_m > 0.0:
            raise ValueError(f"detection radius must be > 0 m, got {radius_m!r}")
        if not noise_m >= 0.0:
            raise ValueError(f"position noise must be >= 0 m, got {noise_m!r}")
        if noise_m > 0.0 and rng is None:
            raise ValueError("a noisy sensor needs the run's seeded rng")
        self.world = world
        self.radius_m = float(radius_m)
        self.noise_m = float(noise_m)
        self.rng = rng
        self.label = label
        self._reported: dict[int, set[int]] = {}
        targets = world.targets
        r = self.radius_m
        if targets:
            self._box = (min(t[0] for t in targets) - r, max(t[0] for t in targets) + r,
                         min(t[1] for t in targets) - r, max(t[1] for t in targets) + r)
        else:
            self._box = (math.inf, -math.inf, math.inf, -math.inf)

    def reported(self, auv_id: int) -> frozenset[int]:
        """Indices of the targets already reported to ``auv_id``."""
        return frozenset(self._reported.get(auv_id, ()))

    def check(self, auv_id: int, x0: float, y0: float, x1: float, y1: float, t: float) -> list[Detection]:
        """Detections for the segment (x0, y0) -> (x1, y1) travelled by ``auv_id``, reported at time ``t``.

        Targets are returned in the order the vehicle passed them.
        """
        if x0 < x1:
            lox, hix = x0, x1
        else:
            lox, hix = x1, x0
        if y0 < y1:
            loy, hiy = y0, y1
        else:
            loy, hiy = y1, y0
        bx0, bx1, by0, by1 = self._box
        if hix < bx0 or lox > bx1 or hiy < by0 or loy > by1:
            return []
        seen = self._reported.get(auv_id)
        if seen is None:
            seen = self._reported[auv_id] = set()
        targets = self.world.targets
        if len(seen) == len(targets):
            return []
        r = self.radius_m
        r2 = r * r
        lox -= r
        hix += r
        loy -= r
        hiy += r
        dx = x1 - x0
        dy = y1 - y0
        seg2 = dx * dx + dy * dy
        hits = None
        for i, (tx, ty, _tz) in enumerate(targets):
            if tx < lox or tx > hix or ty < loy or ty > hiy or i in seen:
                continue
            px = tx - x0
            py = ty - y0
            if seg2 > 0.0:
                u = (px * dx + py * dy) / seg2
                u = 0.0 if u < 0.0 else (1.0 if u > 1.0 else u)
            else:
                u = 0.0
            ex = px - u * dx
            ey = py - u * dy
            if ex * ex + ey * ey <= r2:
                if hits is None:
                    hits = []
                hits.append((u, i))
        if hits is None:
            return []
        hits.sort()
        out = []
        sigma = self.noise_m
        for _u, i in hits:
            seen.add(i)
            tx, ty, tz = targets[i]
            if sigma > 0.0:
                assert self.rng is not None  # the constructor insists on one for a noisy sensor
                gauss = self.rng.gauss
                tx += gauss(0.0, sigma)
                ty += gauss(0.0, sigma)
            out.append(Detection(t=t, x=tx, y=ty, z=tz, label=self.label))
        return out
