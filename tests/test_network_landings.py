"""Closed-loop landings with the shipped network, which sees pixels only.

The scene is synthetic, from a seed that no training view came from (training draws its views
from scenes 0..7), with people, cars and bikes moving. Each touchdown is judged against the
scene's true labels, which the network never reads.
"""

import numpy as np
import pytest

from riskland.config import Config
from riskland.emulation.loop import fly_landing, random_starts
from riskland.emulation.synthetic import SyntheticSpec, generate_scene
from riskland.perception import SHIPPED_MODEL
from riskland.perception.segmenter import NetworkSegmenter

HELD_OUT_SEED = 101


@pytest.fixture(scope="module")
def network_runs():
    scene = generate_scene(HELD_OUT_SEED, SyntheticSpec(pedestrians=150, moving_cars=30, bikes=15))
    segmenter = NetworkSegmenter(SHIPPED_MODEL)
    starts = random_starts(scene, 20, seed=11)
    return [fly_landing(scene, p, Config(), segmenter, seed=i) for i, p in enumerate(starts)]


def test_the_shipped_network_lands_safely_at_least_18_of_20_on_an_unseen_scene(network_runs) -> None:
    assert all(r.landed and r.final_state == "LANDED" for r in network_runs)
    assert all(r.touchdown_ne is not None and np.isfinite(r.touchdown_ne).all() for r in network_runs)
    assert sum(r.success for r in network_runs) >= 18
