"""The web mission viewer (``delphis view``): replay an event log, or follow a live fleet, in a browser.

:mod:`delphis.viewer.source` turns a replayed file or a live source of event
dicts into an :class:`~delphis.viewer.source.EventStore`;
:mod:`delphis.viewer.server` serves a store to the page over a WebSocket;
:mod:`delphis.viewer.live` holds the live sources (the LCM bus, a growing
file). The page itself is plain ES modules under ``static/``. See docs/viewer.md.
"""
