"""The one way the daemon's loops wait: a sleep that a wake event cuts short."""

from __future__ import annotations

import asyncio
import contextlib


async def sleep_or_wake(seconds: float, wake: asyncio.Event) -> bool:
    """Sleep, or less if `wake` is set meanwhile; whether it was."""
    # Not asyncio.wait_for: on Python 3.11 it returns instead of raising when the task is
    # cancelled just as `wake` is set (CPython gh-86296), and a loop that swallowed its
    # cancel kept the daemon from handing back on SIGTERM.
    with contextlib.suppress(TimeoutError):
        async with asyncio.timeout(max(seconds, 0.0)):
            await wake.wait()
    return wake.is_set()
