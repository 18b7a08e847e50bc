"""The root of every exception DELPHIS raises on purpose.

Each layer derives one base from :class:`DelphisError` (``PlanError``,
``BoardError``, ``CodecError``, ``ScenarioError``, ...) so that callers can
catch a layer's failures without catching programming errors, and the CLI can
turn any of them into a one-line message and a non-zero exit.
"""


class DelphisError(Exception):
    """Base of all deliberate DELPHIS errors."""


class Located:
    """Mixin giving an error a source location ``file:line:col``."""

    def location(self) -> str:
        """``file:line:col``, or just ``file`` when the problem has no single line."""
        file = getattr(self, "file", None) or "<input>"
        line = getattr(self, "line", None)
        if not line:
            return file
        return f"{file}:{line}:{getattr(self, 'col', None) or 1}"
