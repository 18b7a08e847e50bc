"""The AUV monitor (thesis 5.5.5): predicting what silent peers are doing.

For a peer silent longer than a threshold, dead-reckon it from its last
reported position, average speed and current goal. When it should have
arrived, its goal is marked complete on the board with a *predicted* flag and
its next goal is predicted by calling :func:`select_goal` with the peer's
state — the recursive modelling method: the same decision procedure, another
vehicle's data, one level deep. Real reports replace all of this (see
``Agent.on_report``).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

from delphis.agent.selection import VehicleState, select_goal
from delphis.board.board import Provenance, Status
from delphis.plan.model import Hold, Investigate

if TYPE_CHECKING:  # pragma: no cover
    from delphis.agent.agent import Agent

MAX_STEPS_PER_TICK = 16


class AuvMonitor:
    def __init__(self, agent: "Agent"):
        self.agent = agent

    def predicting(self) -> bool:
        return any(rec.predicting for rec in self.agent.fleet.peers.values())

    def next_due(self) -> float:
        """The earliest time a prediction can change with no report arriving (inf: none)."""
        threshold = self.agent.config.silence_threshold_s
        version = self.agent.board.version
        due = math.inf
        for rec in self.agent.fleet.peers.values():
            if rec.last_report is None:
                continue
            if rec.predicting and rec.pred_version != version:
                return self.agent.clock.now()  # the board moved since this estimate: look again
            t = rec.pred_until if rec.predicting else rec.last_heard + threshold
            if t < due:
                due = t
        return due

    def predict(self) -> None:
        agent = self.agent
        now = agent.clock.now()
        threshold = agent.config.silence_threshold_s
        for auv in agent.fleet.known():
            rec = agent.fleet.peers[auv]
            report = rec.last_report
            if report is None or now - rec.last_heard < threshold:
                continue
            if not rec.predicting:
                rec.predicting = True
                rec.pred_t = rec.last_heard
                rec.pred_x, rec.pred_y = report.x, report.y
                rec.pred_goal = agent.board.current.get(auv)
                lock_of_goal: tuple[str, ...] = ()
                if report.in_lock and rec.pred_goal is not None and rec.pred_goal in agent.plan:
                    lock_of_goal = agent.plan.completion_locks(rec.pred_goal)
                rec.pred_committed = lock_of_goal
            elif rec.pred_version == agent.board.version and now < rec.pred_until:
                # Nothing has changed since the last step and the peer is still under way.
                if agent.log.enabled and rec.pred_leg is not None:
                    self._place(rec, now)
                    agent._emit("estimate", peer=rec.auv, goal=rec.pred_goal, x=rec.pred_x, y=rec.pred_y)
                continue
            self._advance(rec, now)
            rec.pred_version = agent.board.version
            rec.pred_until = rec.pred_leg[7] if rec.pred_leg is not None else float("inf")

    @staticmethod
    def _place(rec, now: float) -> None:
        """Move the estimate along the predicted step in progress to time ``now``."""
        _, t0, x0, y0, loc, travel, _, _ = rec.pred_leg
        if loc is not None:
            frac = 1.0 if travel <= 0 else min(1.0, (now - t0) / travel)
            rec.pred_x = x0 + (loc[0] - x0) * frac
            rec.pred_y = y0 + (loc[1] - y0) * frac

    def _advance(self, rec, now: float) -> None:
        agent = self.agent
        board = agent.board
        plan = agent.plan
        factor = agent.config.prediction_speed_factor
        speed = max(rec.speed_mps, 0.05) * factor
        # The viewer draws the prediction line from the peer's last reported position.
        from_x, from_y = rec.last_report.x, rec.last_report.y
        logging = agent.log.enabled
        for _ in range(MAX_STEPS_PER_TICK):
            goal = rec.pred_goal
            if goal is not None and (goal not in plan or board.is_complete(goal) or not board.is_ready(goal)):
                # Done by someone else meanwhile: the peer would choose again from where it is now.
                if rec.pred_leg is not None:
                    self._place(rec, now)
                    rec.pred_t = now
                goal = rec.pred_goal = None
                rec.pred_leg = None
            if goal is None:
                state = VehicleState(rec.auv, rec.pred_x, rec.pred_y, 0.0, rec.payloads, rec.pred_t,
                                     1.0, rec.pred_committed)
                goal = select_goal(board, state)
                rec.pred_goal = goal
                board.set_current(rec.auv, goal)
                if goal is None:
                    rec.pred_t = now
                    return
                if logging:
                    agent._emit("predict", peer=rec.auv, goal=None, next=goal, x=rec.pred_x, y=rec.pred_y,
                                from_x=from_x, from_y=from_y)
            if rec.pred_leg is None or rec.pred_leg[0] != goal:
                op = plan[goal].operation
                loc = plan.location(goal)
                travel = 0.0 if loc is None else math.hypot(loc[0] - rec.pred_x, loc[1] - rec.pred_y) / speed
                dwell = op.duration_s / factor if isinstance(op, (Hold, Investigate)) else 0.0
                rec.pred_leg = (goal, rec.pred_t, rec.pred_x, rec.pred_y, loc, travel, dwell,
                                rec.pred_t + travel + dwell)
            _, t0, x0, y0, loc, travel, dwell, arrive = rec.pred_leg
            if arrive > now:
                # Still under way; where exactly matters only to the log and is computed on demand.
                if logging:
                    self._place(rec, now)
                    agent._emit("estimate", peer=rec.auv, goal=goal, x=rec.pred_x, y=rec.pred_y)
                return
            if loc is not None:
                rec.pred_x, rec.pred_y = loc[0], loc[1]
            rec.pred_t = arrive
            rec.pred_leg = None
            board.post_done(goal, Status(Provenance.PREDICTED, arrive, rec.auv))
            if logging:
                agent._emit("predict", peer=rec.auv, goal=goal, next=None, x=rec.pred_x, y=rec.pred_y,
                            from_x=from_x, from_y=from_y)
                agent._emit("complete", goal=goal, provenance="predicted", by=rec.auv)
            rec.pred_committed = tuple(c for c in plan.completion_locks(goal) if not board.is_complete(c))
            rec.pred_goal = None
            board.set_current(rec.auv, None)
