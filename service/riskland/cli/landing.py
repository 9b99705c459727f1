"""Commands that fly the core in the emulator: `bench`, `demo` and `trials`."""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys

from riskland.config import Config, PerceptionConfig, load_config
from riskland.emulation.dynamics import DynamicsConfig, wind_from_spec
from riskland.emulation.loop import FlightConfig
from riskland.errors import RisklandError
from riskland.perception import SHIPPED_MODEL


def _chosen_perception(config: Config, oracle: bool, model: str | None) -> PerceptionConfig:
    """The configured perception, with --oracle or --model applied."""
    return dataclasses.replace(
        config.perception,
        **({"segmenter": "oracle"} if oracle else {}),
        **({"model": model, "segmenter": "network"} if model else {}),
    )


def _cmd_bench(args: argparse.Namespace) -> int:
    from riskland.bench.core import bench_report, format_report

    if args.frames < 200:
        raise RisklandError(f"--frames: at least 200 frames give a stable p95, got {args.frames}")
    config = load_config(args.config)
    if args.soak is not None:
        from riskland.bench.soak import format_soak_report, run_soak_bench

        if not args.soak > 0:
            raise RisklandError(f"--soak: must be > 0 minutes, got {args.soak}")
        report = run_soak_bench(config, args.soak, args.autopilot, progress=not args.json and sys.stderr.isatty())
        print(json.dumps(report) if args.json else format_soak_report(report))
        return 0
    if args.e2e:
        from riskland.bench.e2e import format_e2e_report, run_e2e_bench

        if not args.standby_s > 0:
            raise RisklandError(f"--standby-s: must be > 0, got {args.standby_s}")
        if args.model:
            config = dataclasses.replace(config, perception=dataclasses.replace(config.perception, model=args.model))
        report = run_e2e_bench(config, args.autopilot, args.standby_s, progress=not args.json and sys.stderr.isatty())
        print(json.dumps(report) if args.json else format_e2e_report(report))
        return 0
    if args.landings < 0:
        raise RisklandError(f"--landings: must be ≥ 0, got {args.landings}")
    report = bench_report(config, args.frames, args.threads, args.landings, progress=not args.json and sys.stderr.isatty(), model_path=args.model)
    print(json.dumps(report) if args.json else format_report(report))
    return 0


def add_bench(sub: argparse._SubParsersAction) -> None:
    bench = sub.add_parser("bench", help="time each stage of the landing core per frame")
    bench.add_argument("--json", action="store_true", help="print one JSON object instead of a table")
    bench.add_argument("--frames", type=int, default=300, help="frames to time (≥ 200; default 300)")
    bench.add_argument("--threads", type=int, default=2, help="OpenCV threads (default 2, a small companion computer)")
    bench.add_argument("--landings", type=int, default=3, help="whole emulated landings to time (default 3; 0 skips)")
    bench.add_argument("--model", default=str(SHIPPED_MODEL), help="segmentation model to time (default: models/riskland-unet.onnx)")
    bench.add_argument("--config", help="TOML configuration (default: built-in defaults)")
    bench.add_argument("--e2e", action="store_true",
                       help="instead: fly riskland serve against the MAVLink test vehicle, for frame→setpoint latency, setpoint intervals and STANDBY CPU")
    bench.add_argument("--soak", type=float, metavar="MINUTES",
                       help="instead: riskland serve in STANDBY beside the MAVLink test vehicle for MINUTES, then a landing: memory, threads, file descriptors, CPU and the flight log over that time")
    bench.add_argument("--autopilot", choices=("px4", "ardupilot"), default="px4", help="--e2e and --soak: the test vehicle's dialect (default px4)")
    bench.add_argument("--standby-s", type=float, default=20.0, help="--e2e: seconds of STANDBY to measure the CPU over, per setting (default 20)")
    bench.set_defaults(func=_cmd_bench)


def _cmd_demo(args: argparse.Namespace) -> int:
    from pathlib import Path

    from riskland.evaluation.demo import run_demo
    from riskland.emulation.scene import load_scene
    from riskland.emulation.synthetic import SyntheticSpec, generate_scene
    from riskland.geometry import Pose
    from riskland.emulation.segmenters import open_segmenter

    config = load_config(args.config)
    perception = _chosen_perception(config, args.oracle, args.model)
    scene = load_scene(args.scene) if args.scene else generate_scene(args.seed, SyntheticSpec(heights=args.heights))
    if args.height_cue:
        config = dataclasses.replace(config, height=dataclasses.replace(config.height, enabled=True))
    config, flight = _flight_conditions(config, args)
    if scene.labels is None and perception.segmenter == "oracle":
        raise RisklandError(f"scene {scene.name!r} has no labels for the oracle to read: give it a labels image, or use the network")
    if args.static:
        scene = scene.static()
    north, east, altitude = args.start
    if not (altitude > 0 and math.isfinite(north) and math.isfinite(east)):
        raise RisklandError(f"--start: need finite X Y and an altitude > 0, got {north} {east} {altitude}")
    half_ns, half_ew = (e / 2 for e in scene.extent_m)
    if abs(north) > half_ns or abs(east) > half_ew:
        raise RisklandError(f"--start: ({north}, {east}) is outside the scene (±{half_ns:.0f} m north, ±{half_ew:.0f} m east)")
    segmenter = open_segmenter(perception)
    out = run_demo(
        scene, Pose.at(north, east, altitude), config, segmenter, Path(args.out),
        seed=args.seed, controlled=not args.baseline, progress=not args.quiet, flight=flight,
    )
    r = out.result.summary()
    if not r["landed"]:
        verdict = "did not land"
    elif r["success"] is None:
        verdict = "landed (the scene has no labels to judge the spot by)"
    else:
        verdict = "landed safely" if r["success"] else "landed on a hazard"
    hazard = "beyond 20 m" if r["nearest_hazard_m"] is None else f"{r['nearest_hazard_m']} m"
    print(f"{verdict}: touchdown at {r['touchdown_xy_m']} m after {r['time_s']} s (nearest hazard {hazard}), {r['wall_s']} s wall")
    if r["without_gps_s"] is not None:
        believed = "its position error unknown (it did not land)" if r["position_error_m"] is None else f"touching down {r['position_error_m']} m from where it believed"
        print(f"flew {r['without_gps_s']} s without the GPS ({'on visual odometry' if config.odometry.enabled else 'aborted to the autopilot'}), {believed}")
    print(f"wrote {out.video}, {out.trajectory}, {out.summary}")
    return 0


def _flight_conditions(config: Config, args: argparse.Namespace) -> tuple[Config, FlightConfig]:
    """`--gps-loss-after`, `--odometry` and `--wind`: when the position goes, whether vision goes
    on, and what pushes the vehicle off its spot when nothing holds it."""
    after = args.gps_loss_after
    if after is not None and not (math.isfinite(after) and after >= 0):
        raise RisklandError(f"--gps-loss-after: seconds after the trigger, at least 0, got {after}")
    if args.odometry:
        config = dataclasses.replace(config, odometry=dataclasses.replace(config.odometry, enabled=True))
    dynamics = DynamicsConfig()
    if args.wind:
        try:
            dynamics = wind_from_spec(args.wind)
        except ValueError as err:
            raise RisklandError(str(err)) from None
    return config, FlightConfig(gps_loss_after_s=after, dynamics=dynamics)


def _add_flight_conditions(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--gps-loss-after", type=float, metavar="SECONDS",
                        help="the autopilot loses its position this long after the trigger; its own estimate then drifts as dead reckoning does")
    parser.add_argument("--odometry", action="store_true", help="land on visual odometry when the position is lost (odometry.enabled), instead of aborting")
    parser.add_argument("--wind", metavar="SPEED[@DIRECTION]",
                        help="a steady wind of SPEED m/s from DIRECTION degrees (clockwise from north; default 0), with gusts of a quarter of it")


def add_demo(sub: argparse._SubParsersAction) -> None:
    demo = sub.add_parser("demo", help="fly one emulated emergency landing and write a video, a plot and a summary")
    demo.add_argument("--scene", help="scene manifest (TOML) or folder; default: the built-in synthetic scene")
    demo.add_argument("--seed", type=int, default=0, help="seed of the synthetic scene and the flight (default 0)")
    demo.add_argument("--out", default="riskland-demo", help="output folder (default ./riskland-demo)")
    demo.add_argument("--start", type=float, nargs=3, default=(0.0, 0.0, 40.0), metavar=("X", "Y", "ALT"),
                      help="start north and east of the scene centre, and altitude, in metres (default 0 0 40)")
    demo.add_argument("--static", action="store_true", help="freeze the scene at t = 0")
    demo.add_argument("--heights", action="store_true", help="the built-in scene stands up: roofs, crowns and parked cars have heights (2.5D)")
    demo.add_argument("--height-cue", action="store_true", help="read height from motion and make what stands up high risk (height.enabled)")
    _add_flight_conditions(demo)
    demo.add_argument("--baseline", action="store_true", help="fly the uncontrolled baseline (random spot) instead")
    demo.add_argument("--model", help="segment with this network file (default: the shipped models/riskland-unet.onnx)")
    demo.add_argument("--oracle", action="store_true", help="read the scene's labels instead of segmenting (the upper bound)")
    demo.add_argument("--config", help="TOML configuration (default: built-in defaults)")
    demo.add_argument("--quiet", action="store_true", help="no progress bar")
    demo.set_defaults(func=_cmd_demo)


def _cmd_trials(args: argparse.Namespace) -> int:
    from pathlib import Path

    from riskland.evaluation.trials import parse_configs, run_study

    config = load_config(args.config)
    configs = parse_configs(args.configs)
    config = dataclasses.replace(config, perception=_chosen_perception(config, args.oracle, args.model))
    config, flight = _flight_conditions(config, args)
    command = "riskland trials " + " ".join(sys.argv[2:]) if sys.argv[1:2] == ["trials"] else "riskland trials"
    paths = run_study(args.scenes, configs, args.trials, args.seed, args.truth, config, args.jobs, Path(args.out), command, progress=sys.stderr.isatty(), cluster=args.cluster,
                      flight=flight)
    print((Path(args.out) / "table.md").read_text(), end="")
    for path in paths.values():
        print(f"wrote {path}")
    return 0


def add_trials(sub: argparse._SubParsersAction) -> None:
    from riskland.evaluation import TRUTHS, default_jobs

    trials = sub.add_parser("trials", help="the paper's landing benchmark: SU/SC/DU/DC over scenes, judged by their labels or a metric camera")
    trials.add_argument("scenes", nargs="+", metavar="SCENE", help="scene manifests or folders, builtin[:SEED] (the synthetic block) or builtin-heights[:SEED] (the same block standing up)")
    trials.add_argument("--configs", default="SU,SC,DU,DC", help="configurations to fly (default SU,SC,DU,DC)")
    trials.add_argument("--trials", type=int, default=100, help="random starts per scene, shared by its configurations (default 100)")
    trials.add_argument("--seed", type=int, default=0, help="seed of the starts and the flights (default 0)")
    trials.add_argument(
        "--truth", choices=TRUTHS, default="auto",
        help="the reference: C_M's segmented view (Table 1), the scene's labels (Table 2), or auto (default): the labels where a scene has them, else C_M",
    )
    which = trials.add_mutually_exclusive_group()
    which.add_argument("--oracle", action="store_true", help="segment with the scene's labels (the upper bound)")
    which.add_argument("--model", help="segment with this network file (default: the shipped one)")
    trials.add_argument("--jobs", type=int, default=default_jobs(), help=f"trials flown at once, one process each (default: the cores, {default_jobs()})")
    trials.add_argument(
        "--cluster", metavar="tcp://HOST:PORT", help="fly the trials on this Dask distributed scheduler instead of local processes (pip install 'riskland[cluster]')"
    )
    trials.add_argument("--out", default="riskland-trials", help="output folder (default ./riskland-trials)")
    trials.add_argument("--config", help="TOML configuration (default: built-in defaults)")
    _add_flight_conditions(trials)
    trials.set_defaults(func=_cmd_trials)


def _cmd_scene_heights(args: argparse.Namespace) -> int:
    from pathlib import Path

    from riskland.emulation.heights import write_scene_with_heights

    for manifest in args.scenes:
        print(write_scene_with_heights(Path(manifest), Path(args.out), args.seed))
    return 0


def add_scene_heights(sub: argparse._SubParsersAction) -> None:
    heights = sub.add_parser(
        "scene-heights", help="give labelled scenes heights from their labels (roofs, crowns), written locally beside a manifest that points at the data"
    )
    heights.add_argument("scenes", nargs="+", metavar="SCENE", help="scene manifests with labels (e.g. scenes/stanford/*.toml)")
    heights.add_argument("--out", default="scenes-2.5d", help="where the heights PNGs and the new manifests go (default ./scenes-2.5d, ignored by git)")
    heights.add_argument("--seed", type=int, default=0, help="seed of the roof and crown heights (default 0)")
    heights.set_defaults(func=_cmd_scene_heights)
