"""The ground's texture below the resolution of a scene's image, as a real camera sees it low down.

A scene is an orthophoto of a few centimetres a pixel (4.3 cm over the Stanford campus), so
below about 16 m the camera's pixels are finer than the scene's and a render is that photo
upsampled: paving that a real camera at 3 m sees grained, cracked and stained (8 mm a pixel)
comes out a smooth grey, with a grey level's spread of 2. Over the very spots a lander picks,
the visual odometry then found no corner to follow below 7 m, and the vehicle drifted blind in
the gusts for its last seconds (4.8 m over quad_video2).

The missing detail is made up the way natural surfaces are: scale-invariant (a 1/f amplitude
spectrum, so each octave carries the same contrast), in `octaves` octaves above the scene
image's own Nyquist frequency and none below it, so that it only adds what the photo cannot
hold and never changes a view whose pixels are as coarse as the scene's. It is one periodic
tile per octave level, fixed to the ground, a mip-map seen at the camera's own ground sampling,
blended between levels so that nothing pops as the vehicle descends. It multiplies the
picture's brightness: `contrast` is each octave's standard deviation, as a share.

A scene gives one contrast (`Scene.detail_contrast`, 0 for a surface plain at every scale) and
the camera leaves water out. One contrast for all the rest is a simplification: a new metal
roof has less, grass and gravel more. Pure: a camera and a pose in, a brightness factor out.
"""

from __future__ import annotations

import functools
import math

import cv2
import numpy as np

from riskland.geometry import CameraModel, GroundGrid, Pose, render_from_ground

# Per octave: real paving's. Over the Semantic Drone Dataset's paved areas (34 frames, each at
# its own scale, datasets/semantic_drone_scales.csv), the brightness's octaves from 1 to 16 cm
# each hold 0.030-0.033 of it (medians; a frame's finest octave, noise and all, left out).
CONTRAST = 0.03
OCTAVES = 3


class GroundDetail:
    def __init__(self, grid: GroundGrid, contrast: float = CONTRAST, octaves: int = OCTAVES, tile_px: int = 1024, seed: int = 0) -> None:
        if tile_px % (1 << octaves):
            raise ValueError(f"tile_px {tile_px} must be a multiple of 2^octaves")
        self.grid, self.octaves = grid, octaves
        self.finest_m = grid.resolution_m / (1 << octaves)
        self.levels = _mip_map(contrast, octaves, tile_px, seed)

    def factor(self, camera: CameraModel, pose: Pose, ground_cells: tuple[np.ndarray, np.ndarray] | None = None) -> np.ndarray | None:
        """The brightness factor (camera-sized float32) to multiply a view by; None where the
        camera's pixels are no finer than the scene's. `ground_cells`: where each pixel's ray
        meets the scene, in the scene image's (col, row), for a view over relief; without it
        the ground is the plane z = 0."""
        level = math.log2(max(camera.gsd_m(pose.altitude_m), 1e-6) / self.finest_m)
        if level >= self.octaves:
            return None
        low = max(int(math.floor(level)), 0)
        blend = min(max(level - low, 0.0), 1.0)
        out = self._warped(low, camera, pose, ground_cells)
        if low + 1 < self.octaves:
            out = (1.0 - blend) * out + blend * self._warped(low + 1, camera, pose, ground_cells)
        else:
            out *= 1.0 - blend  # the coarsest level fades out to the scene's own resolution
        return out

    def _warped(self, level: int, camera: CameraModel, pose: Pose, ground_cells: tuple[np.ndarray, np.ndarray] | None) -> np.ndarray:
        tile = self.levels[level]
        if ground_cells is None:  # (a view up to the horizon reads 0: no detail)
            grid = GroundGrid(self.grid.north0_m, self.grid.east0_m, self.finest_m * (1 << level))
            return render_from_ground(tile, grid, camera, pose, interpolation=cv2.INTER_LINEAR, border_mode=cv2.BORDER_WRAP)
        scale = float(1 << (self.octaves - level))  # scene cells to this level's texels
        cols, rows = ground_cells
        return cv2.remap(tile, (cols + 0.5) * scale - 0.5, (rows + 0.5) * scale - 0.5, cv2.INTER_LINEAR, borderMode=cv2.BORDER_WRAP)


@functools.lru_cache(maxsize=4)
def _mip_map(contrast: float, octaves: int, tile_px: int, seed: int) -> tuple[np.ndarray, ...]:
    """The tiles, finest first (shared by every camera: the scene's grid only scales them);
    level L has texels 2^L times the finest, the spectrum cut to what they can hold."""
    spectrum = _scale_invariant_spectrum(tile_px, octaves, contrast, seed)
    levels = tuple(_level(spectrum, tile_px >> level) for level in range(octaves))
    for tile in levels:
        tile.flags.writeable = False
    return levels


def _scale_invariant_spectrum(size: int, octaves: int, contrast: float, seed: int) -> np.ndarray:
    """The centred spectrum of a periodic tile of `size` finest texels: white noise shaped to a
    1/f amplitude over the `octaves` octaves below the finest Nyquist, nothing beneath them."""
    rng = np.random.default_rng(seed)
    noise = np.fft.fftshift(np.fft.fft2(rng.standard_normal((size, size))))
    f = np.fft.fftshift(np.fft.fftfreq(size))
    radius = np.hypot(*np.meshgrid(f, f))  # cycles per finest texel; Nyquist 0.5
    lowest = 0.5 / (1 << octaves)  # the scene image's own Nyquist
    shaped = np.where(radius > lowest, noise / np.maximum(radius, lowest), 0.0)
    tile = np.real(np.fft.ifft2(np.fft.ifftshift(shaped)))
    # 1/f in two dimensions puts the same energy in every octave: each gets `contrast`.
    return shaped * (contrast * math.sqrt(octaves) / float(tile.std()))


def _level(spectrum: np.ndarray, size: int) -> np.ndarray:
    """The tile at `size` texels a side: the spectrum's centre, back in space (still periodic)."""
    full = spectrum.shape[0]
    lo = (full - size) // 2
    cut = spectrum[lo:lo + size, lo:lo + size]
    return np.ascontiguousarray(np.real(np.fft.ifft2(np.fft.ifftshift(cut))) * (size / full) ** 2, np.float32)
