"""Running a coroutine from a test, whatever else the test session has running.

The browser tests keep Playwright's sync API alive for the whole session, and it
leaves an asyncio loop installed in the main thread, where ``asyncio.run`` then
refuses to start. A fresh thread has no loop, so the coroutine runs there.
"""

from __future__ import annotations

import asyncio
import threading


def run(coro):
    result: list = []
    error: list[BaseException] = []

    def target() -> None:
        try:
            result.append(asyncio.run(coro))
        except BaseException as exc:  # re-raised in the test's thread
            error.append(exc)

    thread = threading.Thread(target=target, name="test-asyncio")
    thread.start()
    thread.join()
    if error:
        raise error[0]
    return result[0]
