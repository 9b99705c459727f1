"""Training labels that name a set of classes (the loss that reads them is in losses.py).

A coarse map may draw one class where riskland has several of equal worth: Y-Net's *terrain* is
lawn and bare ground alike. Teaching it as one of them (soil, say) would teach that a green lawn
is soil, against the sources that draw lawns as grass; ignoring it would teach nothing. A set
label asks only that the network put its probability somewhere in the set, p(grass) + p(soil),
and leaves the choice between them to what the finer sources teach. Y-Net's *structure* is
walls, planters, courtyards and roofs alike: all ground not to land on, but not all building.
"""

from __future__ import annotations

from riskland.perception.classes import Cls

GRASS_OR_SOIL = 200
"""A training label: grass or soil, either (both safe ground)."""

BUILDING_TREE_OR_OBSTACLE = 201
"""A training label: building, tree or obstacle, any (all high-risk ground)."""

LABEL_SETS: dict[int, tuple[Cls, ...]] = {
    GRASS_OR_SOIL: (Cls.GRASS, Cls.SOIL),
    BUILDING_TREE_OR_OBSTACLE: (Cls.BUILDING, Cls.TREE, Cls.OBSTACLE),
}
