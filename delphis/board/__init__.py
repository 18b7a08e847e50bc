"""The replicated blackboard: goal states with provenance, merge and rollback."""

from delphis.board.board import (  # noqa: F401
    COMPLETE, LOCKED, READY, Board, BoardError, Provenance, Status,
)
