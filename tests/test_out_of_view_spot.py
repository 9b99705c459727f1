"""The chosen spot survives leaving the view: a body-fixed camera tilts away from the spot the
vehicle flies to, and the choice must not flip to whatever the view still shows."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from riskland.config import Config, SelectionConfig
from riskland.geometry import CameraModel, Pose
from riskland.risk.pipeline import RiskPipeline

CAMERA = CameraModel()
PAVED = np.full((CAMERA.height_px, CAMERA.width_px), 2, np.uint8)
LAWN_AT_THE_EDGE = PAVED.copy()
LAWN_AT_THE_EDGE[140:220, 540:640] = 0  # a lawn about 4 × 5 m at the right edge of the first view
LEVEL = Pose.at(0.0, 0.0, 20.0)


def _tilted_away(lawn_ne: np.ndarray) -> Pose:
    """The vehicle in the same place, banked so that the lawn is out of its camera's view."""
    for roll in (math.radians(25), -math.radians(25)):
        pose = Pose(0.0, 0.0, -20.0, roll, 0.0, 0.0)
        u, v = CAMERA.ground_to_image(pose, lawn_ne)
        if not (0 <= u < CAMERA.width_px and 0 <= v < CAMERA.height_px):
            return pose
    raise AssertionError("no bank puts the lawn out of view")


def _pipeline(keep: bool, keep_while_safe: bool = True) -> tuple[RiskPipeline, np.ndarray, float]:
    pipeline = RiskPipeline(Config(selection=replace(SelectionConfig(), keep_out_of_view=keep, keep_while_safe=keep_while_safe)), CAMERA)
    pipeline.reset((0.0, 0.0))
    first = pipeline.step(LAWN_AT_THE_EDGE, LEVEL, 0.0)
    assert first.spot is not None and first.spot.risk < 1.0  # the lawn, though far, beats the paving below
    return pipeline, np.array([first.spot.north_m, first.spot.east_m]), first.spot.risk


@pytest.mark.parametrize("keep", [True, False])
def test_the_spot_out_of_view_stays_the_choice_only_when_kept(keep: bool) -> None:
    pipeline, lawn, lawn_risk = _pipeline(keep)
    banked = _tilted_away(lawn)
    second = pipeline.step(PAVED, banked, 1 / 15)
    assert second.spot is not None
    off_by = float(np.hypot(second.spot.north_m - lawn[0], second.spot.east_m - lawn[1]))
    if keep:
        assert off_by < 0.01 and second.spot.risk == lawn_risk  # still the lawn, at the risk it was seen at
        assert not second.safe or second.consistency == 0  # and, far off, nothing to descend on
    else:
        assert off_by > 3.0 and second.spot.risk > 1.5  # the paper's choice: paving in view


@pytest.mark.parametrize("keep_while_safe", [True, False])
def test_a_much_better_spot_in_view_takes_over_only_from_an_unkept_one(keep_while_safe: bool) -> None:
    pipeline, lawn, _ = _pipeline(keep=True, keep_while_safe=keep_while_safe)
    banked = _tilted_away(lawn)
    lawn_below = np.zeros_like(PAVED)  # now the view itself is all lawn, right below the vehicle
    second = pipeline.step(lawn_below, banked, 1 / 15)
    assert second.spot is not None
    off_by = float(np.hypot(second.spot.north_m - lawn[0], second.spot.east_m - lawn[1]))
    # The lawn out of view was safe when last seen, so it stays; by the margin alone it is dropped.
    assert (off_by < 0.01) is keep_while_safe and (off_by > 3.0) is not keep_while_safe
