"""A wheel, not only the source tree, must carry the shipped weights to where riskland looks,
and the unit and example configuration that install-service lays out."""

import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

from riskland import perception

ROOT = Path(__file__).resolve().parents[1]


def test_the_wheel_installs_the_weights_where_riskland_looks_for_them(tmp_path: Path) -> None:
    src = tmp_path / "src"
    src.mkdir()
    for name in ("pyproject.toml", "README.md"):
        shutil.copy(ROOT / name, src / name)
    for folder in ("service", "models"):
        shutil.copytree(ROOT / folder, src / folder, ignore=shutil.ignore_patterns("__pycache__", "*.egg-info"))
    subprocess.run([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "-w", str(tmp_path / "dist"), str(src)], check=True)
    (wheel,) = (tmp_path / "dist").glob("riskland-*.whl")
    names = zipfile.ZipFile(wheel).namelist()
    installed_dir = perception._MODEL_DIRS[1].relative_to(sys.prefix).as_posix()
    for model in ("riskland-unet.onnx", "riskland-unet.pt", "MODEL_CARD.md"):
        assert any(n.endswith(f".data/data/{installed_dir}/{model}") for n in names), model
    for deployed in ("riskland/daemon/deploy/riskland.service", "riskland/daemon/deploy/riskland.toml", "riskland/daemon/deploy/riskland-qgc-actions.json"):  # what install-service lays out
        assert deployed in names, deployed
    assert perception.SHIPPED_MODEL.name == "riskland-unet.onnx"
    assert perception.SHIPPED_MODEL.parent in perception._MODEL_DIRS
