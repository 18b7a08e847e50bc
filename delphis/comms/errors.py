"""Errors of the communications layer.

Everything deliberate that goes wrong with status messages, codecs, channel
models or transports derives from :class:`CommsError`, so the CLI and the
experiment runner can report it without catching programming errors.
"""

from delphis.errors import DelphisError


class CommsError(DelphisError):
    """Base of the communications layer's errors."""


class ChannelError(CommsError):
    """A channel model was asked for with an unknown name or an impossible parameter.

    ``key`` names the parameter at fault (``model``, ``success``, ``max_blackout_s``).
    """

    def __init__(self, message: str, *, key: str | None = None):
        self.message = message
        self.key = key
        super().__init__(f"channel {key}: {message}" if key else message)
