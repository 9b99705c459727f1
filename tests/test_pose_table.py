"""POSES.csv: the reader's records, its matching by file name, and the errors that name the
file, line and column at fault."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from riskland.camera.pose_table import PoseTableError, read_pose_table

HEADER = "image,east_m,north_m,up_m,qw,qx,qy,qz,yaw_deg,tilt_deg,focal_px,cx_px,cy_px"
# A nadir camera, its image's top to the north: 180° about east (camera x east, y south, z down).
NADIR = "0,1,0,0"


def table(tmp_path: Path, *rows: str, header: str = HEADER) -> Path:
    path = tmp_path / "poses.csv"
    path.write_text("\n".join((header, *rows)) + "\n")
    return path


def test_a_row_gives_its_intrinsics_rotation_and_centre(tmp_path: Path) -> None:
    poses = read_pose_table(table(tmp_path, f"A.jpg,1.5,-2,30,{NADIR},0,0,900,320,240", f"B.jpg,0,0,31,1,0,0,0,0,0,900,320,240"))
    a = poses.record("A.jpg")
    assert a.row == 2
    np.testing.assert_allclose(a.K, [[900, 0, 320], [0, 900, 240], [0, 0, 1]])
    np.testing.assert_allclose(a.R_world_from_camera, np.diag([1.0, -1.0, -1.0]), atol=1e-12)
    np.testing.assert_allclose(a.centre_m, [1.5, -2.0, 30.0])
    np.testing.assert_allclose(poses.record("B.jpg").R_world_from_camera, np.eye(3))


def test_images_match_by_file_name_in_any_folder_and_case(tmp_path: Path) -> None:
    poses = read_pose_table(table(tmp_path, f"DJI_0018.jpg,0,0,30,{NADIR},0,0,900,320,240"))
    assert poses.record("/some/where/DJI_0018.jpg").image == "DJI_0018.jpg"
    assert poses.record("DJI_0018.JPG").image == "DJI_0018.jpg"


def test_a_near_unit_quaternion_is_normalised_and_a_far_one_refused(tmp_path: Path) -> None:
    q = read_pose_table(table(tmp_path, "A.jpg,0,0,30,0,1.004,0,0,0,0,900,320,240")).record("A.jpg").quaternion_wxyz
    assert np.linalg.norm(q) == pytest.approx(1.0)
    with pytest.raises(PoseTableError, match=r"line 2, columns qw,qx,qy,qz: the quaternion's norm is 1\.2000"):
        read_pose_table(table(tmp_path, "A.jpg,0,0,30,0,1.2,0,0,0,0,900,320,240"))


@pytest.mark.parametrize(
    "rows, header, words",
    [
        (("A.jpg,0,0,30,0,1,0,0,900,320,240",), "image,east_m,north_m,up_m,qw,qx,qy,qz,focal_px,cx_px", "missing column cy_px"),
        (("A.jpg,0,0,30,0,1,0,0,0,0,900,320,240", "B.jpg,0,north,30,0,1,0,0,0,0,900,320,240"), HEADER, "line 3, column north_m: 'north' is not a number"),
        (("A.jpg,0,0,30,0,1,0,0,0,0,nan,320,240",), HEADER, "line 2, column focal_px: 'nan' is not finite"),
        (("A.jpg,0,0,30,0,1,0,0,0,0,-5,320,240",), HEADER, "line 2, column focal_px: must be > 0"),
        ((), HEADER, "no rows"),
    ],
)
def test_a_bad_table_names_the_line_and_column(tmp_path: Path, rows: tuple[str, ...], header: str, words: str) -> None:
    with pytest.raises(PoseTableError, match="poses.csv: .*" + words.replace("(", r"\(")):
        read_pose_table(table(tmp_path, *rows, header=header))


def test_an_image_not_in_the_table_is_named(tmp_path: Path) -> None:
    poses = read_pose_table(table(tmp_path, f"A.jpg,0,0,30,{NADIR},0,0,900,320,240"))
    with pytest.raises(PoseTableError, match=r"no row for image 'C\.jpg' \(the table has A\.jpg\)"):
        poses.record("frames/C.jpg")


def test_a_missing_file_is_named(tmp_path: Path) -> None:
    with pytest.raises(PoseTableError, match="nowhere.csv: cannot read pose table"):
        read_pose_table(tmp_path / "nowhere.csv")
