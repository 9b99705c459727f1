import math
from pathlib import Path

import cv2
import numpy as np
import pytest

from riskland.emulation.scene import Scene, SceneError, load_scene, metres_per_pixel_from_altitude
from riskland.perception.classes import NO_GROUND, Cls
from riskland.emulation.synthetic import SyntheticSpec, generate_scene


def _write(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


@pytest.fixture
def image_file(tmp_path: Path) -> Path:
    path = tmp_path / "ground.png"
    cv2.imwrite(str(path), np.full((90, 160, 3), 120, np.uint8))
    return path


def test_scale_from_metres_per_pixel(tmp_path: Path, image_file: Path) -> None:
    scene = load_scene(_write(tmp_path / "s.toml", 'background = "ground.png"\nmetres_per_pixel = 0.05\n'))
    assert scene.metres_per_pixel == 0.05
    assert scene.extent_m == pytest.approx((4.5, 8.0))
    assert scene.name == "s"


def test_scale_from_video_altitude_and_hfov_as_viva_safeland(tmp_path: Path, image_file: Path) -> None:
    scene = load_scene(_write(tmp_path / "s.toml", 'background = "ground.png"\naltitude_m = 40\nhfov_deg = 82.1\n'))
    assert scene.metres_per_pixel == pytest.approx(2 * 40 * math.tan(math.radians(41.05)) / 160)


def test_scale_from_a_dji_srt(tmp_path: Path, image_file: Path) -> None:
    _write(tmp_path / "DJI_0001.SRT", "1\n00:00:00,000 --> 00:00:00,033\n<font size=\"28\">FrameCnt: 1 [iso : 100] [latitude: 19.0] [rel_alt: 52.300 abs_alt: 2300.1]</font>\n")
    scene = load_scene(_write(tmp_path / "s.toml", 'background = "ground.png"\nsrt = "DJI_0001.SRT"\n'))
    assert scene.metres_per_pixel == pytest.approx(metres_per_pixel_from_altitude(52.3, 160, 82.1))


@pytest.mark.parametrize(
    "manifest, message",
    [
        ('background = "ground.png"\n', "scale missing"),
        ('background = "ground.png"\nmetres_per_pixel = 0.1\naltitude_m = 30\n', "given 2 ways"),
        ('background = "ground.png"\nmetres_per_pixel = -1\n', "metres_per_pixel: must be a number > 0"),
        ('background = "nowhere.png"\nmetres_per_pixel = 0.1\n', "background: no such file"),
        ('metres_per_pixel = 0.1\n', "background: missing"),
        ('background = "ground.png"\nmetres_per_pixel = 0.1\nlables = "x.png"\n', "lables: unknown key"),
        ('background = "ground.png"\nsrt = "nowhere.SRT"\n', "srt: no such file"),
        ('background = "ground.png"\nmetres_per_pixel = 0.1\nlabels = "ground.png"\n', "single-channel"),
        ("background = [", "not valid TOML"),
    ],
)
def test_a_bad_manifest_is_a_clear_error(tmp_path: Path, image_file: Path, manifest: str, message: str) -> None:
    path = _write(tmp_path / "bad.toml", manifest)
    with pytest.raises(SceneError, match="bad.toml") as err:
        load_scene(path)
    assert message in str(err.value)


@pytest.mark.parametrize("encoding", ["", 'labels_encoding = "ynet"\n'])
def test_labels_of_the_wrong_size_are_refused_naming_the_manifest_and_the_key(tmp_path: Path, image_file: Path, encoding: str) -> None:
    cv2.imwrite(str(tmp_path / "labels.png"), np.zeros((10, 10), np.uint8))
    with pytest.raises(SceneError, match=r"s\.toml: labels: .*labels\.png is 10×10 px, the background 160×90 px"):
        load_scene(_write(tmp_path / "s.toml", 'background = "ground.png"\nmetres_per_pixel = 0.1\nlabels = "labels.png"\n' + encoding))


def test_labels_in_a_datasets_encoding_are_mapped_at_load(tmp_path: Path, image_file: Path) -> None:
    """Y-Net's ids 0-5 (unlabelled, pavement, road, structure, terrain, tree) become riskland's
    classes as the scene loads; unlabelled ground is unknown, never safe."""
    ynet = np.zeros((90, 160), np.uint8)
    for source_id in range(6):
        ynet[:, source_id * 20 : (source_id + 1) * 20] = source_id
    ynet[:, 120:] = 9  # an id Y-Net does not define
    cv2.imwrite(str(tmp_path / "map.png"), ynet)
    scene = load_scene(_write(tmp_path / "s.toml", 'background = "ground.png"\nmetres_per_pixel = 0.1\nlabels = "map.png"\nlabels_encoding = "ynet"\n'))
    assert scene.labels is not None and scene.labels.shape == (90, 160)
    expected = [Cls.UNKNOWN, Cls.SIDEWALK, Cls.PAVED, Cls.BUILDING, Cls.SOIL, Cls.TREE, Cls.UNKNOWN]
    assert [int(scene.labels[0, c]) for c in (0, 20, 40, 60, 80, 100, 130)] == [int(c) for c in expected]


def test_labels_in_riskland_ids_are_read_as_they_are(tmp_path: Path, image_file: Path) -> None:
    ids = np.full((90, 160), int(Cls.GRASS), np.uint8)
    ids[:, :10] = NO_GROUND
    cv2.imwrite(str(tmp_path / "labels.png"), ids)
    for extra in ("", 'labels_encoding = "riskland"\n'):
        scene = load_scene(_write(tmp_path / "s.toml", 'background = "ground.png"\nmetres_per_pixel = 0.1\nlabels = "labels.png"\n' + extra))
        assert scene.labels is not None and np.array_equal(scene.labels, ids)


@pytest.mark.parametrize(
    ("lines", "message"),
    [
        ('labels = "map.png"\nlabels_encoding = "ynett"\n', "labels_encoding: unknown encoding 'ynett' (known: "),
        ('labels = "map.png"\nlabels_encoding = 3\n', "labels_encoding: unknown encoding 3"),
        ('labels_encoding = "ynet"\n', "labels_encoding: given without labels"),
        ('labels = "colour.png"\nlabels_encoding = "ynet"\n', "labels: "),
    ],
)
def test_a_bad_labels_encoding_is_a_named_error(tmp_path: Path, image_file: Path, lines: str, message: str) -> None:
    cv2.imwrite(str(tmp_path / "map.png"), np.zeros((90, 160), np.uint8))
    cv2.imwrite(str(tmp_path / "colour.png"), np.zeros((90, 160, 3), np.uint8))  # not ids: a picture of them
    with pytest.raises(SceneError, match="s.toml") as err:
        load_scene(_write(tmp_path / "s.toml", 'background = "ground.png"\nmetres_per_pixel = 0.1\n' + lines))
    assert message in str(err.value)


def test_an_unreadable_video_is_a_clear_error(tmp_path: Path) -> None:
    (tmp_path / "clip.mp4").write_bytes(b"not a video at all")
    with pytest.raises(SceneError, match="clip.mp4: cannot read video"):
        load_scene(_write(tmp_path / "s.toml", 'background = "clip.mp4"\naltitude_m = 40\n'))


def test_a_folder_without_a_manifest_says_so(tmp_path: Path) -> None:
    with pytest.raises(SceneError, match="folder has no scene.toml"):
        load_scene(tmp_path)
    with pytest.raises(SceneError, match="no such scene manifest"):
        load_scene(tmp_path / "missing.toml")


def test_a_video_background_plays_in_time_and_static_shows_the_first_frame(tmp_path: Path) -> None:
    writer = cv2.VideoWriter(str(tmp_path / "clip.avi"), cv2.VideoWriter_fourcc(*"MJPG"), 10.0, (64, 48))
    for k in range(20):
        writer.write(np.full((48, 64, 3), 10 * k, np.uint8))
    writer.release()
    scene = load_scene(_write(tmp_path / "s.toml", 'background = "clip.avi"\naltitude_m = 40\n'))
    brightness = [float(scene.image_at(t).mean()) for t in (0.0, 0.5, 1.0, 1.9, 0.2)]
    assert brightness[0] == pytest.approx(0, abs=3)
    assert brightness[1] == pytest.approx(50, abs=3) and brightness[2] == pytest.approx(100, abs=3)
    assert brightness[3] == pytest.approx(190, abs=3) and brightness[4] == pytest.approx(20, abs=3)  # seeks back
    assert float(scene.static().image_at(1.5).mean()) == pytest.approx(0, abs=3)


def test_a_saved_scene_loads_back_the_same(tmp_path: Path) -> None:
    scene = generate_scene(3, SyntheticSpec(size_px=512, pedestrians=5, moving_cars=2, bikes=1, duration_s=5.0))
    loaded = load_scene(scene.save(tmp_path / "scene"))
    assert (loaded.background == scene.background).all()
    assert (loaded.labels == scene.labels).all()
    assert loaded.metres_per_pixel == scene.metres_per_pixel
    for t in (0.0, 2.5):
        a, b = scene.agents_at(t), loaded.agents_at(t)
        assert (a.boxes == b.boxes).all() and (a.classes == b.classes).all()


def test_scene_refuses_a_bad_scale() -> None:
    with pytest.raises(SceneError, match="metres_per_pixel"):
        Scene("x", np.zeros((4, 4, 3), np.uint8), 0.0)
