"""Ground truth: what really happened in a run, counted the thesis's way (6.5.2).

Shared by the simulator and by ``delphis launch`` (where the vehicle
simulators know the true positions), so both report metrics counted by the
same rules; docs/metrics.md states them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

ARRIVAL_SLACK_M = 0.5


@dataclass
class GroundTruth:
    static_goals: list[str]  # leaf goals of the plan as loaded
    world_targets: list[tuple[float, float, float]]
    target_match_radius_m: float = 4.0
    achieved: dict[tuple, list[tuple[int, float]]] = field(default_factory=dict)
    found: set[int] = field(default_factory=set)

    def target_index(self, x: float, y: float) -> int | None:
        best, best_d = None, self.target_match_radius_m
        for i, t in enumerate(self.world_targets):
            d = math.hypot(t[0] - x, t[1] - y)
            if d <= best_d:
                best, best_d = i, d
        return best

    def detected(self, x: float, y: float) -> None:
        idx = self.target_index(x, y)
        if idx is not None:
            self.found.add(idx)

    def finished(self, auv: int, goal: str, t: float, true_xy, goal_xyz, tolerance_m: float,
                 is_target: bool) -> bool:
        """A vehicle says it finished ``goal``; record it if it really did. Returns whether it counted."""
        if goal_xyz is not None:
            if math.hypot(true_xy[0] - goal_xyz[0], true_xy[1] - goal_xyz[1]) > tolerance_m + ARRIVAL_SLACK_M:
                return False
        if is_target:
            idx = None if goal_xyz is None else self.target_index(goal_xyz[0], goal_xyz[1])
            if idx is None:
                return False
            identity = ("target", idx)
        else:
            identity = ("goal", goal)
        self.achieved.setdefault(identity, []).append((auv, t))
        return True

    def metrics(self) -> dict:
        reached = set(self.achieved)
        missed_static = sum(1 for g in self.static_goals if ("goal", g) not in reached)
        investigated = {k[1] for k in reached if k[0] == "target"}
        return {
            "goals_total": len(self.static_goals) + len(self.found),
            "goals_missed": missed_static + len(self.found - investigated),
            "goals_redundant": sum(len(v) - 1 for v in self.achieved.values()),
            "targets_total": len(self.world_targets),
            "targets_found": len(self.found),
            "targets_investigated": len(investigated),
        }
