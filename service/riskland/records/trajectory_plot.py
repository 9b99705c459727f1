"""The picture of a landing: its path over the scene, coloured by altitude (`riskland demo`'s
trajectory.png, and the PNG `riskland serve` writes beside each landing record)."""

from __future__ import annotations

from pathlib import Path

import cv2
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.collections import LineCollection  # noqa: E402

from riskland.emulation.scene import Scene  # noqa: E402


def plot_trajectory(
    scene: Scene, trajectory: np.ndarray, touchdown_ne: tuple[float, float] | None, success: bool | None, path: Path, title: str,
    believed: np.ndarray | None = None,
) -> None:
    """The path over the scene, coloured by altitude, with the start and touchdown marked.
    `trajectory` is (n, 4): t, north, east, altitude, in the scene's frame. `believed` (n, 5:
    t, north, east, and the autopilot's own north, east), where given, is the track the lander
    flew by without the GPS, drawn dashed beside the true one from where the GPS was lost, with
    the autopilot's dead reckoning dotted."""
    north, east, alt = trajectory[:, 1], trajectory[:, 2], trajectory[:, 3]
    margin = 25.0
    n0, n1 = north.min() - margin, north.max() + margin
    e0, e1 = east.min() - margin, east.max() + margin
    grid = scene.grid
    (c0, r0), (c1, r1) = grid.to_cell(np.array([n1, e0])), grid.to_cell(np.array([n0, e1]))
    h, w = scene.shape_px
    r0, r1 = int(np.clip(r0, 0, h - 1)), int(np.clip(r1, 1, h))
    c0, c1 = int(np.clip(c0, 0, w - 1)), int(np.clip(c1, 1, w))
    crop = cv2.cvtColor(scene.image_at(0.0)[r0:r1, c0:c1], cv2.COLOR_BGR2RGB)
    (top, left), (bottom, right) = grid.to_ground(np.array([c0 - 0.5, r0 - 0.5])), grid.to_ground(np.array([c1 - 0.5, r1 - 0.5]))

    fig, ax = plt.subplots(figsize=(7, 7), dpi=110)
    ax.imshow(crop, extent=(left, right, bottom, top))
    points = np.stack([east, north], axis=1)
    segments = np.stack([points[:-1], points[1:]], axis=1)
    line = LineCollection(segments, cmap="plasma", linewidths=2.5)
    line.set_array(alt[:-1])
    ax.add_collection(line)
    fig.colorbar(line, ax=ax, fraction=0.046, pad=0.04, label="altitude (m)")
    ax.plot(east[0], north[0], "o", color="white", markeredgecolor="black", markersize=9, label="failsafe")
    if believed is not None and len(believed):
        ax.plot(believed[:, 4], believed[:, 3], ":", color="red", linewidth=1.8, label="the autopilot's own estimate (dead reckoning)")
        ax.plot(believed[:, 2], believed[:, 1], "--", color="cyan", linewidth=1.6, label="visual odometry (what it flew by)")
        ax.plot(believed[0, 2], believed[0, 1], "X", color="cyan", markeredgecolor="black", markersize=10, label="GPS lost")
    if touchdown_ne is not None:
        colour = {True: "lime", False: "red", None: "white"}[success]
        ax.plot(touchdown_ne[1], touchdown_ne[0], "*", color=colour, markeredgecolor="black", markersize=18, label="touchdown")
    ax.set_xlim(left, right)
    ax.set_ylim(bottom, top)
    ax.set_xlabel("east (m)")
    ax.set_ylabel("north (m)")
    ax.set_title(title, fontsize=10)
    ax.legend(loc="upper right", fontsize=8)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
