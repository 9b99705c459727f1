"""`riskland trials`: the paper's benchmark. Seeded random starts over each scene, flown in four
configurations, each landing judged by the metric camera (`evaluation/metrics.py`):
- SU: static scene, uncontrolled (the baseline: a uniformly random spot in view);
- SC: static scene, controlled (the method);
- DU and DC: the same over the dynamic scene (agents moving, a video playing).

Starts are drawn as VIVA-SAFELAND draws them: altitude uniform in 20–60 m, capped by what the
scene can show, and position uniform with the whole view (at any heading) inside the scene.
Each trial's start and flight seed come from `--seed` and the names of its scene and
configuration, so the same `--seed` gives the same numbers whichever executor runs them: local
processes (`--jobs`) or a Dask cluster (`--cluster`).

The reference (`--truth`) is `metric-camera`, C_M's risk from the same segmenter (Table 1), or
`labels`, the scene's labels with the agents where they are at the time (Table 2). The default,
`auto`, takes each scene's labels where it has them and C_M elsewhere.
"""

from __future__ import annotations

import math
import multiprocessing
import threading
import zlib
from collections.abc import Iterator
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, replace
from pathlib import Path

import cv2
import numpy as np

from riskland.config import Config
from riskland.control.lander import Event, State
from riskland.emulation.loop import FlightConfig, FlightStep, fly_landing
from riskland.emulation.scene import Scene, load_scene
from riskland.emulation.scene_camera import SceneCamera
from riskland.emulation.synthetic import SyntheticSpec, generate_scene
from riskland.errors import RisklandError
from riskland.evaluation import TRUTHS, truth_for
from riskland.evaluation.examples import ExampleLanding, example_landing
from riskland.evaluation.metrics import METRIC_ALTITUDE_M, TouchdownMetrics, high_risk, high_risk_iou, metric_pose, touchdown_metrics, view_in_metric_camera
from riskland.geometry import CameraModel, Pose
from riskland.perception.classes import NO_GROUND, Cls, class_name, load_risk_table, risk_lut
from riskland.emulation.segmenters import open_segmenter

CONFIGS = {"SU": (False, False), "SC": (False, True), "DU": (True, False), "DC": (True, True)}
"""name: (dynamic, controlled)"""
ALTITUDE_M = (20.0, 60.0)
AGENT_CLASSES = (int(Cls.PERSON), int(Cls.VEHICLE), int(Cls.BIKE))
IOU_EVERY = 3
"""IoU is sampled on every third frame of the descent below 30 m: C_M's view costs a render and
a segmentation of its own."""


@dataclass(frozen=True)
class Trial:
    scene: str  # as given on the command line: a manifest, a folder, or builtin[:SEED]
    config: str  # SU, SC, DU, DC
    index: int
    flight_seed: int
    start: tuple[float, float, float, float]  # north, east, altitude, yaw


def open_trial_scene(name: str) -> Scene:
    """`builtin` or `builtin:SEED` (the synthetic block), `builtin-heights[:SEED]` (the same block
    standing up: 2.5D), or a scene manifest or folder."""
    kind, _, seed = name.partition(":")
    if kind in ("builtin", "builtin-heights"):
        seed = seed or "0"
        if not seed.isdigit():
            raise RisklandError(f"scene {name!r}: {kind}:SEED needs a whole number, got {seed!r}")
        return generate_scene(int(seed), SyntheticSpec(heights=kind == "builtin-heights"))
    return load_scene(Path(name))


def parse_configs(text: str) -> list[str]:
    names = [c.strip().upper() for c in text.split(",") if c.strip()]
    bad = [c for c in names if c not in CONFIGS]
    if bad or not names:
        raise RisklandError(f"--configs: {', '.join(bad) or 'nothing'} is not a configuration; choose from {','.join(CONFIGS)}")
    return list(dict.fromkeys(names))


def _reach_per_m(camera: CameraModel) -> float:
    """The view's half-diagonal on the ground per metre of altitude: what a view at any heading
    needs around its centre."""
    return math.tan(math.radians(camera.hfov_deg) / 2) * math.hypot(1.0, camera.height_px / camera.width_px)


def altitude_range(scene: Scene, camera: CameraModel) -> tuple[float, float]:
    """20–60 m, capped so a view at any heading fits the scene."""
    half = min(scene.extent_m) / 2
    top = min(ALTITUDE_M[1], 0.95 * half / _reach_per_m(camera))
    if top < ALTITUDE_M[0]:
        raise RisklandError(f"scene {scene.name!r} is {min(scene.extent_m):.0f} m across: too small to show a view from {ALTITUDE_M[0]:g} m")
    return ALTITUDE_M[0], top


def draw_starts(scene: Scene, camera: CameraModel, count: int, rng: np.random.Generator) -> list[tuple[float, float, float, float]]:
    low, high = altitude_range(scene, camera)
    reach = _reach_per_m(camera)
    half_ns, half_ew = (e / 2 for e in scene.extent_m)
    starts = []
    for _ in range(count):
        altitude = rng.uniform(low, high)
        r = altitude * reach
        starts.append((rng.uniform(-half_ns + r, half_ns - r), rng.uniform(-half_ew + r, half_ew - r), altitude, rng.uniform(-math.pi, math.pi)))
    return starts


def _stable_key(name: str) -> int:
    """A number for a name that is the same in every run (Python's hash() of a str is not)."""
    return zlib.crc32(name.encode())


def plan(scenes: dict[str, Scene], configs: list[str], trials: int, seed: int, camera: CameraModel) -> list[Trial]:
    """Every trial of the study, in order, over `scenes` (each opened scene by the name it was
    given as). A scene's configurations share its starts, as the paper compares them. The draws
    are keyed by the scene's and the configuration's names, not their places on the command
    line, so one scene or configuration flown alone gets the trials it had in a bigger study,
    and a user can check a change against one row of a table."""
    out = []
    for name, scene in scenes.items():
        key = _stable_key(scene.name)
        starts = draw_starts(scene, camera, trials, np.random.default_rng([seed, key]))
        for config in configs:
            for i, start in enumerate(starts):
                out.append(Trial(name, config, i, int(np.random.default_rng([seed, key, _stable_key(config), i]).integers(2**31)), start))
    return out


class _Judge:
    """One process's scenes, segmenter and reference; each trial's row."""

    def __init__(self, config: Config, truth: str, flight: FlightConfig = FlightConfig()) -> None:
        self.config, self.truth, self.flight = config, truth, flight
        self.camera = CameraModel.from_config(config.camera)
        self.segmenter = open_segmenter(config.perception)
        self.lut = risk_lut(load_risk_table(config.perception.risk_table or None))
        self._scenes: dict[tuple[str, bool], Scene] = {}

    def scene(self, name: str, dynamic: bool) -> Scene:
        key = (name, dynamic)
        if key not in self._scenes:
            scene = open_trial_scene(name)
            self._scenes[key] = scene if dynamic else scene.static()
        return self._scenes[key]

    def reference(self, camera: SceneCamera, pose: Pose, t: float) -> tuple[np.ndarray, np.ndarray | None]:
        """C_M's high-risk mask above `pose` at time t, and the labels it was drawn from (None
        where the network judges). With the labels as the truth but a scene that has only agent
        tracks, the agents' boxes (and ground outside the scene) are the labelled hazards."""
        view = camera.render(metric_pose(pose), t)
        truth = truth_for(self.truth, camera.scene.labels is not None)
        if truth == "labels" and camera.scene.labels is None:
            return np.isin(view.labels, AGENT_CLASSES) | (view.labels == NO_GROUND), view.labels
        if truth == "labels":
            return high_risk(cv2.LUT(view.labels, self.lut), self.config.risk.high_level), view.labels
        return high_risk(self.segmenter.risk(view), self.config.risk.high_level), None

    def touchdown(self, camera: SceneCamera, touchdown_ne: tuple[float, float], yaw: float, t: float) -> TouchdownMetrics:
        """The paper's touchdown metrics at a point, by this judge's reference."""
        reference, labels = self.reference(camera, Pose.at(*touchdown_ne, 0.1, yaw), t)
        return touchdown_metrics(reference, self.camera.gsd_m(METRIC_ALTITUDE_M), classes=labels)

    def example(self, trial: Trial) -> ExampleLanding:
        """The trial flown again, as the report's example of its configuration."""
        dynamic, controlled = CONFIGS[trial.config]
        scene = self.scene(trial.scene, dynamic)
        return example_landing(scene, Pose.at(*trial.start), self.config, self.segmenter, name=trial.config, trial=trial.index, controlled=controlled, seed=trial.flight_seed,
                               flight=self.flight)

    def run(self, trial: Trial) -> dict[str, object]:
        dynamic, controlled = CONFIGS[trial.config]
        scene = self.scene(trial.scene, dynamic)
        camera = SceneCamera(scene, self.camera)
        high = self.config.risk.high_level
        ious: list[float] = []
        frames = 0

        def observe(step: FlightStep) -> None:
            nonlocal frames
            if step.risk is None or step.pose.altitude_m >= METRIC_ALTITUDE_M or step.decision.state is not State.DESCEND:
                return
            frames += 1
            if frames % IOU_EVERY:
                return
            seen, covered = view_in_metric_camera(high_risk(step.risk, high), self.camera, step.pose, metric_pose(step.pose))
            iou = high_risk_iou(seen, self.reference(camera, step.pose, step.t)[0], covered)
            if iou is not None:
                ious.append(iou)

        north, east, altitude, yaw = trial.start
        start = Pose.at(north, east, altitude, yaw)
        result = fly_landing(scene, start, self.config, self.segmenter, controlled=controlled, flight=self.flight, seed=trial.flight_seed, observer=observe)
        row: dict[str, object] = {
            "scene": scene.name, "config": trial.config, "trial": trial.index, "flight_seed": trial.flight_seed,
            "start_north_m": round(north, 2), "start_east_m": round(east, 2), "start_altitude_m": round(altitude, 2),
            "landed": result.landed, "final_state": result.final_state,
        }  # fmt: skip
        touchdown = None
        if result.landed and result.touchdown_ne is not None:
            touchdown = self.touchdown(camera, result.touchdown_ne, yaw, result.time_s or 0.0)
        row.update(
            touchdown_north_m=round(result.touchdown_ne[0], 2) if result.touchdown_ne else None,
            touchdown_east_m=round(result.touchdown_ne[1], 2) if result.touchdown_ne else None,
            success=bool(touchdown and touchdown.success),  # not landing is no success
            risk_pct=round(touchdown.risk_pct, 2) if touchdown else None,
            proximity_m=round(touchdown.proximity_m, 2) if touchdown else None,
            proximity_capped=touchdown.proximity_capped if touchdown else None,
            w1=touchdown.w1 if touchdown else None,
            w2=touchdown.w2 if touchdown else None,
            nearest_hazard=class_name(touchdown.nearest_class) if touchdown and touchdown.nearest_class is not None else None,
            iou=round(float(np.mean(ious)), 3) if ious else None,
            time_s=round(result.time_s, 2) if result.time_s is not None else None,
            # Where the time went: the search for a consistent spot, the descent, the last metres.
            **{f"{state.value.lower()}_s": round(sum(d.state is state for d in result.decisions) / FlightConfig().rate_hz, 2) for state in (State.SEARCH, State.DESCEND, State.TOUCHDOWN)},
            search_timeouts=sum(d.event is Event.SEARCH_TIMEOUT for d in result.decisions),
            no_safe_spot=sum(d.event is Event.NO_SAFE_SPOT for d in result.decisions),  # the wait ended early
            position_error_m=round(result.position_error_m, 3) if result.position_error_m is not None else None,
            without_gps_s=round(result.without_gps_s, 2) if result.without_gps_s is not None else None,
            wall_s=round(result.wall_s, 2),
        )
        return row


_JUDGE: _Judge | None = None


def _start_worker(config: Config, truth: str, flight: FlightConfig) -> None:
    global _JUDGE
    cv2.setNumThreads(1)  # one trial per core: no oversubscription
    _JUDGE = _Judge(config, truth, flight)


def _run_in_worker(trial: Trial) -> dict[str, object]:
    assert _JUDGE is not None
    return _JUDGE.run(trial)


_THREAD_JUDGES = threading.local()


def _run_on_dask_worker(trial: Trial, config: Config, truth: str, flight: FlightConfig = FlightConfig()) -> dict[str, object]:
    """A Dask task: a worker runs tasks in threads, so each thread keeps a judge of its own."""
    judge = getattr(_THREAD_JUDGES, "judge", None)
    if judge is None or (judge.config, judge.truth, judge.flight) != (config, truth, flight):
        cv2.setNumThreads(1)
        judge = _THREAD_JUDGES.judge = _Judge(config, truth, flight)
    return judge.run(trial)


def connect_cluster(address: str):  # -> distributed.Client
    """A client of the Dask scheduler at tcp://HOST:PORT, or a clear error."""
    if not address.startswith(("tcp://", "tls://")):
        raise RisklandError(f"--cluster: a scheduler address like tcp://HOST:PORT, got {address!r}")
    try:
        from distributed import Client
    except ImportError:
        raise RisklandError("--cluster needs Dask's distributed scheduler: pip install 'riskland[cluster]'") from None
    try:
        return Client(address, timeout="10s")
    except (OSError, TimeoutError) as err:
        raise RisklandError(f"--cluster: no Dask scheduler answers at {address} ({err})") from None


def run_trials(trials: list[Trial], config: Config, truth: str, jobs: int, cluster=None, flight: FlightConfig = FlightConfig()) -> Iterator[dict[str, object]]:  # noqa: ANN001
    """The rows, in the order of `trials`: from the Dask `cluster` (a connected client) if
    given, else from `jobs` processes (1: this one)."""
    single = replace(config, perception=replace(config.perception, threads=1))
    if cluster is not None:
        futures = cluster.map(_run_on_dask_worker, trials, config=single, truth=truth, flight=flight, pure=False)
        for future in futures:
            yield future.result()
        return
    if jobs <= 1:
        judge = _Judge(config, truth, flight)
        yield from map(judge.run, trials)
        return
    # Spawned, not forked: a fork inherits OpenCV's and onnxruntime's thread pools mid-use, and
    # the children hang on their locks.
    context = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=jobs, mp_context=context, initializer=_start_worker, initargs=(single, truth, flight)) as pool:
        yield from pool.map(_run_in_worker, trials)


def run_study(
    scenes: list[str],
    configs: list[str],
    trials: int,
    seed: int,
    truth: str,
    config: Config,
    jobs: int,
    out_dir: Path,
    command: str,
    progress: bool = True,
    cluster: str | None = None,
    flight: FlightConfig = FlightConfig(),
) -> dict[str, Path]:
    """Check everything, fly every trial (in `jobs` local processes, or on the Dask scheduler at
    `cluster`), and write the four outputs; their paths."""
    from tqdm import tqdm

    from riskland.evaluation.report import summarize, write_csv, write_report

    if trials < 1:
        raise RisklandError(f"--trials: at least 1, got {trials}")
    if jobs < 1:
        raise RisklandError(f"--jobs: at least 1, got {jobs}")
    if truth not in TRUTHS:
        raise RisklandError(f"--truth: one of {', '.join(TRUTHS)}, got {truth!r}")
    # Absolute paths, so that a worker elsewhere (a Dask cluster sharing the files) finds them.
    scenes = [name if name == "builtin" or name.startswith("builtin:") else str(Path(name).resolve()) for name in scenes]
    given, judged_by = {}, {}
    for name in scenes:  # every scene opens, with what the truth needs, before any trial flies
        scene = open_trial_scene(name)
        if scene.labels is None and config.perception.segmenter == "oracle":
            raise RisklandError(f"scene {name!r} has no labels for --oracle to read: use the network")
        if scene.labels is None and truth == "labels" and not len(scene.agents):
            raise RisklandError(f"scene {name!r} has neither labels nor agent tracks: --truth labels has nothing to judge by (use --truth metric-camera)")
        given[name] = scene
        judged = truth_for(truth, scene.labels is not None)
        judged_by[scene.name] = judged if judged != "labels" or scene.labels is not None else "labels: the agents' boxes (no per-pixel labels)"
    camera = CameraModel.from_config(config.camera)
    study = plan(given, configs, trials, seed, camera)
    rows: list[dict[str, object]] = []
    wins: dict[str, list[int]] = {c: [0, 0] for c in configs}
    client = connect_cluster(cluster) if cluster else None
    try:
        with tqdm(total=len(study), desc="trials", unit="landing", disable=not progress) as bar:
            for row in run_trials(study, config, truth, jobs, client, flight):
                rows.append(row)
                tally = wins[str(row["config"])]
                tally[0] += bool(row["success"])
                tally[1] += 1
                bar.set_postfix_str("  ".join(f"{c} {100 * w / n:.0f}%" for c, (w, n) in wins.items() if n))
                bar.update()
    finally:
        if client is not None:
            client.close()
    out_dir.mkdir(parents=True, exist_ok=True)
    write_csv(rows, out_dir / "results.csv")  # the trials are on disk before anything more can fail
    # The report's examples: each configuration's first trial over the first scene, flown again.
    judge = _Judge(config, truth, flight)
    firsts = [trial for trial in study if trial.scene == scenes[0] and trial.index == 0]
    examples = [judge.example(trial) for trial in tqdm(firsts, desc="example landings", unit="landing", disable=not progress, leave=False)]
    return write_report(rows, summarize(rows), judged_by, {s.name: s for s in given.values()}, out_dir, command, examples)
