"""Live sources for ``delphis view --live``: the LCM bus, or a file still being written.

A live source is anything that yields event dicts over time (see
:data:`delphis.viewer.source.LiveSource`). The LCM one is the only part of the
viewer that knows about the bus, and it imports ``delphis.deploy`` only when
it is used, so the viewer works on machines without LCM.
"""

from __future__ import annotations

from typing import Iterable

from delphis.viewer.source import follow_file

__all__ = ["lcm_events", "follow_file"]


def lcm_events(url: str | None = None) -> Iterable[dict]:
    """The mission events a running fleet publishes on the LCM bus, as event dicts.

    Contract with ``delphis.deploy``: ``delphis.deploy.events.subscribe(url)``
    returns a (blocking) iterable of event dicts in the event-log vocabulary
    (docs/events.md), starting with the run header if the publisher still has
    it. The viewer drains it in a worker thread.
    """
    from delphis.deploy import events as deploy_events  # lazily: replay viewing never touches LCM

    return deploy_events.subscribe(url)
