"""Set labels in training: a coarse class that names several fine ones (Y-Net's terrain is lawn
and bare ground alike) costs −log of the set's probability, and nothing else changes."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st
from torch.nn import functional as F

from riskland.errors import RisklandError
from riskland.perception.classes import Cls
from riskland.perception.encodings import IGNORE
from riskland.training.campus_maps import Teaching
from riskland.training.label_sets import BUILDING_TREE_OR_OBSTACLE, GRASS_OR_SOIL
from riskland.training.losses import set_aware_cross_entropy
from riskland.training.train import class_weights

N = len(Cls)


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), ignored=st.floats(0.0, 0.9))
def test_without_set_labels_it_is_the_weighted_cross_entropy(seed: int, ignored: float) -> None:
    gen = torch.Generator().manual_seed(seed)
    logits = torch.randn(2, N, 5, 7, generator=gen)
    target = torch.randint(0, N, (2, 5, 7), generator=gen)
    target[torch.rand(2, 5, 7, generator=gen) < ignored] = IGNORE
    target.view(-1)[0] = 0  # at least one labelled pixel
    expected = F.cross_entropy(logits, target, weight=class_weights(), ignore_index=IGNORE)
    assert torch.allclose(set_aware_cross_entropy(logits, target, class_weights()), expected)


@settings(max_examples=40, deadline=None)
@given(grass=st.floats(-4, 4), soil=st.floats(-4, 4), rest=st.floats(-4, 4))
def test_a_set_pixel_costs_minus_log_of_its_members_probability(grass: float, soil: float, rest: float) -> None:
    logits = torch.full((1, N, 1, 1), rest)
    logits[0, int(Cls.GRASS)] = grass
    logits[0, int(Cls.SOIL)] = soil
    p = torch.softmax(logits[0, :, 0, 0], 0)
    loss = set_aware_cross_entropy(logits, torch.full((1, 1, 1), GRASS_OR_SOIL), class_weights())
    assert float(loss) == pytest.approx(-math.log(float(p[int(Cls.GRASS)] + p[int(Cls.SOIL)])), rel=1e-4, abs=1e-5)


def test_it_is_indifferent_between_the_members_and_averages_with_the_plain_pixels() -> None:
    as_grass, as_soil = torch.zeros(1, N, 1, 2), torch.zeros(1, N, 1, 2)
    as_grass[0, int(Cls.GRASS)] = 6.0
    as_soil[0, int(Cls.SOIL)] = 6.0
    target = torch.tensor([[[GRASS_OR_SOIL, IGNORE]]])
    assert float(set_aware_cross_entropy(as_grass, target, class_weights())) == pytest.approx(float(set_aware_cross_entropy(as_soil, target, class_weights())))
    as_tree = torch.zeros(1, N, 1, 2)
    as_tree[0, int(Cls.TREE)] = 6.0
    assert float(set_aware_cross_entropy(as_tree, target, class_weights())) > 5.0  # a lawn read as tree is a mistake
    structure = torch.tensor([[[BUILDING_TREE_OR_OBSTACLE, IGNORE]]])
    assert float(set_aware_cross_entropy(as_tree, structure, class_weights())) < 0.1  # a planter read as tree is not
    assert float(set_aware_cross_entropy(as_grass, structure, class_weights())) > 4.0  # a roof read as lawn is
    # one plain person pixel (weight 4) and one set pixel (weight 1): a weighted mean of the two
    logits = torch.randn(1, N, 1, 2)
    both = set_aware_cross_entropy(logits, torch.tensor([[[int(Cls.PERSON), GRASS_OR_SOIL]]]), class_weights())
    person = F.cross_entropy(logits[..., :1], torch.tensor([[[int(Cls.PERSON)]]]))
    in_set = set_aware_cross_entropy(logits[..., 1:], torch.tensor([[[GRASS_OR_SOIL]]]), class_weights())
    assert float(both) == pytest.approx(float((4 * person + in_set) / 5), rel=1e-5)


def test_the_teaching_reads_structure_terrain_and_trees_as_asked() -> None:
    ids = np.array([[0, 1, 2, 3, 4, 5, 5]], np.uint8)  # Y-Net: unlabelled, pavement, road, structure, terrain, tree, tree
    labels = np.array([[IGNORE, Cls.SIDEWALK, Cls.PAVED, Cls.BUILDING, Cls.SOIL, Cls.TREE, Cls.TREE]], np.uint8)
    image = np.full((1, 7, 3), 110, np.uint8)
    image[0, 6] = (40, 160, 40)  # the last tree pixel green (BGR), the one before it a bed's grey soil
    assert np.array_equal(Teaching().apply(image, ids, labels), labels)
    taught = Teaching(structure="ignore", terrain="grass-or-soil").apply(image, ids, labels)
    assert taught.tolist() == [[IGNORE, Cls.SIDEWALK, Cls.PAVED, IGNORE, GRASS_OR_SOIL, Cls.TREE, Cls.TREE]]
    assert Teaching(structure="high-risk").apply(image, ids, labels)[0, 3] == BUILDING_TREE_OR_OBSTACLE
    assert Teaching(tree="foliage").apply(image, ids, labels)[0, 5:].tolist() == [IGNORE, Cls.TREE]
    guarded = labels.copy()
    guarded[0, 3:5] = IGNORE  # a guard's IGNORE stays ignored
    assert Teaching(terrain="grass-or-soil").apply(image, ids, guarded)[0, 4] == IGNORE
    assert Teaching(structure="high-risk").apply(image, ids, guarded)[0, 3] == IGNORE
    with pytest.raises(RisklandError, match="campus structure: 'roof'"):
        Teaching(structure="roof")
    with pytest.raises(RisklandError, match="campus terrain: 'grass'"):
        Teaching(terrain="grass")
    with pytest.raises(RisklandError, match="campus tree: 'green'"):
        Teaching(tree="green")
