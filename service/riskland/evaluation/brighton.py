"""How well plane-plus-parallax heights (perception/parallax.py) separate flat ground from tree
crowns on the Brighton Beach survey (../shared/data/brighton_beach: 18 real nadir frames, their
reconstructed poses, and rasters of the reconstruction's surface at 0.10 m).

The references come from the survey's rasters, never from the frames' own parallax:

* The tie. POSES.csv's east/north are a local east-north-up frame centred on the first camera;
  the rasters are UTM 15N. Each camera's lon/lat (poses/odm_shots.geojson) goes to UTM (the
  Krüger series below), and one rigid 2-D transform fitted to all 18 cameras maps the local frame
  onto UTM (a 0.72° turn, the grid's convergence there; 3 cm RMS). Heights: POSES.csv's up_m is
  the geojson altitude less 162.5 m, the same datum as the DSM. `ortho_agreement` checks the tie
  independently: the ortho's colour where each pixel's ray meets the DSM against the frame's.
* Rays. Every `STEP_PX`-th pixel's ray is marched down through the DSM in `DZ_M` of height; it
  hits the first cell whose surface it passes. Gaps of a few cells between the cloud's sparse
  points are closed first (the cloud is thin on lawn); larger holes stay holes. The holes that
  matter are the tree crowns (the reconstruction has no points on them), bigger than `MIN_HOLE_M2`.
* FLAT GROUND: the ray hits a cell that lies within `FLAT_BAND_M` of the local ground (the DSM's
  grey opening over 6 m, which removes cars and the shelter) and whose neighbourhood the labelled
  cloud calls ground or low vegetation, never building; it crossed no big hole (or the raster's
  edge) lower than `HIDE_M` above the terrain on its way down, where an unmapped crown could hide
  what it met; the frame's colour there agrees with the ortho's (`CHROMA_AGREE`: a crown over the
  road is green over grey) and does not look like foliage.
* CANOPY: the ray meets no surface and spends its last `CANOPY_BAND_M` above the terrain (the
  ground, smoothed and filled in under the holes) inside one big hole, and the pixel looks like
  foliage: green (excess green) and textured. Lake, rocks and shadowed road in holes are not green;
  lawn that the cloud missed is smooth.

Known flaws: the DSM is the highest point per cell, so the flat band also takes low kerbs and
flowerbeds; the chroma test drops ground whose shadow moved between the survey and the frame
(most of the middle strip's shadows, shot three hours later); the colour rule drops crowns in
deep shadow (dark, grey) and could keep a green bench or car; a crown pixel's reference says
nothing of the crown's height, only that it is a crown, so "canopy reads ≥ 2 m" trusts that the
crowns here are taller (3-15 m) and would count a low shrub the cloud also missed (the bushes
along the beach in DJI_0032-0035) as a crown; the outermost ray of each mask is dropped (eroded),
where the tie's centimetres and a swaying crown decide; and the references cover only the
survey's 107 x 98 m box: the forest beyond it, in strip 1's frames, is in neither mask.

It may import the foundations, the core (perception), `emulation/` and `records/`; the poses
come in as `PinholeView`s, because reading POSES.csv is camera/'s.
"""

from __future__ import annotations

import io
import json
import time
from collections.abc import Callable, Iterable, Mapping
from dataclasses import asdict, dataclass
from pathlib import Path

import cv2
import numpy as np

from riskland.errors import RisklandError
from riskland.perception.parallax import HeightEstimate, ParallaxEstimator, ParallaxParams, PinholeView

STRIPS = (tuple(range(18, 24)), tuple(range(24, 30)), tuple(range(30, 36)))
PICTURE_PAIR = ("DJI_0026.jpg", "DJI_0025.jpg")  # lawn, road, cars and crowns in one frame
STEP_PX = 4  # one reference ray per 4x4 pixels of the 2000x1125 frames (0.14 m on the ground)
DATUM_M = 162.5  # POSES.csv's up_m is the DSM's altitude less this (PROVENANCE.txt)
FLAT_BAND_M = 0.3
MIN_HOLE_M2 = 10.0
TREE_TOP_M = 16.0  # the march starts this far above the highest ground: no crown here is taller
HIDE_M = 5.0  # a big hole crossed this low above the terrain may hide what the ray met
CANOPY_BAND_M = 3.0
ELEVATED_M, CANOPY_MIN_M = 1.0, 2.0
DZ_M = 0.1
# Set by looking at the masks over the frames: crowns' excess green is 0.15-0.45 and their grey
# varies by 15-50 levels over 0.7 m; lawn and road vary by 6-12.
FOLIAGE_EXCESS_GREEN, FOLIAGE_TEXTURE = 0.1, 14.0
CHROMA_AGREE = 10.0  # Lab a,b units: 95% of flat ground's rays agree within 9


class BrightonError(RisklandError):
    """The Brighton Beach folder is missing or not laid out as PROVENANCE.txt says."""


def frame_name(number: int) -> str:
    return f"DJI_{number:04d}.jpg"


def consecutive_pairs() -> list[tuple[str, str]]:
    """(now, then) for consecutive frames within a strip: now the later frame."""
    return [(frame_name(b), frame_name(a)) for strip in STRIPS for a, b in zip(strip, strip[1:])]


def utm_from_lonlat(lon: float, lat: float, zone: int) -> tuple[float, float]:
    """WGS84 to UTM easting, northing (Krüger's series to n³: well under a millimetre here)."""
    a, f, k0 = 6378137.0, 1 / 298.257223563, 0.9996
    n = f / (2 - f)
    A = a / (1 + n) * (1 + n * n / 4 + n**4 / 64)
    alpha = (n / 2 - 2 * n * n / 3 + 5 * n**3 / 16, 13 * n * n / 48 - 3 * n**3 / 5, 61 * n**3 / 240)
    phi, lam = np.radians(lat), np.radians(lon - (6 * zone - 183))
    e = np.sqrt(f * (2 - f))
    t = np.sinh(np.arctanh(np.sin(phi)) - e * np.arctanh(e * np.sin(phi)))
    xi, eta = np.arctan2(t, np.cos(lam)), np.arctanh(np.sin(lam) / np.sqrt(1 + t * t))
    E = eta + sum(a_j * np.cos(2 * j * xi) * np.sinh(2 * j * eta) for j, a_j in enumerate(alpha, 1))
    N = xi + sum(a_j * np.sin(2 * j * xi) * np.cosh(2 * j * eta) for j, a_j in enumerate(alpha, 1))
    return float(500000 + k0 * A * E), float(k0 * A * N)


def fit_rigid_2d(local: np.ndarray, target: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """(R, t, rms): target ≈ R @ local + t, least squares over the rows (Kabsch, no scale)."""
    ml, mt = local.mean(0), target.mean(0)
    u, _, vt = np.linalg.svd((local - ml).T @ (target - mt))
    R = (u @ vt).T
    if np.linalg.det(R) < 0:
        raise BrightonError("the cameras' local and UTM positions are mirror images: wrong columns?")
    t = mt - R @ ml
    rms = float(np.sqrt(((local @ R.T + t - target) ** 2).sum(1).mean()))
    return R, t, rms


@dataclass(frozen=True)
class Survey:
    """The rasters in the poses' frame: row/col of a local (east, north) point, heights in the
    poses' z (metres above DATUM_M)."""

    folder: Path
    surface: np.ndarray  # float32 z of each cell, NaN where nothing (small gaps filled)
    flat: np.ndarray  # bool: the cell is flat ground
    big_hole: np.ndarray  # bool: in a hole of at least MIN_HOLE_M2, or off the survey
    terrain: np.ndarray  # float32 z of the ground, everywhere
    ortho: np.ndarray  # BGR of each cell, for ortho_agreement
    to_grid: np.ndarray  # 2x3: (col, row) = to_grid @ (east, north, 1)
    tie_rms_m: float

    def image_path(self, name: str) -> Path:
        return self.folder / "images" / name


def _read_raster(path: Path) -> np.ndarray:
    cv2.utils.logging.setLogLevel(cv2.utils.logging.LOG_LEVEL_ERROR)  # the GeoTIFF tags OpenCV does not know are warnings, not errors
    data = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if data is None:
        raise BrightonError(f"{path}: cannot read raster")
    return data


def load_survey(folder: str | Path, views: Mapping[str, PinholeView]) -> Survey:
    folder = Path(folder)
    rasters = folder / "rasters"
    try:
        grid = json.loads((rasters / "brighton_rasters_010cm.json").read_text())
        shots = json.loads((folder / "poses" / "odm_shots.geojson").read_text())["features"]
    except (OSError, ValueError, KeyError) as err:
        raise BrightonError(f"{folder}: not the Brighton Beach folder ({err})") from None
    lonlat = {Path(s["properties"]["filename"]).stem.upper(): s["geometry"]["coordinates"] for s in shots}
    names = [n for n in views if Path(n).stem.upper() in lonlat]
    if len(names) < 3:
        raise BrightonError(f"{folder}: fewer than 3 of the views have a camera in odm_shots.geojson")
    local = np.array([views[n].centre_m[:2] for n in names])
    utm = np.array([utm_from_lonlat(*lonlat[Path(n).stem.upper()][:2], zone=15) for n in names])
    R, t, rms = fit_rigid_2d(local, utm)
    res, (x0, y1) = float(grid["res_m"]), grid["origin_ul"]
    # (col, row) of a cell hold x0 + col·res ≤ E < x0 + (col+1)·res and y1 − (row+1)·res < N ≤ y1 − row·res.
    to_grid = np.array([[1 / res, 0.0, -x0 / res], [0.0, -1 / res, y1 / res]]) @ np.vstack([np.hstack([R, t[:, None]]), [0, 0, 1]])

    dsm = _read_raster(rasters / "brighton_dsm_010cm.tif").astype(np.float32)
    classes = _read_raster(rasters / "brighton_classes_010cm.tif")
    ortho = _read_raster(rasters / "brighton_ortho_010cm.tif")[..., :3]
    valid = dsm > -9000
    z = np.where(valid, dsm - DATUM_M, np.nan).astype(np.float32)
    cells = lambda metres: max(1, int(round(metres / res)))  # noqa: E731
    square = lambda metres: cv2.getStructuringElement(cv2.MORPH_RECT, (2 * cells(metres / 2) + 1,) * 2)  # noqa: E731

    # The cloud is sparse on lawn: gaps of a few cells are not holes. Fill them from neighbours.
    closed = cv2.morphologyEx(valid.astype(np.uint8), cv2.MORPH_CLOSE, square(0.5)).astype(bool)
    z_filled = np.where(valid, z, cv2.dilate(np.where(valid, z, -1e4).astype(np.float32), square(0.5)))
    surface = np.where(closed, z_filled, np.nan).astype(np.float32)

    count, labels, stats, _ = cv2.connectedComponentsWithStats((~closed).astype(np.uint8), connectivity=4)
    big = stats[:, cv2.CC_STAT_AREA] * res * res >= MIN_HOLE_M2
    big[0] = False  # the component of the surface itself
    big_hole = big[labels]

    # The ground: the lowest surface within 6 m (grey opening) removes cars and the shelter.
    high = np.float32(1e4)
    eroded = cv2.erode(np.where(closed, surface, high).astype(np.float32), square(6.0))
    ground = cv2.dilate(np.where(eroded < high, eroded, -high).astype(np.float32), square(6.0))
    ground = np.where(closed & (ground > -high), ground, np.nan).astype(np.float32)
    terrain = _fill_smooth(ground, cells(3.0))

    classified = (classes == 2) | (classes == 3)
    near = lambda mask, metres: cv2.dilate(mask.astype(np.uint8), square(metres)).astype(bool)  # noqa: E731
    flat = closed & (surface - ground <= FLAT_BAND_M) & near(classified, 0.5) & ~near(classes == 6, 1.0)
    return Survey(folder, surface, flat, big_hole, terrain, ortho, to_grid, rms)


def _fill_smooth(values: np.ndarray, sigma_cells: int) -> np.ndarray:
    """A smooth surface through the finite values that also spans the NaNs (normalised
    convolution, widened until every cell has support)."""
    known = np.isfinite(values)
    filled = np.full(values.shape, np.nan, np.float32)
    sigma = sigma_cells
    while not np.isfinite(filled).all():
        weight = cv2.GaussianBlur(known.astype(np.float32), (0, 0), sigma)
        total = cv2.GaussianBlur(np.where(known, values, 0).astype(np.float32), (0, 0), sigma)
        with np.errstate(invalid="ignore", divide="ignore"):
            wider = np.where(weight > 1e-3, total / weight, np.nan)
        filled = np.where(np.isfinite(filled), filled, wider).astype(np.float32)
        sigma *= 2
    return np.where(known, values, filled).astype(np.float32)


@dataclass(frozen=True)
class ReferenceMasks:
    """Per reference ray (every STEP_PX-th pixel from STEP_PX // 2, rows by columns)."""

    flat: np.ndarray
    canopy: np.ndarray
    hit: np.ndarray  # the ray met the surface
    hit_cell: np.ndarray  # (row, col) of that cell, -1 where none
    step_px: int = STEP_PX


def _rays(view: PinholeView, shape: tuple[int, int], step: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    h, w = shape
    u, v = np.meshgrid(np.arange(step // 2, w, step, dtype=float), np.arange(step // 2, h, step, dtype=float))
    d = np.stack([u, v, np.ones_like(u)], -1) @ np.linalg.inv(view.K).T @ view.R_world_from_camera.T
    return u, v, d


def march(survey: Survey, view: PinholeView, shape: tuple[int, int], step: int = STEP_PX) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(hit_cell, hidden, in_crown) per ray: the (row, col) the ray first meets (-1, -1 where
    none), whether it crossed a big hole (or left the survey) within HIDE_M of the terrain, where
    an unmapped crown could hide what it met, and whether its last
    CANOPY_BAND_M above the terrain lay in a big hole all the way."""
    u, _, d = _rays(view, shape, step)
    d = d.reshape(-1, 3)
    C = view.centre_m
    # (col, row) along the ray at height z: linear in z.
    per_z = d[:, :2] / d[:, 2:3]
    G = survey.to_grid
    a = (np.c_[C[:2] - C[2] * per_z, np.ones(len(d))]) @ G.T  # grid position at z = 0
    b = per_z @ G[:, :2].T  # its change per metre of z
    H, W = survey.surface.shape
    n = len(d)
    hit_cell = np.full((n, 2), -1, int)
    hidden = np.zeros(n, bool)
    band_steps = np.zeros(n, int)
    band_in_hole = np.zeros(n, int)
    live = np.arange(n)
    z_top = float(np.nanmax(survey.terrain)) + TREE_TOP_M
    z_bottom = float(np.nanmin(survey.terrain)) - 0.5
    surface, terrain, big_hole = survey.surface, survey.terrain, survey.big_hole
    for z in np.arange(z_top, z_bottom, -DZ_M):
        pos = a[live] + z * b[live]
        col, row = np.floor(pos[:, 0]).astype(int), np.floor(pos[:, 1]).astype(int)
        inside = (col >= 0) & (col < W) & (row >= 0) & (row < H)
        rc, cc = np.where(inside, row, 0), np.where(inside, col, 0)
        s = np.where(inside, surface[rc, cc], np.nan)
        t = np.where(inside, terrain[rc, cc], np.nan)
        hole = ~inside | big_hole[rc, cc]
        with np.errstate(invalid="ignore"):
            hits = z <= s
            low = ~inside | (z - t <= HIDE_M)
            band = inside & (z - t <= CANOPY_BAND_M) & (z >= t)
        hidden[live] |= hole & low & ~hits
        band_steps[live] += band
        band_in_hole[live] += band & hole
        hit_cell[live[hits]] = np.c_[row[hits], col[hits]]
        # A ray is done once it met the surface, or went below the terrain.
        with np.errstate(invalid="ignore"):
            done = hits | (inside & (z < t - 0.5))
        live = live[~done]
        if not len(live):
            break
    in_crown = (hit_cell[:, 0] < 0) & (band_steps > 0) & (band_in_hole == band_steps)
    return hit_cell.reshape(*u.shape, 2), hidden.reshape(u.shape), in_crown.reshape(u.shape)


def _foliage(image_small: np.ndarray) -> np.ndarray:
    """Green and textured: the look of a crown at this survey's scale (one value a ray)."""
    b, g, r = (image_small[..., c].astype(np.float32) for c in range(3))
    excess_green = cv2.blur((2 * g - r - b) / (r + g + b + 1.0), (3, 3))
    grey = cv2.cvtColor(image_small, cv2.COLOR_BGR2GRAY).astype(np.float32)
    texture = np.sqrt(np.maximum(cv2.blur(grey * grey, (5, 5)) - cv2.blur(grey, (5, 5)) ** 2, 0))
    return (excess_green > FOLIAGE_EXCESS_GREEN) & (texture > FOLIAGE_TEXTURE)


def _chroma_agrees(image_small: np.ndarray, seen: np.ndarray, hit: np.ndarray) -> np.ndarray:
    """Whether the frame's colour matches the ortho's at the cell each ray met: a crown the
    survey missed, between the camera and the ground it hit, shows green over grey road. The
    two are matched channel by channel first (another exposure, another hour)."""
    lab = lambda im: cv2.blur(cv2.cvtColor(im.astype(np.float32) / 255, cv2.COLOR_BGR2Lab), (5, 5))  # noqa: E731
    frame, ortho = lab(image_small), lab(seen)
    agrees = np.zeros(hit.shape, bool)
    if hit.sum() < 100:
        return agrees
    matched = np.stack([np.polyval(np.polyfit(ortho[..., c][hit], frame[..., c][hit], 1), ortho[..., c]) for c in range(3)], -1)
    return hit & (np.hypot(*(frame - matched)[..., 1:].transpose(2, 0, 1)) <= CHROMA_AGREE)


def reference_masks(survey: Survey, view: PinholeView, image: np.ndarray, step: int = STEP_PX) -> ReferenceMasks:
    """FLAT GROUND and CANOPY for one frame (module docstring), one value per reference ray."""
    hit_cell, hidden, in_crown = march(survey, view, image.shape[:2], step)
    small = cv2.resize(image, (hit_cell.shape[1], hit_cell.shape[0]), interpolation=cv2.INTER_AREA)
    hit = hit_cell[..., 0] >= 0
    r, c = np.maximum(hit_cell[..., 0], 0), np.maximum(hit_cell[..., 1], 0)
    seen = np.where(hit[..., None], survey.ortho[r, c], 0).astype(np.uint8)
    foliage = _foliage(small)
    flat = hit & ~hidden & survey.flat[r, c] & _chroma_agrees(small, seen, hit) & ~foliage
    canopy = in_crown & foliage
    # One ray in from every edge: where the tie's few centimetres and a swaying crown decide.
    shrink = lambda m: cv2.erode(m.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)  # noqa: E731
    return ReferenceMasks(shrink(flat), shrink(canopy), hit, hit_cell, step)


def ortho_agreement(survey: Survey, view: PinholeView, image: np.ndarray, masks: ReferenceMasks) -> float:
    """The correlation of the frame's grey with the ortho's where the rays met the surface: the
    tie's check (0.7 and up when the frame and the survey line up, near 0 when a metre off)."""
    small = cv2.resize(image, (masks.hit.shape[1], masks.hit.shape[0]), interpolation=cv2.INTER_AREA)
    r, c = masks.hit_cell[masks.hit].T
    a = cv2.cvtColor(small, cv2.COLOR_BGR2GRAY)[masks.hit].astype(float)
    b = cv2.cvtColor(survey.ortho[r, c][None], cv2.COLOR_BGR2GRAY)[0].astype(float)
    return float(np.corrcoef(a, b)[0, 1]) if len(a) > 100 else float("nan")


@dataclass(frozen=True)
class PairScore:
    now: str
    then: str
    baseline_m: float
    ground_offset_m: float
    known_share: float
    seconds: float
    flat: int  # reference rays of each kind
    flat_known: int
    flat_elevated: int  # of the known, reading ≥ ELEVATED_M
    canopy: int
    canopy_known: int
    canopy_low: int  # of the known, reading < ELEVATED_M: a crown taken for ground
    canopy_high: int  # of the known, reading ≥ CANOPY_MIN_M


def score(now: str, then: str, estimate: HeightEstimate, masks: ReferenceMasks, seconds: float) -> PairScore:
    s = masks.step_px
    h = estimate.height_m[s // 2 :: s, s // 2 :: s][: masks.flat.shape[0], : masks.flat.shape[1]]
    known = np.isfinite(h)
    with np.errstate(invalid="ignore"):
        high, elevated = h >= CANOPY_MIN_M, h >= ELEVATED_M
    f, c = masks.flat, masks.canopy
    return PairScore(
        now, then, estimate.baseline_m, estimate.ground_offset_m, estimate.known_share, seconds,
        int(f.sum()), int((f & known).sum()), int((f & elevated).sum()),
        int(c.sum()), int((c & known).sum()), int((c & known & ~elevated).sum()), int((c & high).sum()),
    )


def shares(counts: PairScore | Mapping[str, float]) -> dict[str, float]:
    """The five shares the targets name, in percent (NaN where the mask is empty)."""
    g = (lambda k: getattr(counts, k)) if isinstance(counts, PairScore) else counts.__getitem__
    pct = lambda a, b: 100.0 * a / b if b else float("nan")  # noqa: E731
    return {
        "flat_known_pct": pct(g("flat_known"), g("flat")),
        "flat_elevated_pct": pct(g("flat_elevated"), g("flat_known")),
        "canopy_known_pct": pct(g("canopy_known"), g("canopy")),
        "canopy_low_pct": pct(g("canopy_low"), g("canopy_known")),
        "canopy_high_pct": pct(g("canopy_high"), g("canopy_known")),
    }


TARGETS = {"flat_known_pct": (">=", 50.0), "flat_elevated_pct": ("<=", 10.0), "canopy_low_pct": ("<=", 5.0), "canopy_high_pct": (">=", 85.0)}
COUNTS = ("flat", "flat_known", "flat_elevated", "canopy", "canopy_known", "canopy_low", "canopy_high")


def read_frame(survey: Survey, name: str) -> np.ndarray:
    image = cv2.imread(str(survey.image_path(name)), cv2.IMREAD_COLOR)
    if image is None:
        raise BrightonError(f"{survey.image_path(name)}: cannot read image")
    return image


def run_brighton(
    folder: str | Path,
    params: ParallaxParams,
    views: Mapping[str, PinholeView],
    pairs: Iterable[tuple[str, str]] | None = None,
    on_pair: Callable[[PairScore], None] | None = None,
) -> dict:
    """Every pair's scores (default: consecutive frames within a strip, now the later) and the
    pooled shares: counts summed over the pairs, then divided. `on_pair` hears each pair as it is
    done (a progress bar). Each frame's masks are made once and kept."""
    survey = load_survey(folder, views)
    estimator = ParallaxEstimator(params)
    masks: dict[str, ReferenceMasks] = {}
    results = []
    for now, then in pairs if pairs is not None else consecutive_pairs():
        for name in (now, then):
            if name not in views:
                raise BrightonError(f"{name}: no pose for it")
        image_now, image_then = read_frame(survey, now), read_frame(survey, then)
        if now not in masks:
            masks[now] = reference_masks(survey, views[now], image_now)
        start = time.perf_counter()
        estimate = estimator.estimate(image_now, views[now], image_then, views[then])
        result = score(now, then, estimate, masks[now], time.perf_counter() - start)
        results.append(result)
        if on_pair:
            on_pair(result)
    pooled = {k: sum(getattr(r, k) for r in results) for k in COUNTS}
    return {
        "params": asdict(params),
        "tie_rms_m": survey.tie_rms_m,
        "pairs": [asdict(r) | shares(r) for r in results],
        "pooled": pooled | shares(pooled) | {"seconds_per_pair": float(np.mean([r.seconds for r in results])) if results else float("nan")},
    }


def write_heights_picture(
    path: str | Path, image: np.ndarray, height_m: np.ndarray, outlines: Mapping[str, np.ndarray] | None = None,
    width_px: int = 1200, top_m: float = 15.0, title: str = "",
) -> None:
    """The frame (with each named mask's outline, if given) beside its heights coloured 0..top_m
    metres, unknown in grey, with a colour bar; `width_px` wide, quantised to 256 colours so a
    picture for the docs stays small."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.patches as mpatches
    import matplotlib.pyplot as plt
    from PIL import Image

    h, w = image.shape[:2]
    panel_w = width_px // 2
    size = (panel_w, round(h * panel_w / w))
    frame = cv2.cvtColor(cv2.resize(image, size, interpolation=cv2.INTER_AREA), cv2.COLOR_BGR2RGB)
    heights = cv2.resize(height_m.astype(np.float32), size, interpolation=cv2.INTER_NEAREST)
    dpi = 100
    fig, axes = plt.subplots(1, 2, figsize=(width_px / dpi, (size[1] + 90) / dpi), dpi=dpi)
    axes[0].imshow(frame)
    handles = []
    for (label, mask), colour in zip((outlines or {}).items(), ("cyan", "magenta", "yellow")):
        axes[0].contour(cv2.resize(mask.astype(np.uint8), size, interpolation=cv2.INTER_NEAREST), levels=[0.5], colors=colour, linewidths=0.6)
        handles.append(mpatches.Patch(color=colour, label=label))
    cmap = matplotlib.colormaps["turbo"].with_extremes(bad="0.55")
    shown = axes[1].imshow(np.ma.masked_invalid(heights), cmap=cmap, vmin=0.0, vmax=top_m, interpolation="nearest")
    handles.append(mpatches.Patch(color="0.55", label="unknown"))
    for ax in axes:
        ax.set_axis_off()
    axes[1].legend(handles=handles, loc="lower center", bbox_to_anchor=(0.0, -0.16), ncol=len(handles), fontsize=8, frameon=False)
    bar = fig.colorbar(shown, ax=axes[1], fraction=0.035, pad=0.02)
    bar.set_label("height above the ground (m)", fontsize=8)
    bar.ax.tick_params(labelsize=7)
    if title:
        fig.suptitle(title, fontsize=9)
    fig.subplots_adjust(left=0.005, right=0.95, top=0.92 if title else 0.99, bottom=0.1, wspace=0.03)
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=dpi)
    plt.close(fig)
    buffer.seek(0)
    Image.open(buffer).convert("RGB").quantize(256).save(path, optimize=True)


def write_pair_picture(path: str | Path, folder: str | Path, views: Mapping[str, PinholeView], now: str, then: str, params: ParallaxParams) -> None:
    """The picture of one pair for the docs: the frame with the reference masks outlined, and
    the estimate."""
    survey = load_survey(folder, views)
    image_now, image_then = read_frame(survey, now), read_frame(survey, then)
    masks = reference_masks(survey, views[now], image_now)
    estimate = ParallaxEstimator(params).estimate(image_now, views[now], image_then, views[then])
    full = lambda m: cv2.resize(m.astype(np.uint8), image_now.shape[1::-1], interpolation=cv2.INTER_NEAREST)  # noqa: E731
    s = shares(score(now, then, estimate, masks, 0.0))
    title = (
        f"{now} from {then} ({estimate.baseline_m:.1f} m apart): flat ground estimated {s['flat_known_pct']:.0f}%, "
        f"{s['flat_elevated_pct']:.1f}% of it ≥ 1 m; canopy estimated {s['canopy_known_pct']:.0f}%, {s['canopy_high_pct']:.0f}% of it ≥ 2 m"
    )
    write_heights_picture(path, image_now, estimate.height_m, {"flat ground": full(masks.flat), "canopy": full(masks.canopy)}, title=title)
