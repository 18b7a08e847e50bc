"""The mission monitor (thesis 5.5.6): dynamic goal re-selection and conflict repair.

It aborts the current goal when a better one becomes available (a higher
priority goal, e.g. a newly found target) or when the goal stops being worth
doing (completed elsewhere, locked by a rollback). When a report shows a peer
on the same goal, or inside the same execution lock, both vehicles rank the
two of them the same way and the lower-ranked one breaks off: a vehicle that
has already started the lock keeps it, then the closer one, then the lower id.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

from delphis.agent.selection import select_goal
from delphis.comms.report import StatusReport

if TYPE_CHECKING:  # pragma: no cover
    from delphis.agent.agent import Agent


def conflict_rank(started: bool, x: float, y: float, goal_location, auv: int) -> tuple:
    """Lower keeps the goal. Computed identically by both parties from their own data."""
    d = 0.0 if goal_location is None else math.hypot(goal_location[0] - x, goal_location[1] - y)
    return (0 if started else 1, round(d, 3), auv)


class MissionMonitor:
    def __init__(self, agent: "Agent"):
        self.agent = agent
        self._checked: tuple[int, str] | None = None

    def check_better_goal(self) -> None:
        agent = self.agent
        goal = agent.goal
        if goal is None:
            return
        board = agent.board
        # Whether a better goal exists depends on the board, not on where we are
        # (priority decides, not distance), so an unchanged board needs no second look.
        key = (board.version, goal)
        if key == self._checked and not board.time_dependent:
            return
        self._checked = key
        if board.is_complete(goal):
            agent.abort("completed by another vehicle")
        elif not board.is_ready(goal):
            agent.abort("no longer ready")
        elif (top := board.top_ready_priority()) is None or top <= agent.plan.priority_of(goal):
            return  # nothing ready outranks the current goal, so nothing better can be chosen
        else:
            best = select_goal(board, agent.vehicle_state())
            if best is None or best == goal:
                return
            if agent.plan.priority_of(best) <= agent.plan.priority_of(goal):
                return
            agent.abort(f"better goal {best}")
        agent._decide()

    def check_conflict(self, report: StatusReport, peer_goal: str | None) -> None:
        agent = self.agent
        goal = agent.goal
        if goal is None or peer_goal is None:
            return
        plan = agent.plan
        theirs_locks = set(plan.execution_locks(peer_goal))
        shared = [lock for lock in plan.execution_locks(goal) if lock in theirs_locks]
        if goal != peer_goal and not shared:
            return
        mine = conflict_rank(agent.in_lock(), agent.x, agent.y, plan.location(goal), agent.auv)
        theirs = conflict_rank(report.in_lock, report.x, report.y, plan.location(peer_goal), report.auv)
        over = shared[0] if shared else goal
        if mine < theirs:
            agent._emit("conflict", goal=over, peer=report.auv, decision="keep")
            # The peer ranks the two of us the same way and breaks off: until it says what it
            # does instead, it no longer holds the goal (or lock) we keep.
            agent.board.set_current(report.auv, None)
            return
        agent._emit("conflict", goal=over, peer=report.auv, decision="yield")
        agent.abort(f"conflict with AUV {report.auv}")
        agent.yield_lock(shared)
        agent._decide()
