"""Commands of the companion service and its deployment: `serve`, `replay`, `install-service`,
`sim-vehicle`, `trigger`, `config` and `states`."""

from __future__ import annotations

import argparse
import math
import sys

from riskland.config import defaults_toml, load_config
from riskland.control.lander import mermaid_diagram
from riskland.errors import RisklandError


def _cmd_serve(args: argparse.Namespace) -> int:
    import asyncio
    import logging
    import os

    from riskland.daemon.service import Daemon

    config = load_config(args.config)
    # journald stamps each line itself; a terminal gets the time from us.
    stamp = "" if os.environ.get("JOURNAL_STREAM") else "%(asctime)s "
    logging.basicConfig(level=logging.DEBUG if args.verbose else logging.INFO, format=stamp + "%(levelname)s %(name)s: %(message)s", stream=sys.stderr)
    asyncio.run(Daemon(config).run())
    return 0


def add_serve(sub: argparse._SubParsersAction) -> None:
    serve = sub.add_parser("serve", help="the companion service: take over on a failsafe and land, over MAVLink")
    serve.add_argument("--config", help="TOML configuration: [link], [camera], [triggers], [log] and the method's sections (default: built-in defaults)")
    serve.add_argument("--verbose", action="store_true", help="debug-level log lines")
    serve.set_defaults(func=_cmd_serve)


def _cmd_replay(args: argparse.Namespace) -> int:
    from riskland.records.replay import replay

    for path in replay(args.log, args.out, progress=sys.stderr.isatty()):
        print(f"wrote {path}")
    return 0


def add_replay(sub: argparse._SubParsersAction) -> None:
    rep = sub.add_parser("replay", help="draw each emergency of a flight log as an annotated video, as the live run saw it")
    rep.add_argument("log", help="a flight-<UTC time>.jsonl of riskland serve")
    rep.add_argument("--out", default="riskland-replay", help="output folder (default ./riskland-replay)")
    rep.set_defaults(func=_cmd_replay)


def _cmd_install_service(args: argparse.Namespace) -> int:
    from riskland.daemon.install_service import install_service

    for line in install_service(args.prefix, args.dry_run):
        print(line)
    if args.dry_run:
        print("dry run: nothing was changed")
    elif args.prefix == "/":
        print("next: edit /etc/riskland/riskland.toml, then: systemctl daemon-reload && systemctl enable --now riskland")
    else:
        print(f"next: copy {args.prefix} onto the companion computer's root, then run systemd-sysusers and systemctl daemon-reload there")
    return 0


def add_install_service(sub: argparse._SubParsersAction) -> None:
    install = sub.add_parser("install-service", help="create the riskland user, /etc/riskland, the state and log folders and the systemd unit")
    install.add_argument("--prefix", default="/", help="install under this root instead of / (for an image, or to look first)")
    install.add_argument("--dry-run", action="store_true", help="print what would be done, and do nothing")
    install.set_defaults(func=_cmd_install_service)


def _cmd_sim_vehicle(args: argparse.Namespace) -> int:
    import signal

    from riskland.emulation.mavlink_vehicle import MavlinkVehicle, SimEvent, run_vehicle
    from riskland.geometry import Pose
    from riskland.vehicle.dialect import Autopilot
    from riskland.vehicle.link import open_mavlink, parse_link_url

    links = []
    for flag, url in (("--out", args.out), ("--gcs", args.gcs)):
        if url is None:
            continue
        link = parse_link_url(url)
        if link.scheme not in ("udpin", "udpout"):
            raise RisklandError(f"{flag}: the test vehicle speaks UDP (udpout://HOST:PORT or udpin://HOST:PORT), got {url!r}")
        links.append(open_mavlink(link.pymavlink()[0], source_system=1, source_component=1, robust_parsing=True))
    north, east, altitude = args.start
    if not (altitude > 0 and math.isfinite(north) and math.isfinite(east)):
        raise RisklandError(f"--start: need finite X Y and an altitude > 0, got {north} {east} {altitude}")
    autopilot = Autopilot.PX4 if args.autopilot == "px4" else Autopilot.ARDUPILOT
    vehicle = MavlinkVehicle(autopilot, links, Pose.at(north, east, altitude), [SimEvent.parse(e) for e in args.at], log=print)
    stop = []
    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, lambda *_: stop.append(True))
    print(f"test vehicle: {autopilot.value} at ({north:g}, {east:g}) m, {altitude:g} m up, in {vehicle.mode}; links {args.out}" + (f", {args.gcs}" if args.gcs else ""), flush=True)
    run_vehicle(vehicle, until=lambda: bool(stop), duration_s=args.duration)
    return 0


def add_sim_vehicle(sub: argparse._SubParsersAction) -> None:
    sim = sub.add_parser("sim-vehicle", help="a MAVLink test vehicle (PX4 or ArduPilot dialect) to try riskland serve without SITL")
    sim.add_argument("--autopilot", choices=("px4", "ardupilot"), default="px4", help="which autopilot it speaks as (default px4)")
    sim.add_argument("--out", default="udpout://127.0.0.1:14540", help="the companion's link (default udpout://127.0.0.1:14540, where riskland serve listens)")
    sim.add_argument("--gcs", help="a ground station's link, routed to the companion like a real autopilot's (e.g. udpout://127.0.0.1:14550)")
    sim.add_argument("--start", type=float, nargs=3, default=(0.0, 0.0, 40.0), metavar=("X", "Y", "ALT"), help="hover X m north, Y m east, ALT m up to begin with (default 0 0 40)")
    sim.add_argument("--at", action="append", default=[], metavar="T:KIND[=VALUE]", help="an event at T s: battery, critical, mode=NAME, drop=SECONDS; repeatable")
    sim.add_argument("--duration", type=float, help="stop after this many seconds (default: run until interrupted)")
    sim.set_defaults(func=_cmd_sim_vehicle)


def _cmd_trigger(args: argparse.Namespace) -> int:
    from riskland.vehicle.ground_station import result_name, send_command

    try:
        system, component = (int(v) for v in args.target.split("/"))
    except ValueError:
        raise RisklandError(f"--target: expected SYSTEM/COMPONENT, got {args.target!r}") from None
    command = args.command if args.command is not None else 31011 if args.cancel else 31010
    result = send_command(args.url, command, (system, component), args.system, args.timeout)
    print(f"command {command} to {system}/{component}: {result_name(result)}")
    return 0 if result == 0 else 1


def add_trigger(sub: argparse._SubParsersAction) -> None:
    trigger = sub.add_parser("trigger", help="send riskland its trigger (or --cancel) as a ground station would, and print its answer")
    trigger.add_argument("--url", default="udpin://127.0.0.1:14550", help="the ground station's link (default udpin://127.0.0.1:14550; ArduPilot SITL: tcp://127.0.0.1:5763)")
    trigger.add_argument("--cancel", action="store_true", help="send the cancel command (31011) instead")
    trigger.add_argument("--command", type=int, help="another command id (as configured in [triggers])")
    trigger.add_argument("--target", default="1/191", help="the companion's SYSTEM/COMPONENT (default 1/191)")
    trigger.add_argument("--system", type=int, default=255, help="the system id to send as (default 255, the usual ground station)")
    trigger.add_argument("--timeout", type=float, default=5.0, help="seconds to wait for a HEARTBEAT, then for the answer (default 5)")
    trigger.set_defaults(func=_cmd_trigger)


def _cmd_config(args: argparse.Namespace) -> int:
    if args.check:
        load_config(args.check)
        print(f"{args.check}: ok")
    elif args.markdown:
        from riskland.config import reference_markdown

        print(reference_markdown(), end="")
    else:
        print(defaults_toml(), end="")
    return 0


def add_config(sub: argparse._SubParsersAction) -> None:
    config = sub.add_parser("config", help="print the documented default configuration, or check a file")
    config.add_argument("--check", metavar="FILE", help="validate FILE and report the first key at fault")
    config.add_argument("--markdown", action="store_true", help="print every key as a Markdown table (docs/configuration.md)")
    config.set_defaults(func=_cmd_config)


def _cmd_states(_: argparse.Namespace) -> int:
    print(mermaid_diagram())
    return 0


def add_states(sub: argparse._SubParsersAction) -> None:
    states = sub.add_parser("states", help="print the lander's state machine as a Mermaid diagram")
    states.set_defaults(func=_cmd_states)
