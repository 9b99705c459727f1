"""The `riskland` command."""

from __future__ import annotations

import argparse
import json
import math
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
    if args.landings < 0:
        raise RisklandError(f"--landings: must be ≥ 0, got {args.landings}")
    report = bench_report(config, args.frames, args.threads, args.landings, progress=not args.json and sys.stderr.isatty())
    print(json.dumps(report) if args.json else format_report(report))
    return 0


def _cmd_demo(args: argparse.Namespace) -> int:
    from pathlib import Path

    from riskland.demo import run_demo
    from riskland.emulation.scene import load_scene
    from riskland.emulation.synthetic import generate_scene
    from riskland.geometry import Pose
    from riskland.perception.label_segmenter import LabelSegmenter

    config = load_config(args.config)
    scene = load_scene(args.scene) if args.scene else generate_scene(args.seed)
    if scene.labels is None:
        raise RisklandError(
            f"scene {scene.name!r} has no labels: the demo's segmenter reads them (the oracle); "
            "give the scene a labels image"
        )
    if args.static:
        scene = scene.static()
    north, east, altitude = args.start
    if not (altitude > 0 and math.isfinite(north) and math.isfinite(east)):
        raise RisklandError(f"--start: need finite X Y and an altitude > 0, got {north} {east} {altitude}")
    half_ns, half_ew = (e / 2 for e in scene.extent_m)
    if abs(north) > half_ns or abs(east) > half_ew:
        raise RisklandError(f"--start: ({north}, {east}) is outside the scene (±{half_ns:.0f} m north, ±{half_ew:.0f} m east)")
    segmenter = LabelSegmenter(config.perception.risk_table or None)
    out = run_demo(
        scene, Pose.at(north, east, altitude), config, segmenter, Path(args.out),
        seed=args.seed, controlled=not args.baseline, progress=not args.quiet,
    )
    r = out.result.summary()
    verdict = "landed safely" if r["success"] else ("landed on a hazard" if r["landed"] else "did not land")
    hazard = "beyond 20 m" if r["nearest_hazard_m"] is None else f"{r['nearest_hazard_m']} m"
    print(f"{verdict}: touchdown at {r['touchdown_xy_m']} m after {r['time_s']} s (nearest hazard {hazard}), {r['wall_s']} s wall")
    print(f"wrote {out.video}, {out.trajectory}, {out.summary}")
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
    bench.add_argument("--landings", type=int, default=3, help="whole emulated landings to time (default 3; 0 skips)")
    bench.add_argument("--config", help="TOML configuration (default: built-in defaults)")
    bench.set_defaults(func=_cmd_bench)

    demo = sub.add_parser("demo", help="fly one emulated emergency landing and write a video, a plot and a summary")
    demo.add_argument("--scene", help="scene manifest (TOML) or folder; default: the built-in synthetic scene")
    demo.add_argument("--seed", type=int, default=0, help="seed of the synthetic scene and the flight (default 0)")
    demo.add_argument("--out", default="riskland-demo", help="output folder (default ./riskland-demo)")
    demo.add_argument("--start", type=float, nargs=3, default=(0.0, 0.0, 40.0), metavar=("X", "Y", "ALT"),
                      help="start north and east of the scene centre, and altitude, in metres (default 0 0 40)")
    demo.add_argument("--static", action="store_true", help="freeze the scene at t = 0")
    demo.add_argument("--baseline", action="store_true", help="fly the uncontrolled baseline (random spot) instead")
    demo.add_argument("--config", help="TOML configuration (default: built-in defaults)")
    demo.add_argument("--quiet", action="store_true", help="no progress bar")
    demo.set_defaults(func=_cmd_demo)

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
