"""A seeded procedural urban block: the built-in scene, and later a source of training data.

Roads with markings and parked cars, sidewalks, lots holding buildings (grey, red, dark and
light roofs; flat ones with parapets, gravel and plant casting shadows, pitched ones with ridges
and tile courses), lawns (bright or dry) with trees and paths, plazas, parking, ponds and bare
soil. Cars and bikes drive the roads and pedestrians walk the sidewalks and cross the lawns, as
SDD-format tracks. Labels are drawn with the same shapes as the colours, so they are exact, agents
included. Everything is procedural: nothing is read from disk.

The layout (and so the labels and the agents) comes from one random stream and the surface detail
from another, so that detail can be made more real without moving a single label.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from riskland.emulation.agents import AgentTracks
from riskland.emulation.heights import heights_from_labels
from riskland.emulation.scene import Scene
from riskland.perception.classes import Cls

# Base colours (BGR) and texture strength of the ground classes; objects pick their own colours.
_GROUND_BGR = {
    Cls.PAVED: (78, 80, 82),
    Cls.SIDEWALK: (160, 166, 170),
    Cls.GRASS: (60, 130, 75),
    Cls.SOIL: (92, 120, 150),
    Cls.WATER: (110, 80, 40),
}
_TEXTURE = {Cls.PAVED: 10, Cls.SIDEWALK: 12, Cls.GRASS: 26, Cls.SOIL: 22, Cls.TREE: 30, Cls.BUILDING: 8, Cls.WATER: 6, Cls.VEHICLE: 4, Cls.OBSTACLE: 8}
_ROOF_BGR = [(118, 118, 120), (150, 152, 155), (60, 62, 66), (70, 80, 150), (55, 70, 120), (185, 188, 190), (95, 100, 110)]
_LAWN_BGR = [(60, 135, 70), (50, 150, 90), (70, 120, 80), (80, 140, 120), (95, 150, 140)]  # bright .. dry
_CAR_BGR = [(30, 30, 200), (200, 200, 200), (20, 20, 20), (160, 90, 30), (230, 230, 235), (40, 120, 200), (90, 90, 90), (30, 140, 40)]
# Per-pixel grain (gravel, asphalt aggregate, grass blades): what tells a roof from a road up close.
_GRAIN = {Cls.PAVED: 7, Cls.SIDEWALK: 5, Cls.GRASS: 9, Cls.SOIL: 10, Cls.TREE: 8, Cls.BUILDING: 8, Cls.WATER: 2}


@dataclass(frozen=True)
class SyntheticSpec:
    size_px: int = 2048
    metres_per_pixel: float = 0.1
    pedestrians: int = 40
    moving_cars: int = 10
    bikes: int = 6
    duration_s: float = 180.0
    fps: float = 30.0
    # Training scenes want more trees than the built-in scene has; 0 leaves a scene as it was.
    woods: float = 0.0  # share of lawn lots grown over with closed canopy
    street_trees: float = 0.0  # chance of a tree at each slot along the sidewalks, shading the road
    # 2.5D: roofs, crowns, parked cars and clutter stand up (emulation/heights.py's rule). Off,
    # the block is the flat picture every trained model and test has known.
    heights: bool = False


class _Canvas:
    """Colour and labels drawn together, in metres."""

    def __init__(self, spec: SyntheticSpec, rng: np.random.Generator, detail: np.random.Generator) -> None:
        n = spec.size_px
        self.px_per_m = 1.0 / spec.metres_per_pixel
        self.size = n
        self.rng = rng  # the layout
        self.detail = detail  # surface detail only: never labels
        self.woods = spec.woods
        self.labels = np.full((n, n), int(Cls.GRASS), np.uint8)
        self.colour = np.empty((n, n, 3), np.uint8)
        self.colour[:] = _LAWN_BGR[0]
        self.shadow = np.zeros((n, n), np.uint8)

    def px(self, metres: float) -> int:
        return int(round(metres * self.px_per_m))

    def rect(self, x0: float, y0: float, x1: float, y1: float, cls: Cls, bgr: tuple[int, int, int]) -> None:
        p0, p1 = (self.px(x0), self.px(y0)), (self.px(x1) - 1, self.px(y1) - 1)
        cv2.rectangle(self.labels, p0, p1, int(cls), -1)
        cv2.rectangle(self.colour, p0, p1, bgr, -1)

    def disc(self, x: float, y: float, r: float, cls: Cls, bgr: tuple[int, int, int]) -> None:
        cv2.circle(self.labels, (self.px(x), self.px(y)), self.px(r), int(cls), -1)
        cv2.circle(self.colour, (self.px(x), self.px(y)), self.px(r), bgr, -1)

    def ellipse(self, x: float, y: float, rx: float, ry: float, angle: float, cls: Cls, bgr: tuple[int, int, int]) -> None:
        centre, axes = (self.px(x), self.px(y)), (self.px(rx), self.px(ry))
        cv2.ellipse(self.labels, centre, axes, angle, 0, 360, int(cls), -1)
        cv2.ellipse(self.colour, centre, axes, angle, 0, 360, bgr, -1)

    def shadow_rect(self, x0: float, y0: float, x1: float, y1: float, offset: tuple[float, float]) -> None:
        """The shadow an object casts on the ground: its shape, moved away from the sun."""
        dx, dy = offset
        cv2.rectangle(self.shadow, (self.px(x0 + dx), self.px(y0 + dy)), (self.px(x1 + dx), self.px(y1 + dy)), 255, -1)

    def shadow_disc(self, x: float, y: float, r: float, offset: tuple[float, float]) -> None:
        cv2.circle(self.shadow, (self.px(x + offset[0]), self.px(y + offset[1])), self.px(r), 255, -1)

    def paint_rect(self, x0: float, y0: float, x1: float, y1: float, bgr: tuple[int, int, int], thickness: float | None = None) -> None:
        """Colour only, inside a labelled shape; `thickness` in metres draws an outline."""
        line = -1 if thickness is None else max(1, self.px(thickness))
        cv2.rectangle(self.colour, (self.px(x0), self.px(y0)), (self.px(x1) - 1, self.px(y1) - 1), bgr, line)


def _jitter(rng: np.random.Generator, bgr: tuple[int, int, int], amount: int = 12) -> tuple[int, int, int]:
    return tuple(int(np.clip(c + rng.integers(-amount, amount + 1), 0, 255)) for c in bgr)  # type: ignore[return-value]


def _scaled(bgr: tuple[int, int, int], gain: float, lift: float = 0.0) -> tuple[int, int, int]:
    return tuple(int(np.clip(v * gain + lift, 0, 255)) for v in bgr)  # type: ignore[return-value]


def car_top(image: np.ndarray, corners_px: np.ndarray, body: tuple[int, int, int]) -> None:
    """A car seen from above inside its footprint (4 corners, pixels): the body colour, a dark
    windscreen and rear window across the long axis, and a lighter roof between them."""
    p = np.asarray(corners_px, np.float64)
    if np.linalg.norm(p[1] - p[0]) < np.linalg.norm(p[2] - p[1]):
        p = p[[1, 2, 3, 0]]  # p0 -> p1 runs along the car

    def band(t0: float, t1: float, inset: float) -> np.ndarray:
        a0, a1 = p[0] + t0 * (p[1] - p[0]), p[0] + t1 * (p[1] - p[0])
        b0, b1 = p[3] + t0 * (p[2] - p[3]), p[3] + t1 * (p[2] - p[3])
        quad = np.array([a0 + inset * (b0 - a0), a1 + inset * (b1 - a1), b1 + inset * (a1 - b1), b0 + inset * (a0 - b0)])
        return np.round(quad).astype(np.int32)

    cv2.fillConvexPoly(image, band(0.0, 1.0, 0.0), body)
    glass = _scaled(body, 0.2, 12)
    cv2.fillConvexPoly(image, band(0.24, 0.4, 0.1), glass)
    cv2.fillConvexPoly(image, band(0.74, 0.84, 0.12), glass)
    cv2.fillConvexPoly(image, band(0.42, 0.72, 0.16), _scaled(body, 1.12, 8))


def _road_lines(rng: np.random.Generator, extent_m: float) -> list[tuple[float, float]]:
    """(centre, width) of parallel roads across the scene, 45 to 80 m apart."""
    roads, pos = [], rng.uniform(10.0, 35.0)
    while pos < extent_m - 10.0:
        roads.append((pos, rng.uniform(7.0, 10.0)))
        pos += rng.uniform(45.0, 80.0)
    return roads


def _draw_lot(c: _Canvas, x0: float, y0: float, x1: float, y1: float, sun: tuple[float, float]) -> None:
    rng = c.rng
    kind = rng.choice(["building", "lawn", "plaza", "parking", "soil"], p=[0.38, 0.36, 0.1, 0.1, 0.06])
    w, h = x1 - x0, y1 - y0
    if kind == "building" and w > 8 and h > 8:
        mx, my = rng.uniform(1.5, min(5.0, w / 4)), rng.uniform(1.5, min(5.0, h / 4))
        _draw_lawn_ground(c, x0, y0, x1, y1)
        bx0, by0, bx1, by1 = x0 + mx, y0 + my, x1 - mx, y1 - my
        height = rng.uniform(4.0, 25.0)
        offset = (sun[0] * height * 0.4, sun[1] * height * 0.4)
        c.shadow_rect(bx0, by0, bx1, by1, offset)
        cv2.rectangle(c.shadow, (c.px(bx0), c.px(by0)), (c.px(bx1) - 1, c.px(by1) - 1), 0, -1)  # not on its own roof
        roof = _jitter(rng, _ROOF_BGR[rng.integers(len(_ROOF_BGR))])
        c.rect(bx0, by0, bx1, by1, Cls.BUILDING, roof)
        pitched = rng.random() < 0.5
        if pitched:  # a ridge line
            mid = (by0 + by1) / 2
            shade = tuple(int(v * 0.8) for v in roof)
            c.rect(bx0, mid, bx1, by1, Cls.BUILDING, shade)  # type: ignore[arg-type]
            _tile_courses(c, bx0, by0, bx1, by1, roof)
        else:
            _parapet(c, bx0, by0, bx1, by1, roof, sun)
        for _ in range(int(rng.integers(0, 6))):  # vents and plant on the roof
            vx, vy = rng.uniform(bx0 + 1, max(bx0 + 1.1, bx1 - 2)), rng.uniform(by0 + 1, max(by0 + 1.1, by1 - 2))
            _roof_plant(c, vx, vy, vx + rng.uniform(0.6, 2.0), vy + rng.uniform(0.6, 2.0), _jitter(rng, (170, 172, 175), 30), sun)
        if not pitched:
            for _ in range(int(c.detail.integers(0, 8))):  # flat roofs carry more: units, hatches, skylights
                vx, vy = c.detail.uniform(bx0 + 1, max(bx0 + 1.1, bx1 - 3)), c.detail.uniform(by0 + 1, max(by0 + 1.1, by1 - 3))
                tone = (170, 172, 175) if c.detail.random() < 0.7 else (50, 52, 58)  # metal, or dark glass
                ux1, uy1 = min(bx1 - 0.5, vx + c.detail.uniform(0.5, 3.0)), min(by1 - 0.5, vy + c.detail.uniform(0.5, 3.0))
                _roof_plant(c, vx, vy, ux1, uy1, _jitter(c.detail, tone, 30), sun)
    elif kind == "parking" and w > 10 and h > 10:
        c.rect(x0, y0, x1, y1, Cls.PAVED, _jitter(rng, (88, 90, 92)))
        stall = 2.6
        for row_y in np.arange(y0 + 1.0, y1 - 5.0, 12.0):
            for sx in np.arange(x0 + 1.0, x1 - stall, stall):
                cv2.line(c.colour, (c.px(sx), c.px(row_y)), (c.px(sx), c.px(row_y + 5.0)), (215, 215, 215), max(1, c.px(0.12)))
                if rng.random() < 0.55:
                    _parked_car(c, sx + 0.35, row_y + 0.3, 1.9, 4.5, sun)
    elif kind == "plaza":
        c.rect(x0, y0, x1, y1, Cls.SIDEWALK, _jitter(rng, (150, 155, 162), 18))
        for _ in range(int(w * h / 150)):
            _tree(c, rng.uniform(x0 + 2, x1 - 2), rng.uniform(y0 + 2, y1 - 2), rng.uniform(1.5, 3.0), sun)
        for _ in range(int(rng.integers(2, 8))):  # benches, bins, bollards
            ox, oy = rng.uniform(x0 + 1, x1 - 2), rng.uniform(y0 + 1, y1 - 2)
            c.rect(ox, oy, ox + rng.uniform(0.4, 1.8), oy + rng.uniform(0.4, 0.7), Cls.OBSTACLE, _jitter(rng, (60, 70, 90), 20))
    elif kind == "soil":
        c.rect(x0, y0, x1, y1, Cls.SOIL, _jitter(rng, _GROUND_BGR[Cls.SOIL], 20))
    elif c.woods and rng.random() < c.woods:
        _draw_lawn_ground(c, x0, y0, x1, y1)
        _woods(c, x0, y0, x1, y1, sun)
    else:
        _draw_lawn_ground(c, x0, y0, x1, y1)
        if rng.random() < 0.25 and w > 20 and h > 20:
            c.ellipse((x0 + x1) / 2, (y0 + y1) / 2, w * rng.uniform(0.15, 0.3), h * rng.uniform(0.15, 0.3), rng.uniform(0, 180), Cls.WATER, _jitter(rng, _GROUND_BGR[Cls.WATER]))
        if rng.random() < 0.5:  # a footpath across the lawn
            px_ = rng.uniform(x0 + 2, x1 - 2)
            c.rect(px_, y0, px_ + 1.8, y1, Cls.SIDEWALK, _jitter(rng, (170, 175, 180)))
        for _ in range(int(rng.poisson(w * h / 300))):
            _tree(c, rng.uniform(x0, x1), rng.uniform(y0, y1), rng.uniform(2.0, 5.0), sun)


def _parapet(c: _Canvas, x0: float, y0: float, x1: float, y1: float, roof: tuple[int, int, int], sun: tuple[float, float]) -> None:
    """A flat roof's rim: a lit coping, and the low wall's shadow falling onto the roof."""
    d = c.detail
    rim, wall = d.uniform(0.25, 0.5), d.uniform(0.4, 1.2)
    offset = (sun[0] * wall * 0.4, sun[1] * wall * 0.4)
    for sx0, sy0, sx1, sy1 in ((x0, y0, x1, y0 + rim), (x0, y1 - rim, x1, y1), (x0, y0, x0 + rim, y1), (x1 - rim, y0, x1, y1)):
        c.shadow_rect(sx0, sy0, sx1, sy1, offset)
    c.paint_rect(x0, y0, x1, y1, _scaled(roof, d.uniform(1.1, 1.4), 10), thickness=rim)


def _tile_courses(c: _Canvas, x0: float, y0: float, x1: float, y1: float, roof: tuple[int, int, int]) -> None:
    """Rows of tiles along the ridge, on most pitched roofs."""
    d = c.detail
    if d.random() < 0.35:
        return
    gap = d.uniform(0.3, 0.45)
    line = _scaled(roof, d.uniform(0.65, 0.85))
    for y in np.arange(y0 + gap, y1, gap):
        cv2.line(c.colour, (c.px(x0), c.px(y)), (c.px(x1) - 1, c.px(y)), line, 1)


def _roof_plant(c: _Canvas, x0: float, y0: float, x1: float, y1: float, bgr: tuple[int, int, int], sun: tuple[float, float]) -> None:
    """A unit, vent or skylight on a roof (colour only: it is still roof), with its shadow."""
    height = c.detail.uniform(0.2, 1.5)
    c.shadow_rect(x0, y0, x1, y1, (sun[0] * height * 0.4, sun[1] * height * 0.4))
    c.paint_rect(x0, y0, x1, y1, bgr)


def _draw_lawn_ground(c: _Canvas, x0: float, y0: float, x1: float, y1: float) -> None:
    c.rect(x0, y0, x1, y1, Cls.GRASS, _jitter(c.rng, _LAWN_BGR[c.rng.integers(len(_LAWN_BGR))], 10))


def _tree(c: _Canvas, x: float, y: float, r: float, sun: tuple[float, float]) -> None:
    rng = c.rng
    offset = (sun[0] * r * 1.2, sun[1] * r * 1.2)
    c.shadow_disc(x, y, r, offset)
    c.disc(x, y, r, Cls.TREE, _jitter(rng, (40, 95, 45), 15))
    c.disc(x - r * 0.25, y - r * 0.25, r * 0.55, Cls.TREE, _jitter(rng, (55, 120, 60), 15))  # the lit side
    # A crown is clumps of leaves, each lit on the sun's side and dark on the other.
    d = c.detail
    cv2.circle(c.shadow, (c.px(x), c.px(y)), c.px(r), 0, -1)  # its own shadow falls beside it, not on it
    for _ in range(int(d.integers(8, 18))):
        a, rho = d.uniform(0, 2 * math.pi), r * math.sqrt(d.uniform(0, 0.6))
        cx, cy, cr = x + rho * math.cos(a), y + rho * math.sin(a), r * d.uniform(0.18, 0.38)
        leaf = _scaled(_jitter(d, (45, 105, 50), 8), d.uniform(0.75, 1.3))
        cv2.circle(c.colour, (c.px(cx + sun[0] * cr * 0.3), c.px(cy + sun[1] * cr * 0.3)), c.px(cr), _scaled(leaf, 0.6), -1)
        cv2.circle(c.colour, (c.px(cx), c.px(cy)), c.px(cr * 0.8), leaf, -1)


def _woods(c: _Canvas, x0: float, y0: float, x1: float, y1: float, sun: tuple[float, float]) -> None:
    """Closed canopy: crowns on a jittered grid, close enough to overlap, with a few gaps."""
    rng = c.rng
    spacing = rng.uniform(3.5, 7.0)
    for gx in np.arange(x0 + spacing / 2, x1, spacing):
        for gy in np.arange(y0 + spacing / 2, y1, spacing):
            if rng.random() < 0.88:
                r = spacing * rng.uniform(0.5, 0.8)
                _tree(c, gx + rng.uniform(-0.3, 0.3) * spacing, gy + rng.uniform(-0.3, 0.3) * spacing, r, sun)


def _street_trees(c: _Canvas, extent: float, rows: list, cols: list, sun: tuple[float, float], chance: float) -> None:
    """Trees along the sidewalks, their crowns and shadows over the road and the walk."""
    rng = c.rng
    for vertical, roads in ((False, rows), (True, cols)):
        for centre, width in roads:
            for side in (-1, 1):
                across = centre + side * (width / 2 + rng.uniform(1.0, 2.0))
                for along in np.arange(rng.uniform(0, 6), extent, rng.uniform(7.0, 12.0)):
                    if rng.random() < chance:
                        x, y = (across, along) if vertical else (along, across)
                        _tree(c, x, y, rng.uniform(2.0, 4.0), sun)


def _parked_car(c: _Canvas, x: float, y: float, w: float, h: float, sun: tuple[float, float]) -> None:
    rng = c.rng
    c.shadow_rect(x, y, x + w, y + h, (sun[0] * 0.8, sun[1] * 0.8))
    body = _CAR_BGR[rng.integers(len(_CAR_BGR))]
    c.rect(x, y, x + w, y + h, Cls.VEHICLE, body)
    corners = np.array([(x, y), (x + w, y), (x + w, y + h), (x, y + h)]) * c.px_per_m
    if c.detail.random() < 0.5:
        corners = corners[[2, 3, 0, 1]]  # parked either way round
    car_top(c.colour, corners, _jitter(c.detail, body, 20))


def _draw_roads(c: _Canvas, extent: float, rows: list, cols: list, sun: tuple[float, float]) -> None:
    rng = c.rng
    for vertical, roads in ((False, rows), (True, cols)):
        for centre, width in roads:
            walk = width / 2 + rng.uniform(2.0, 3.5)
            if vertical:
                c.rect(centre - walk, 0, centre + walk, extent, Cls.SIDEWALK, _jitter(rng, _GROUND_BGR[Cls.SIDEWALK]))
            else:
                c.rect(0, centre - walk, extent, centre + walk, Cls.SIDEWALK, _jitter(rng, _GROUND_BGR[Cls.SIDEWALK]))
    for vertical, roads in ((False, rows), (True, cols)):
        for centre, width in roads:
            half = width / 2
            asphalt = _jitter(rng, _GROUND_BGR[Cls.PAVED], 8)
            if vertical:
                c.rect(centre - half, 0, centre + half, extent, Cls.PAVED, asphalt)
            else:
                c.rect(0, centre - half, extent, centre + half, Cls.PAVED, asphalt)
    # Markings over the crossings too, as painted lines are; then parked cars along the kerbs.
    dash = max(1, c.px(0.15))
    for vertical, roads in ((False, rows), (True, cols)):
        for centre, width in roads:
            for s in np.arange(0.0, extent, 6.0):
                a, b = (c.px(centre), c.px(s)), (c.px(centre), c.px(s + 3.0))
                cv2.line(c.colour, a if vertical else a[::-1], b if vertical else b[::-1], (225, 225, 225), dash)
            for s in np.arange(rng.uniform(0, 8), extent - 5, 6.5):
                if rng.random() < 0.25:
                    kerb = centre + (width / 2 - 2.2) * (1 if rng.random() < 0.5 else -1)
                    if vertical:
                        _parked_car(c, kerb - 0.1, s, 1.9, 4.5, sun)
                    else:
                        _parked_car(c, s, kerb - 0.1, 4.5, 1.9, sun)


def _per_class(amplitude: dict[Cls, float]) -> np.ndarray:
    """A 256-entry lookup table of a per-class amplitude (0 for classes not named)."""
    lut = np.zeros(256, np.float32)
    for cls, amp in amplitude.items():
        lut[int(cls)] = amp
    return lut


def _texture(c: _Canvas) -> np.ndarray:
    """Noise at three scales, stronger on grass and soil than on roofs, lit by a random sun."""
    rng, n = c.rng, c.size
    noise = np.zeros((n, n), np.float32)
    for cells, weight in ((n // 256, 0.5), (n // 32, 0.3), (n // 4, 0.4)):
        low = rng.standard_normal((max(2, cells), max(2, cells))).astype(np.float32)
        noise += weight * cv2.resize(low, (n, n), interpolation=cv2.INTER_CUBIC)
    offset = cv2.multiply(cv2.LUT(c.labels, _per_class(_TEXTURE)), noise)
    offset += cv2.multiply(cv2.LUT(c.labels, _per_class(_GRAIN)), c.detail.standard_normal((n, n), np.float32))
    shadow = cv2.GaussianBlur(c.shadow, (0, 0), max(1.0, c.px(0.3)))
    shade = cv2.convertScaleAbs(shadow, alpha=-c.detail.uniform(0.35, 0.65), beta=255.0).astype(np.float32) * (1.0 / 255.0)
    gain = rng.uniform(0.8, 1.15) * np.array([rng.uniform(0.92, 1.08), 1.0, rng.uniform(0.92, 1.08)])
    channels = []
    for ch, colour in enumerate(cv2.split(c.colour)):
        lit = cv2.multiply(cv2.add(colour.astype(np.float32), offset), shade, scale=float(gain[ch]))
        channels.append(cv2.convertScaleAbs(np.maximum(lit, 0.0)))  # saturates at 255
    return cv2.merge(channels)


def _agents(rng: np.random.Generator, spec: SyntheticSpec, rows: list, cols: list, labels: np.ndarray) -> AgentTracks:
    """Cars and bikes on the roads, pedestrians on sidewalks and across lawns, ping-ponging."""
    m = 1.0 / spec.metres_per_pixel
    extent = spec.size_px * spec.metres_per_pixel
    t = np.arange(int(spec.duration_s * spec.fps)) / spec.fps
    frames, boxes, classes, ids = [], [], [], []

    def add(along: np.ndarray, across: float, vertical: bool, length: float, width: float, cls: Cls) -> None:
        centre = np.stack([np.full_like(along, across), along], 1) if vertical else np.stack([along, np.full_like(along, across)], 1)
        half = np.array([width, length]) / 2 if vertical else np.array([length, width]) / 2
        box = np.round(np.concatenate([centre - half, centre + half], 1) * m)
        frames.append(np.arange(len(t)))
        boxes.append(box)
        classes.append(np.full(len(t), int(cls), np.uint8))
        ids.append(np.full(len(t), len(ids), np.int64))

    def ping_pong(start: float, speed: float, lo: float, hi: float) -> np.ndarray:
        span = hi - lo
        s = np.mod(start - lo + speed * t, 2 * span)
        return lo + np.where(s > span, 2 * span - s, s)

    roads = [(c, w, False) for c, w in rows] + [(c, w, True) for c, w in cols]
    for _ in range(spec.moving_cars):
        centre, width, vertical = roads[rng.integers(len(roads))]
        lane = centre + width / 4 * (1 if rng.random() < 0.5 else -1)
        add(ping_pong(rng.uniform(0, extent), rng.uniform(5.0, 11.0), 3.0, extent - 3.0), lane, vertical, 4.5, 1.9, Cls.VEHICLE)
    for _ in range(spec.bikes):
        centre, width, vertical = roads[rng.integers(len(roads))]
        add(ping_pong(rng.uniform(0, extent), rng.uniform(3.0, 6.0), 2.0, extent - 2.0), centre + width / 2 - 0.8, vertical, 1.8, 0.6, Cls.BIKE)
    for i in range(spec.pedestrians):
        centre, width, vertical = roads[rng.integers(len(roads))]
        if i % 3 == 0:  # across a lawn, perpendicular to a road
            start = rng.uniform(5, extent - 5)
            path = ping_pong(centre + width, rng.uniform(0.8, 1.6), centre + width / 2 + 1, min(extent - 1, centre + width / 2 + rng.uniform(10, 40)))
            add(path, start, not vertical, 0.6, 0.6, Cls.PERSON)
        else:
            walk = centre + (width / 2 + 1.2) * (1 if rng.random() < 0.5 else -1)
            add(ping_pong(rng.uniform(0, extent), rng.uniform(0.8, 1.6), 1.0, extent - 1.0), walk, vertical, 0.6, 0.6, Cls.PERSON)
    if not frames:
        return AgentTracks.empty(spec.fps)
    return AgentTracks(np.concatenate(frames), np.concatenate(boxes), np.concatenate(classes), np.concatenate(ids), spec.fps)


def generate_scene(seed: int = 0, spec: SyntheticSpec = SyntheticSpec()) -> Scene:
    """A new synthetic urban scene; the same seed and spec give the same scene."""
    rng = np.random.default_rng(seed)
    extent = spec.size_px * spec.metres_per_pixel
    c = _Canvas(spec, rng, np.random.default_rng([seed, 1]))
    angle = rng.uniform(0, 2 * math.pi)
    sun = (math.cos(angle), math.sin(angle))
    rows, cols = _road_lines(rng, extent), _road_lines(rng, extent)
    _draw_roads(c, extent, rows, cols, sun)
    edges_x = [0.0] + [v for cc, w in cols for v in (cc - w / 2 - 3.5, cc + w / 2 + 3.5)] + [extent]
    edges_y = [0.0] + [v for cc, w in rows for v in (cc - w / 2 - 3.5, cc + w / 2 + 3.5)] + [extent]
    for bx0, bx1 in zip(edges_x[::2], edges_x[1::2]):
        for by0, by1 in zip(edges_y[::2], edges_y[1::2]):
            # Split the block into lots.
            xs = np.sort(np.concatenate([[bx0, bx1], rng.uniform(bx0, bx1, rng.integers(0, 3))]))
            ys = np.sort(np.concatenate([[by0, by1], rng.uniform(by0, by1, rng.integers(0, 3))]))
            for lx0, lx1 in zip(xs[:-1], xs[1:]):
                for ly0, ly1 in zip(ys[:-1], ys[1:]):
                    if lx1 - lx0 > 4 and ly1 - ly0 > 4:
                        _draw_lot(c, lx0, ly0, lx1, ly1, sun)
    if spec.street_trees:
        _street_trees(c, extent, rows, cols, sun, spec.street_trees)
    image = _texture(c)
    agents = _agents(rng, spec, rows, cols, c.labels)
    heights = heights_from_labels(c.labels, spec.metres_per_pixel, [seed, 2]) if spec.heights else None
    return Scene(f"synthetic-{seed}", image, spec.metres_per_pixel, c.labels, agents, heights_m=heights)
