"""The `riskland` command."""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
from collections.abc import Sequence

from riskland import __version__
from riskland.config import Config, PerceptionConfig, defaults_toml, load_config
from riskland.control.lander import mermaid_diagram
from riskland.errors import RisklandError
from riskland.perception.tiling import TRAINED_GSD_M


def _cmd_bench(args: argparse.Namespace) -> int:
    from riskland.bench.core import bench_report, format_report

    if args.frames < 200:
        raise RisklandError(f"--frames: at least 200 frames give a stable p95, got {args.frames}")
    config = load_config(args.config)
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


def _chosen_perception(config: Config, oracle: bool, model: str | None) -> PerceptionConfig:
    """The configured perception, with --oracle or --model applied."""
    return dataclasses.replace(
        config.perception,
        **({"segmenter": "oracle"} if oracle else {}),
        **({"model": model, "segmenter": "network"} if model else {}),
    )


def _cmd_demo(args: argparse.Namespace) -> int:
    from pathlib import Path

    from riskland.evaluation.demo import run_demo
    from riskland.emulation.scene import load_scene
    from riskland.emulation.synthetic import generate_scene
    from riskland.geometry import Pose
    from riskland.emulation.segmenters import open_segmenter

    config = load_config(args.config)
    perception = _chosen_perception(config, args.oracle, args.model)
    scene = load_scene(args.scene) if args.scene else generate_scene(args.seed)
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
        seed=args.seed, controlled=not args.baseline, progress=not args.quiet,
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
    print(f"wrote {out.video}, {out.trajectory}, {out.summary}")
    return 0


def _default_model() -> str:
    from riskland.perception import SHIPPED_MODEL

    return str(SHIPPED_MODEL)


def _cmd_segment(args: argparse.Namespace) -> int:
    import cv2
    import numpy as np

    from riskland.records.overlay import tint_risk
    from riskland.perception.classes import Cls

    if args.list_classes:
        for c in Cls:
            print(f"{int(c):>3}  {c.name.lower()}")
        return 0
    if not args.image:
        raise RisklandError("segment: give an IMAGE (or --list-classes)")
    from riskland.perception.segmenter import NetworkSegmenter
    from riskland.perception.tiling import segment_at_scale

    image = cv2.imread(args.image, cv2.IMREAD_COLOR)
    if image is None:
        raise RisklandError(f"{args.image}: cannot read image")
    if args.metres_per_pixel is not None and not args.metres_per_pixel > 0:
        raise RisklandError(f"--metres-per-pixel: must be > 0, got {args.metres_per_pixel}")
    segmenter = NetworkSegmenter(args.model, threads=args.threads)
    ids = segment_at_scale(segmenter, image, args.metres_per_pixel) if args.metres_per_pixel else segmenter.classes(image)
    risk = cv2.LUT(ids, segmenter.lut)
    written = []
    for path, data in ((args.out, ids), (args.risk, risk), (args.overlay, tint_risk(image, risk, 0.45) if args.overlay else None)):
        if path:
            if not cv2.imwrite(path, data):
                raise RisklandError(f"{path}: cannot write image")
            written.append(path)
    counts = np.bincount(ids.ravel(), minlength=len(Cls)) / ids.size
    print("  ".join(f"{Cls(i).name.lower()} {100 * f:.0f}%" for i, f in enumerate(counts) if f >= 0.005))
    if written:
        print("wrote " + ", ".join(written))
    return 0


def _cmd_export(args: argparse.Namespace) -> int:
    from riskland.perception.segmenter import export_onnx, export_torchscript, load_model

    if not (args.torchscript or args.onnx):
        raise RisklandError("export: give --torchscript OUT.ts, --onnx OUT.onnx, or both")
    model, meta = load_model(args.model)
    for out, export in ((args.torchscript, export_torchscript), (args.onnx, export_onnx)):
        if out:
            export(model, meta, out, confidence=args.with_confidence)
            print(f"wrote {out}")
    return 0


def _datasets(flag: str, specs: list[str]) -> list:
    """The labelled images of every `FOLDER:ENCODING:SCALE` given to `--flag`, SCALE being metres
    per pixel for every image or a scale table (.csv) that gives each its own."""
    from pathlib import Path

    from riskland.training.data import load_image_mask_folder

    pairs = []
    for spec in specs:
        try:
            folder, encoding, mpp = spec.rsplit(":", 2)
            scale: float | Path = Path(mpp) if mpp.lower().endswith(".csv") else float(mpp)
        except ValueError:
            raise RisklandError(f"--{flag}: expected FOLDER:ENCODING:METRES_PER_PIXEL or FOLDER:ENCODING:SCALES.csv, got {spec!r}") from None
        pairs += load_image_mask_folder(folder, encoding, scale)
    return pairs


def _cmd_train(args: argparse.Namespace) -> int:
    from riskland.training.data import load_real_pairs
    from riskland.training.train import TrainConfig, train

    real = load_real_pairs(args.real_pairs, exclude=tuple(args.hold_out)) if args.real_pairs else []
    real += _datasets("dataset", args.dataset)
    extra = _datasets("extra", args.extra)
    for flag in ("real_share", "paste_share", "woods", "street_trees", "extra_share"):
        if not 0.0 <= getattr(args, flag) <= 1.0:
            raise RisklandError(f"--{flag.replace('_', '-')}: must be within 0..1, got {getattr(args, flag)}")
    if args.input_hw and any(v <= 0 or v % 32 for v in args.input_hw):
        raise RisklandError(f"--input-hw: both sides must be positive multiples of 32, got {args.input_hw[0]} {args.input_hw[1]}")
    config = TrainConfig(
        steps=args.steps, batch=args.batch, lr=args.lr, seed=args.seed, threads=args.threads, real_share=args.real_share,
        paste_share=args.paste_share, woods=args.woods, street_trees=args.street_trees, init=args.init or "",
        extra_share=args.extra_share if extra else 0.0, encoder=args.encoder, balance=args.balance,
        **({"widths": tuple(args.widths)} if args.widths else {}),
        **({"input_hw": tuple(args.input_hw)} if args.input_hw else {}),
    )
    names = sorted({p.source for p in real + extra})
    trained_on = " + ".join((["synthetic"] if not args.no_synthetic else []) + names)
    losses = train(config, args.out, real, synthetic=not args.no_synthetic, resume=args.resume, trained_on=trained_on, extra=extra)
    print(f"loss {sum(losses[:20]) / min(20, len(losses)):.3f} -> {sum(losses[-20:]) / min(20, len(losses)):.3f}; wrote {args.out}/model.pt")
    return 0


def _unlabelled(specs: list[str]) -> list:
    """The images of every `FOLDER:METRES_PER_PIXEL` given to --images."""
    from riskland.training.data import load_unlabelled

    images = []
    for spec in specs:
        folder, _, mpp = spec.rpartition(":")
        try:
            scale = float(mpp)
        except ValueError:
            raise RisklandError(f"--images: expected FOLDER:METRES_PER_PIXEL, got {spec!r}") from None
        images += load_unlabelled(folder, scale)
    return images


def _cmd_pretrain(args: argparse.Namespace) -> int:
    from riskland.training.pretrain import PretrainConfig, pretrain

    images = _unlabelled(args.images)
    config = PretrainConfig(steps=args.steps, seed=args.seed, threads=args.threads, **({"widths": tuple(args.widths)} if args.widths else {}))
    losses = pretrain(config, args.out, images)
    print(f"{len(images)} images; loss {sum(losses[:20]) / min(20, len(losses)):.3f} -> {sum(losses[-20:]) / min(20, len(losses)):.3f}; wrote {args.out}")
    return 0


def _cmd_pseudo_label(args: argparse.Namespace) -> int:
    from pathlib import Path

    import cv2
    from tqdm import tqdm

    from riskland.training.pseudo_labels import pseudo_label
    from riskland.perception.segmenter import load_model

    if not 0.0 < args.confidence < 1.0:
        raise RisklandError(f"--confidence: must be within 0..1, got {args.confidence}")
    folders = [Path(spec.rpartition(":")[0]).name for spec in args.images]
    if len(set(folders)) < len(folders):
        raise RisklandError(f"--images: folders must have different names, each is written to OUT/NAME ({', '.join(folders)})")
    model, meta = load_model(args.model)
    images = _unlabelled(args.images)
    out = Path(args.out)
    kept, written = [], {}
    for item in tqdm(images, desc="pseudo-labelling", unit="image"):
        label = pseudo_label(model, meta, item.image, item.metres_per_pixel, args.gsd, args.confidence)
        folder, stem = item.name.split("/", 1)  # one dataset per --images folder: each has its scale
        for part, pixels in (("images", item.image), ("masks", label.labels)):
            (out / folder / part).mkdir(parents=True, exist_ok=True)
            cv2.imwrite(str(out / folder / part / f"{stem}.png"), pixels)
        kept.append(label.kept)
        written[folder] = item.metres_per_pixel
    flags = " ".join(f"--extra {out / folder}:riskland:{mpp}" for folder, mpp in written.items())
    print(f"{len(images)} images, {100 * sum(kept) / len(kept):.0f}% of pixels kept; train on them with {flags}")
    return 0


def _cmd_evaluate(args: argparse.Namespace) -> int:
    from pathlib import Path

    from riskland.perception.classes import Cls
    from riskland.perception.segmenter import NetworkSegmenter
    from riskland.training.data import load_real_pairs
    from riskland.training.evaluate import evaluate, safe_classes, synthetic_validation

    if args.teacher:
        from riskland.training.teacher import TeacherSegmenter

        if args.min_confidence:
            raise RisklandError("evaluate: --min-confidence is for riskland models, not --teacher")
        segmenter = TeacherSegmenter(args.model, args.risk_table, threads=args.threads)
    else:
        segmenter = NetworkSegmenter(args.model, args.risk_table, args.threads, min_confidence=args.min_confidence, unsure_level=args.unsure_level)
    trained_on = set(segmenter.meta.trained_on.split(" + "))
    sets: dict[str, list] = {}
    for pair in (load_real_pairs(args.real_pairs) if args.real_pairs else []) + _datasets("dataset", args.dataset):
        sets.setdefault(pair.source, []).append(pair)
    if args.synthetic:
        sets["synthetic"] = synthetic_validation(args.synthetic)
    if not sets:
        raise RisklandError("evaluate: give --real-pairs DIR, --dataset FOLDER:ENCODING:MPP and/or --synthetic N")
    report = {}
    print(f"{'data':<32}{'high-risk IoU':>14}{'vehicle recall':>16}{'agent recall':>14}{'safe→high':>11}{'grass→high':>12}{'mIoU':>7}")
    for name, pairs in sets.items():
        scores = evaluate(segmenter, pairs, segmenter.lut)
        report[name] = dataclasses.asdict(scores)
        seen = "unseen scenes" if name == "synthetic" else "trained on" if name in trained_on else "held out"
        recall, agents, grass = ("-" if v is None else f"{v:.2f}" for v in (scores.vehicle_recall, scores.agent_recall, scores.grass_flagged_high))
        print(f"{name + ' (' + seen + ')':<32}{scores.high_risk_iou:>14.2f}{recall:>16}{agents:>14}{scores.safe_flagged_high:>11.2f}{grass:>12}{scores.miou:>7.2f}")
        if scores.safe_flagged_as:  # where the false alarms fall, and what they are taken for
            safe = [c.name.lower() for c, is_safe in zip(Cls, safe_classes(segmenter.lut)) if is_safe and c.name.lower() in scores.class_flagged_high]
            by_class = ", ".join(f"{c} {scores.class_flagged_high[c]:.2f}" for c in safe)
            called = ", ".join(f"{c} {100 * v:.0f}%" for c, v in sorted(scores.safe_flagged_as.items(), key=lambda kv: -kv[1]) if v >= 0.05)
            print(f"{'':<4}safe ground flagged high: {by_class}; taken for {called}")
    if args.json:
        Path(args.json).write_text(json.dumps(report, indent=1))
        print(f"wrote {args.json}")
    return 0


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


def _cmd_trials(args: argparse.Namespace) -> int:
    from pathlib import Path

    from riskland.evaluation.trials import parse_configs, run_study

    config = load_config(args.config)
    configs = parse_configs(args.configs)
    config = dataclasses.replace(config, perception=_chosen_perception(config, args.oracle, args.model))
    command = "riskland trials " + " ".join(sys.argv[2:]) if sys.argv[1:2] == ["trials"] else "riskland trials"
    paths = run_study(args.scenes, configs, args.trials, args.seed, args.truth, config, args.jobs, Path(args.out), command, progress=sys.stderr.isatty(), cluster=args.cluster)
    print((Path(args.out) / "table.md").read_text(), end="")
    for path in paths.values():
        print(f"wrote {path}")
    return 0


def _cmd_replay(args: argparse.Namespace) -> int:
    from riskland.records.replay import replay

    for path in replay(args.log, args.out, progress=sys.stderr.isatty()):
        print(f"wrote {path}")
    return 0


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
    bench.add_argument("--model", default=_default_model(), help="segmentation model to time (default: models/riskland-unet.onnx)")
    bench.add_argument("--config", help="TOML configuration (default: built-in defaults)")
    bench.add_argument("--e2e", action="store_true",
                       help="instead: fly riskland serve against the MAVLink test vehicle, for frame→setpoint latency, setpoint intervals and STANDBY CPU")
    bench.add_argument("--autopilot", choices=("px4", "ardupilot"), default="px4", help="--e2e: the test vehicle's dialect (default px4)")
    bench.add_argument("--standby-s", type=float, default=20.0, help="--e2e: seconds of STANDBY to measure the CPU over, per setting (default 20)")
    bench.set_defaults(func=_cmd_bench)

    demo = sub.add_parser("demo", help="fly one emulated emergency landing and write a video, a plot and a summary")
    demo.add_argument("--scene", help="scene manifest (TOML) or folder; default: the built-in synthetic scene")
    demo.add_argument("--seed", type=int, default=0, help="seed of the synthetic scene and the flight (default 0)")
    demo.add_argument("--out", default="riskland-demo", help="output folder (default ./riskland-demo)")
    demo.add_argument("--start", type=float, nargs=3, default=(0.0, 0.0, 40.0), metavar=("X", "Y", "ALT"),
                      help="start north and east of the scene centre, and altitude, in metres (default 0 0 40)")
    demo.add_argument("--static", action="store_true", help="freeze the scene at t = 0")
    demo.add_argument("--baseline", action="store_true", help="fly the uncontrolled baseline (random spot) instead")
    demo.add_argument("--model", help="segment with this network file (default: the shipped models/riskland-unet.onnx)")
    demo.add_argument("--oracle", action="store_true", help="read the scene's labels instead of segmenting (the upper bound)")
    demo.add_argument("--config", help="TOML configuration (default: built-in defaults)")
    demo.add_argument("--quiet", action="store_true", help="no progress bar")
    demo.set_defaults(func=_cmd_demo)

    segment = sub.add_parser("segment", help="segment an aerial image into classes and risk")
    segment.add_argument("image", nargs="?", help="the image (BGR as any OpenCV-readable file)")
    segment.add_argument("--model", default=_default_model(), help="model file (default: models/riskland-unet.onnx)")
    segment.add_argument("--metres-per-pixel", type=float, help="the image's ground scale: segment it in tiles at the model's scale")
    segment.add_argument("--out", metavar="MASK.png", help="write the class ids (see --list-classes)")
    segment.add_argument("--risk", metavar="RISK.png", help="write the risk levels 0..4")
    segment.add_argument("--overlay", metavar="OVERLAY.png", help="write the image with the risk tinted over it")
    segment.add_argument("--list-classes", action="store_true", help="list the class ids and stop")
    segment.add_argument("--threads", type=int, default=2)
    segment.set_defaults(func=_cmd_segment)

    export = sub.add_parser("export", help="export a model to TorchScript and/or ONNX")
    export.add_argument("model", help="a model file written by riskland train")
    export.add_argument("--torchscript", metavar="OUT.ts", help="write the traced, frozen TorchScript classifier here")
    export.add_argument("--onnx", metavar="OUT.onnx", help="write the ONNX classifier here (run by onnxruntime, the fastest)")
    export.add_argument("--with-confidence", action="store_true", help="also output the winning class's probability, for perception.min_confidence (costs about 2 ms a frame)")
    export.set_defaults(func=_cmd_export)

    train = sub.add_parser("train", help="train the segmentation network")
    train.add_argument("--out", required=True, help="folder for checkpoint.pt and model.pt")
    train.add_argument("--steps", type=int, default=3000)
    train.add_argument("--batch", type=int, default=12)
    train.add_argument("--lr", type=float, default=3e-3)
    train.add_argument("--seed", type=int, default=0)
    train.add_argument("--threads", type=int, default=2)
    train.add_argument("--real-pairs", help="the real_pairs folder of ../shared/data (Potsdam, Vaihingen, LoveDA)")
    train.add_argument("--hold-out", action="append", default=[], metavar="NAME", help="leave a real pair out (e.g. vaihingen); repeatable")
    train.add_argument("--dataset", action="append", default=[], metavar="FOLDER:ENCODING:MPP|SCALES.csv", help="images/ + masks/ dataset, at one scale or each image at its own (a stem,metres_per_pixel table); repeatable")
    train.add_argument("--no-synthetic", action="store_true", help="do not train on the synthetic generator")
    train.add_argument("--widths", type=int, nargs="+", help="channels per U-Net level (default: five levels, 16 32 64 128 128)")
    train.add_argument("--input-hw", type=int, nargs=2, metavar=("H", "W"), help="the network's input size, divisible by 32 (default 192 320)")
    train.add_argument(
        "--encoder", choices=("scratch", "efficientnet-lite0"), default="scratch",
        help="scratch: the U-Net from random weights; efficientnet-lite0: ImageNet EfficientNet-Lite0 cut at stride 16 (needs the train extra)",
    )
    train.add_argument("--real-share", type=float, default=0.5, help="share of samples from real images (default 0.5)")
    train.add_argument(
        "--balance", choices=("source", "image"), default="source",
        help="how real images are drawn: each source (potsdam, semantic_drone, ...) as often as any other (default), "
        "or each image alike, as runs before this option did",
    )
    train.add_argument("--paste-share", type=float, default=0.5, help="share of samples given real vehicles cut from the real pairs (default 0.5; 0 for none)")
    train.add_argument("--woods", type=float, default=0.3, help="share of the synthetic scenes' lawn lots grown over with trees (default 0.3)")
    train.add_argument("--street-trees", type=float, default=0.5, help="chance of a street tree at each sidewalk slot of the synthetic scenes (default 0.5)")
    train.add_argument("--extra", action="append", default=[], metavar="FOLDER:ENCODING:MPP|SCALES.csv", help="like --dataset, but drawn for --extra-share of the real samples, whatever its size (pseudo-labels)")
    train.add_argument("--extra-share", type=float, default=0.3, help="share of the real samples drawn from --extra (default 0.3)")
    train.add_argument("--init", metavar="PRETRAINED.pt", help="start from weights written by riskland pretrain")
    train.add_argument("--resume", action="store_true", help="go on from OUT/checkpoint.pt")
    train.set_defaults(func=_cmd_train)

    pretrain = sub.add_parser("pretrain", help="self-supervised pretraining on unlabelled frames (masked-patch inpainting)")
    pretrain.add_argument("--out", required=True, metavar="PRETRAINED.pt", help="where to write the weights, for riskland train --init")
    pretrain.add_argument("--images", action="append", required=True, metavar="FOLDER:MPP", help="a folder of unlabelled images and their metres per pixel; repeatable")
    pretrain.add_argument("--steps", type=int, default=1500)
    pretrain.add_argument("--seed", type=int, default=0)
    pretrain.add_argument("--threads", type=int, default=2)
    pretrain.add_argument("--widths", type=int, nargs="+", help="channels per U-Net level, as riskland train will use")
    pretrain.set_defaults(func=_cmd_pretrain)

    pseudo = sub.add_parser("pseudo-label", help="write a model's confident classes of unlabelled frames as training masks")
    pseudo.add_argument("model", help="a model file written by riskland train (model.pt)")
    pseudo.add_argument("--images", action="append", required=True, metavar="FOLDER:MPP", help="a folder of unlabelled images and their metres per pixel; repeatable")
    pseudo.add_argument("--out", required=True, help="folder for FOLDER/images/ and FOLDER/masks/ (riskland ids, 254 where unsure)")
    pseudo.add_argument("--confidence", type=float, default=0.9, help="keep pixels whose class probability reaches this (default 0.9)")
    pseudo.add_argument("--gsd", type=float, default=TRAINED_GSD_M, help=f"metres per network pixel to read the frames at (default {TRAINED_GSD_M}); masks keep the frames' pixels")
    pseudo.set_defaults(func=_cmd_pseudo_label)

    evaluate = sub.add_parser("evaluate", help="score a model on labelled real pairs and unseen synthetic views")
    evaluate.add_argument("model", nargs="?", default=_default_model(), help="model file (default: models/riskland-unet.onnx)")
    evaluate.add_argument("--real-pairs", help="the real_pairs folder of ../shared/data (Potsdam, Vaihingen, LoveDA)")
    evaluate.add_argument("--dataset", action="append", default=[], metavar="FOLDER:ENCODING:MPP|SCALES.csv", help="also score a labelled dataset (as riskland train --dataset reads it); repeatable")
    evaluate.add_argument("--synthetic", type=int, default=40, help="synthetic views of unseen scenes to score (default 40; 0 for none)")
    evaluate.add_argument("--risk-table", help="class→risk TOML (default: the built-in table)")
    evaluate.add_argument("--min-confidence", type=float, default=0.0, metavar="P", help="confidence-aware risk: raise the risk where the top class probability is below P (default 0: off)")
    evaluate.add_argument("--unsure-level", type=int, default=3, metavar="L", help="the risk level given at least to unsure pixels (default 3)")
    evaluate.add_argument("--teacher", action="store_true", help="MODEL is an ESPNetv2 Cityscapes state_dict (../shared/pretrained/espnetv2), scored through its Cityscapes→riskland mapping")
    evaluate.add_argument("--json", metavar="OUT.json", help="also write every score here")
    evaluate.add_argument("--threads", type=int, default=2)
    evaluate.set_defaults(func=_cmd_evaluate)

    serve = sub.add_parser("serve", help="the companion service: take over on a failsafe and land, over MAVLink")
    serve.add_argument("--config", help="TOML configuration: [link], [camera], [triggers], [log] and the method's sections (default: built-in defaults)")
    serve.add_argument("--verbose", action="store_true", help="debug-level log lines")
    serve.set_defaults(func=_cmd_serve)

    from riskland.evaluation import TRUTHS, default_jobs

    trials = sub.add_parser("trials", help="the paper's landing benchmark: SU/SC/DU/DC over scenes, judged by a metric camera")
    trials.add_argument("scenes", nargs="+", metavar="SCENE", help="scene manifests or folders, or builtin[:SEED] (the synthetic block)")
    trials.add_argument("--configs", default="SU,SC,DU,DC", help="configurations to fly (default SU,SC,DU,DC)")
    trials.add_argument("--trials", type=int, default=100, help="random starts per scene, shared by its configurations (default 100)")
    trials.add_argument("--seed", type=int, default=0, help="seed of the starts and the flights (default 0)")
    trials.add_argument("--truth", choices=TRUTHS, default="metric-camera", help="the reference: C_M's segmented view (Table 1) or the scene's labels (Table 2)")
    which = trials.add_mutually_exclusive_group()
    which.add_argument("--oracle", action="store_true", help="segment with the scene's labels (the upper bound)")
    which.add_argument("--model", help="segment with this network file (default: the shipped one)")
    trials.add_argument("--jobs", type=int, default=default_jobs(), help=f"trials flown at once, one process each (default: the cores, {default_jobs()})")
    trials.add_argument(
        "--cluster", metavar="tcp://HOST:PORT", help="fly the trials on this Dask distributed scheduler instead of local processes (pip install 'riskland[cluster]')"
    )
    trials.add_argument("--out", default="riskland-trials", help="output folder (default ./riskland-trials)")
    trials.add_argument("--config", help="TOML configuration (default: built-in defaults)")
    trials.set_defaults(func=_cmd_trials)

    rep = sub.add_parser("replay", help="draw each emergency of a flight log as an annotated video, as the live run saw it")
    rep.add_argument("log", help="a flight-<UTC time>.jsonl of riskland serve")
    rep.add_argument("--out", default="riskland-replay", help="output folder (default ./riskland-replay)")
    rep.set_defaults(func=_cmd_replay)

    install = sub.add_parser("install-service", help="create the riskland user, /etc/riskland, the state and log folders and the systemd unit")
    install.add_argument("--prefix", default="/", help="install under this root instead of / (for an image, or to look first)")
    install.add_argument("--dry-run", action="store_true", help="print what would be done, and do nothing")
    install.set_defaults(func=_cmd_install_service)

    sim = sub.add_parser("sim-vehicle", help="a MAVLink test vehicle (PX4 or ArduPilot dialect) to try riskland serve without SITL")
    sim.add_argument("--autopilot", choices=("px4", "ardupilot"), default="px4", help="which autopilot it speaks as (default px4)")
    sim.add_argument("--out", default="udpout://127.0.0.1:14540", help="the companion's link (default udpout://127.0.0.1:14540, where riskland serve listens)")
    sim.add_argument("--gcs", help="a ground station's link, routed to the companion like a real autopilot's (e.g. udpout://127.0.0.1:14550)")
    sim.add_argument("--start", type=float, nargs=3, default=(0.0, 0.0, 40.0), metavar=("X", "Y", "ALT"), help="hover X m north, Y m east, ALT m up to begin with (default 0 0 40)")
    sim.add_argument("--at", action="append", default=[], metavar="T:KIND[=VALUE]", help="an event at T s: battery, critical, mode=NAME, drop=SECONDS; repeatable")
    sim.add_argument("--duration", type=float, help="stop after this many seconds (default: run until interrupted)")
    sim.set_defaults(func=_cmd_sim_vehicle)

    trigger = sub.add_parser("trigger", help="send riskland its trigger (or --cancel) as a ground station would, and print its answer")
    trigger.add_argument("--url", default="udpin://127.0.0.1:14550", help="the ground station's link (default udpin://127.0.0.1:14550; ArduPilot SITL: tcp://127.0.0.1:5763)")
    trigger.add_argument("--cancel", action="store_true", help="send the cancel command (31011) instead")
    trigger.add_argument("--command", type=int, help="another command id (as configured in [triggers])")
    trigger.add_argument("--target", default="1/191", help="the companion's SYSTEM/COMPONENT (default 1/191)")
    trigger.add_argument("--system", type=int, default=255, help="the system id to send as (default 255, the usual ground station)")
    trigger.add_argument("--timeout", type=float, default=5.0, help="seconds to wait for a HEARTBEAT, then for the answer (default 5)")
    trigger.set_defaults(func=_cmd_trigger)

    config = sub.add_parser("config", help="print the documented default configuration, or check a file")
    config.add_argument("--check", metavar="FILE", help="validate FILE and report the first key at fault")
    config.add_argument("--markdown", action="store_true", help="print every key as a Markdown table (the README's Configuration table)")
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
