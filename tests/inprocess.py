"""The real daemon in this process, landing the MAVLink test vehicle once (in its own process)
on the trigger command; for tests that look inside the daemon or replace a part of it."""

from __future__ import annotations

import asyncio
import dataclasses
from collections.abc import Awaitable, Callable
from pathlib import Path

from riskland.config import Config
from riskland.daemon.service import Daemon
from riskland.bench.e2e import TRIGGER_COMMAND, TRIGGER_COMMAND_TARGET, test_vehicle, until_landed, until_ready
from riskland.daemon.sd_notify import Notifier
from riskland.vehicle.ground_station import send_command


def land_once(log_dir: Path, config: Config | None = None, notifier: Notifier | None = None, after: Callable[[Daemon], Awaitable[object]] | None = None) -> tuple[dict, object]:
    """Trigger, land, then `after(daemon)` while it is back in STANDBY; the landing record and
    what `after` returned."""
    config = config or Config()

    async def fly(companion_url: str, gcs_url: str) -> tuple[dict, object]:
        flown = dataclasses.replace(config, link=dataclasses.replace(config.link, url=companion_url), log=dataclasses.replace(config.log, dir=str(log_dir)))
        daemon = Daemon(flown, notifier=notifier)
        run = asyncio.create_task(daemon.run())
        try:
            await until_ready(daemon, run)
            assert await asyncio.to_thread(send_command, gcs_url, TRIGGER_COMMAND, TRIGGER_COMMAND_TARGET) == 0
            landing = await until_landed(run, log_dir)
            return landing, await after(daemon) if after is not None else None
        finally:
            daemon.request_stop("test done")
            await run

    with test_vehicle("px4", log_dir.parent) as (companion_url, gcs_url):
        return asyncio.run(fly(companion_url, gcs_url))
