"""The `riskland` command: the parser and its dispatch. Each command lives in the module of its
kind (landing, perception, service) with the function that adds its parser, and imports what
it needs only when it runs, so `riskland --help` stays fast. The command line sits on top of
everything and may import any part of the package; nothing imports it."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from riskland import __version__
from riskland.cli import evaluation, heights, landing, perception, service
from riskland.errors import RisklandError

# The order `riskland --help` lists them in.
_COMMANDS = (
    landing.add_bench, landing.add_demo,
    perception.add_segment, perception.add_export, perception.add_train, perception.add_pretrain, perception.add_pseudo_label, evaluation.add_evaluate,
    service.add_serve, landing.add_trials, service.add_replay, service.add_install_service, service.add_sim_vehicle, service.add_trigger,
    service.add_config, service.add_states, landing.add_scene_heights, heights.add_heights, heights.add_heights_eval,
)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="riskland", description="Vision-based risk-aware emergency landing.")
    parser.add_argument("--version", action="version", version=f"riskland {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for add in _COMMANDS:
        add(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except RisklandError as err:
        print(f"riskland: error: {err}", file=sys.stderr)
        return 2
