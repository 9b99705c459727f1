"""The command-line reference, docs/cli.md, made from the parser itself so it cannot drift:

    python -m riskland.cli.reference > docs/cli.md

A test keeps the page in step with the code."""

from __future__ import annotations

import argparse
import functools
import re

from riskland.cli import build_parser

_WIDTH = 100  # the help is wrapped to this, not to the terminal of whoever made the page


def _subcommands(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    (sub,) = (a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return dict(sub.choices)


def _help(parser: argparse.ArgumentParser) -> str:
    parser.formatter_class = functools.partial(argparse.HelpFormatter, width=_WIDTH)
    # `trials --jobs` names this machine's core count; the page is the same on every machine.
    return re.sub(r"the cores, \d+\)", "the cores of the machine)", parser.format_help()).rstrip()


def markdown() -> str:
    parser = build_parser()
    commands = _subcommands(parser)
    lines = [
        "# The `riskland` command",
        "",
        "Every command and option, as `riskland COMMAND --help` prints them. This page is made from the",
        "parser (`python -m riskland.cli.reference > docs/cli.md`), and a test keeps it in step.",
        "",
        "```",
        _help(parser),
        "```",
    ]
    for name, sub in commands.items():
        lines += ["", f"## `riskland {name}`", "", "```", _help(sub), "```"]
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    print(markdown(), end="")
