"""Ground truth: what really happened in a run, counted the thesis's way (6.5.2).

Shared by the simulator and by ``delphis launch`` (where the vehicle
simulators know the true positions), so both report metrics counted by the
same rules; docs/metrics.md states them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from delphis.sim.world import World

ARRIVAL_SLACK_M = 0.5


@dataclass
class GroundTruth:
    static_goals: list[str]  # leaf goals of the plan as loaded
    world_targets: list[tuple[float, float, float]]
    target_match_radius_m: float = 4.0
    achieved: dict[tuple, list[tuple[int, float]]] = field(default_factory=dict)
    found: set[int] = field(default_factory=set)

    @classmethod
    def for_mission(cls, mission) -> "GroundTruth":
        """Ground truth for a :class:`delphis.sim.mission.Mission`: its plan's leaves, its targets."""
        return cls([g.name for g in mission.plan.leaves() if not g.invalidated], list(mission.targets),
                   mission.target_match_radius_m)

    def __post_init__(self) -> None:
        self._world = World(self.world_targets)

    def target_index(self, x: float, y: float) -> int | None:
        """The real target a reported or investigated position stands for, if any."""
        return self._world.truth_index(x, y, self.target_match_radius_m)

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
        identity: tuple[str, int | str]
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
