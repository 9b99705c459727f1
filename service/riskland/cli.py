"""The `riskland` command."""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence

from riskland import __version__
from riskland.config import defaults_toml, load_config
from riskland.control.lander import mermaid_diagram
from riskland.errors import RisklandError


def _cmd_bench(args: argparse.Namespace) -> int:
    from riskland.bench import bench_report, format_report

    if args.frames < 200:
        raise RisklandError(f"--frames: at least 200 frames give a stable p95, got {args.frames}")
    config = load_config(args.config)
    report = bench_report(config, args.frames, args.threads, progress=not args.json and sys.stderr.isatty())
    print(json.dumps(report) if args.json else format_report(report))
    return 0


def _cmd_config(args: argparse.Namespace) -> int:
    if args.check:
        load_config(args.check)
        print(f"{args.check}: ok")
    else:
        print(defaults_toml(), end="")
    return 0


def _cmd_states(_: argparse.Namespace) -> int:
    print(mermaid_diagram())
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="riskland", description="Vision-based risk-aware emergency landing.")
    parser.add_argument("--version", action="version", version=f"riskland {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    bench = sub.add_parser("bench", help="time each stage of the landing core per frame")
    bench.add_argument("--json", action="store_true", help="print one JSON object instead of a table")
    bench.add_argument("--frames", type=int, default=300, help="frames to time (≥ 200; default 300)")
    bench.add_argument("--threads", type=int, default=2, help="OpenCV threads (default 2, a small companion computer)")
    bench.add_argument("--config", help="TOML configuration (default: built-in defaults)")
    bench.set_defaults(func=_cmd_bench)

    config = sub.add_parser("config", help="print the documented default configuration, or check a file")
    config.add_argument("--check", metavar="FILE", help="validate FILE and report the first key at fault")
    config.set_defaults(func=_cmd_config)

    states = sub.add_parser("states", help="print the lander's state machine as a Mermaid diagram")
    states.set_defaults(func=_cmd_states)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except RisklandError as err:
        print(f"riskland: error: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    raise SystemExit(main())
