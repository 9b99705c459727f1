"""`riskland heights` on a pair made here: a random-textured flat ground seen by a nadir camera
from two places 6 m apart, so every height it knows should be about 0; and the bad inputs it
refuses with a message that names them."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from riskland.cli import main

W, H, F = 480, 270, 300.0
ALTITUDE_M, BASELINE_M = 30.0, 6.0
TEXTURE_M_PER_PX = 0.05
R_NADIR = np.diag([1.0, -1.0, -1.0])  # camera x east, y south, z down: the image's top is north


def texture(rng: np.random.Generator, size: int = 1600) -> np.ndarray:
    """Noise at several scales, so the flow has something to hold at every level of its pyramid."""
    out = np.zeros((size, size, 3), np.float32)
    for cells in (8, 32, 128, 512):
        noise = rng.random((cells, cells, 3)).astype(np.float32)
        out += cv2.resize(noise, (size, size), interpolation=cv2.INTER_CUBIC)
    return cv2.normalize(out, None, 0, 255, cv2.NORM_MINMAX).astype(np.uint8)


def render(ground: np.ndarray, east_m: float) -> np.ndarray:
    """The ground plane (the texture centred on the origin) as the camera at (east_m, 0,
    ALTITUDE_M) sees it: the plane-to-image homography K Rᵀ [e₁ e₂ −C]."""
    K = np.array([[F, 0, (W - 1) / 2], [0, F, (H - 1) / 2], [0, 0, 1]])
    image_from_ground = K @ R_NADIR.T @ np.column_stack([[1, 0, 0], [0, 1, 0], [-east_m, 0.0, -ALTITUDE_M]])
    half = ground.shape[0] / 2
    ground_from_texture = np.array([[TEXTURE_M_PER_PX, 0, -half * TEXTURE_M_PER_PX], [0, -TEXTURE_M_PER_PX, half * TEXTURE_M_PER_PX], [0, 0, 1]])
    return cv2.warpPerspective(ground, image_from_ground @ ground_from_texture, (W, H), flags=cv2.INTER_LINEAR)


@pytest.fixture()
def pair(tmp_path: Path) -> Path:
    ground = texture(np.random.default_rng(7))
    cv2.imwrite(str(tmp_path / "then.png"), render(ground, 0.0))
    cv2.imwrite(str(tmp_path / "now.png"), render(ground, BASELINE_M))
    rows = [f"{name},{east},0,{ALTITUDE_M},0,1,0,0,{F},{(W - 1) / 2},{(H - 1) / 2}" for name, east in (("then.png", 0.0), ("now.png", BASELINE_M))]
    (tmp_path / "poses.csv").write_text("image,east_m,north_m,up_m,qw,qx,qy,qz,focal_px,cx_px,cy_px\n" + "\n".join(rows) + "\n")
    return tmp_path


def heights(folder: Path, *extra: str, poses: str = "poses.csv") -> int:
    return main(["heights", str(folder / "now.png"), "--from", str(folder / "then.png"), "--poses", str(folder / poses), "--out", str(folder / "h.png"), *extra])


def test_flat_ground_reads_about_zero_centimetres(pair: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert heights(pair, "--picture", str(pair / "picture.png")) == 0
    out = capsys.readouterr().out
    assert "baseline        6.00 m" in out and "wrote" in out
    cm = cv2.imread(str(pair / "h.png"), cv2.IMREAD_UNCHANGED)
    assert cm.dtype == np.uint16 and cm.shape == (H, W)
    known = cm != 65535
    # The right 6 m of `now` (60 px at 30 m up) is not in `then`: unknown there, mostly known elsewhere.
    assert known[:, : W - 80].mean() > 0.6
    assert not known[:, W - 20 :].any()
    assert np.percentile(cm[known], 90) <= 20  # within 20 cm of the ground
    picture = cv2.imread(str(pair / "picture.png"))
    assert picture is not None and picture.shape[1] == 1200


def test_unknown_and_negative_heights_are_encoded_as_the_docs_say() -> None:
    from riskland.cli.heights import heights_png

    cm = heights_png(np.array([[np.nan, -0.4, 0.123], [1.0, 700.0, 655.0]], np.float32))
    assert cm.tolist() == [[65535, 0, 12], [100, 65534, 65500]]


@pytest.mark.parametrize(
    "edit, words",
    [
        (lambda t: t.replace(",cy_px", ""), "missing column cy_px"),
        (lambda t: t.replace("then.png", "other.png"), "no row for image 'then.png'"),
        (lambda t: t.replace(f",{ALTITUDE_M},", ",high,", 1), "line 2, column up_m: 'high' is not a number"),
    ],
)
def test_a_bad_pose_table_exits_2_naming_the_problem(pair: Path, capsys: pytest.CaptureFixture[str], edit, words: str) -> None:
    bad = pair / "bad.csv"
    bad.write_text(edit((pair / "poses.csv").read_text()))
    assert heights(pair, poses="bad.csv") == 2
    assert words in capsys.readouterr().err


def test_unreadable_frames_and_wrong_sized_intrinsics_exit_2(pair: Path, capsys: pytest.CaptureFixture[str]) -> None:
    (pair / "now.png").write_bytes(b"not an image")
    assert heights(pair) == 2
    assert "now.png: cannot read image" in capsys.readouterr().err
    cv2.imwrite(str(pair / "now.png"), np.zeros((2 * H, 2 * W, 3), np.uint8))  # twice the intrinsics' size
    assert heights(pair) == 2
    assert "the intrinsics are for another size of the frame" in capsys.readouterr().err
