"""The daemon's loops stop when they are cancelled, so SIGTERM always reaches the hand-back."""

from __future__ import annotations

import asyncio

import pytest

from riskland.daemon.timing import sleep_or_wake


async def test_a_cancel_that_lands_as_the_wake_is_set_still_stops_the_sleep() -> None:
    # Python 3.11's asyncio.wait_for returned here instead of raising (CPython gh-86296): the
    # control loop then ran on, and the daemon never handed back on SIGTERM.
    wake = asyncio.Event()
    sleeper = asyncio.create_task(sleep_or_wake(10.0, wake))
    await asyncio.sleep(0)  # now waiting
    wake.set()
    sleeper.cancel()
    with pytest.raises(asyncio.CancelledError):
        await sleeper


async def test_the_sleep_says_whether_it_was_woken() -> None:
    wake = asyncio.Event()
    assert await sleep_or_wake(0.01, wake) is False
    asyncio.get_running_loop().call_later(0.01, wake.set)
    assert await sleep_or_wake(5.0, wake) is True
