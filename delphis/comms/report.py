"""The status report every vehicle broadcasts (thesis 5.5.2, Figure 5.6).

It carries the sender's identity, position and intent (current goal) and its
whole mission history (completed goals and discovered targets), so that a
single received report brings a listener, or a vehicle that joins late, fully
up to date (5.5.4). Codecs in this package turn it into bytes; the compact
32-byte frame may carry only a page of the history, which ``covers`` says.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from delphis.plan.model import Target


@dataclass(frozen=True)
class StatusReport:
    auv: int
    vehicle_type: str
    t: float  # sender's mission clock when sent
    x: float
    y: float
    z: float = 0.0
    speed_mps: float = 0.0  # sender's average speed
    current_goal: str | None = None
    in_lock: bool = False  # sender has completed a leaf of the execution lock it is in
    completed: tuple[str, ...] = ()
    targets: tuple[Target, ...] = ()
    battery_fraction: float = 1.0
    payloads: tuple[str, ...] = ()
    # Goal names for which ``completed`` is authoritative; None means every goal.
    covers: frozenset[str] | None = field(default=None, compare=False)

    def covers_goal(self, name: str) -> bool:
        return self.covers is None or name in self.covers
