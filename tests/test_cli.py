import json
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

from riskland.cli import main
from riskland.config import Config, config_from_dict
from riskland.control.lander import mermaid_diagram
from riskland.risk.pipeline import STAGES
from riskland.bench.e2e import free_udp_port

ROOT = Path(__file__).resolve().parents[1]


def test_bench_json_reports_every_stage(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["bench", "--json", "--frames", "200", "--landings", "1"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["segment_ms_median"] > 0
    assert set(report["segmentation"]["network_ms_per_frame_by_batch"]) == {"1", "4", "8"}
    emulation = report["emulation"]
    assert emulation["landings"] == 1 and emulation["wall_s_per_landing"] > 0
    assert emulation["landings_per_min"] == pytest.approx(60 / emulation["wall_s_per_landing"], rel=0.05)
    assert emulation["camera_frames_per_s"] > 0 and emulation["real_time_factor"] > 0
    for stage in STAGES:
        assert 0 < report[stage]["median_ms"] <= report[stage]["p95_ms"]
    assert report["core_total_ms_median"] >= max(report[s]["median_ms"] for s in STAGES)
    assert report["frames"] == 200 and report["resolution_px"] == [640, 360]
    heights = report["heights"]
    assert 0 < heights["render_2_5d_ms_median"] <= heights["render_2_5d_ms_p95"]
    assert 0 < heights["height_cue_ms_median"] <= heights["height_cue_ms_p95"]
    # Every other frame estimates in flight, the frames between only keep theirs: under one estimate a frame.
    assert 0 < heights["height_cue_ms_per_frame_in_flight"] < heights["height_cue_ms_p95"]
    assert 0 < heights["height_known_share_median"] <= 1  # the bench's path gives the cue a baseline
    odometry = report["odometry"]
    assert 0 < odometry["odometry_ms_median"] <= odometry["odometry_ms_p95"]
    assert odometry["ok_share"] > 0.9 and odometry["flown_m"] > 10 and 0 <= odometry["drift_pct"] < 2.0


def test_bench_refuses_too_few_frames(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["bench", "--frames", "5"]) == 2
    assert "--frames" in capsys.readouterr().err


def test_config_prints_loadable_defaults(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["config"]) == 0
    assert config_from_dict(tomllib.loads(capsys.readouterr().out)) == Config()


def test_config_check_names_the_bad_key(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "site.toml"
    bad.write_text("[stabilizer]\nconsistency_steps = -1\n")
    assert main(["config", "--check", str(bad)]) == 2
    assert "stabilizer.consistency_steps" in capsys.readouterr().err


def test_the_console_script_is_installed() -> None:
    result = subprocess.run([Path(sys.executable).with_name("riskland"), "states"], capture_output=True, text=True, check=True)
    assert result.stdout.strip() == mermaid_diagram()


def test_the_docs_show_the_state_machine_as_it_is() -> None:
    assert mermaid_diagram() in (ROOT / "docs" / "method.md").read_text()


def test_serve_with_no_autopilot_is_a_clear_error(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    config = tmp_path / "site.toml"
    config.write_text(f'[link]\nurl = "udpin://127.0.0.1:{free_udp_port()}"\nconnect_timeout_s = 0.5\n[log]\ndir = "{tmp_path / "logs"}"\n')
    assert main(["serve", "--config", str(config)]) == 2
    assert "no autopilot HEARTBEAT on udpin://127.0.0.1:" in capsys.readouterr().err
    logs = list((tmp_path / "logs").glob("flight-*.jsonl"))
    assert len(logs) == 1 and '"what":"stopped"' in logs[0].read_text()  # the log is closed properly


@pytest.mark.parametrize(
    "toml, words",
    [
        ('[link]\nurl = "udp://:14540"\n', "link.url: 'udp://:14540' is not"),
        ('[camera]\nscene = "nowhere/scene.toml"\n', "nowhere/scene.toml"),
        ('[perception]\nmodel = "missing.onnx"\n', "missing.onnx: no such model file"),
        ("[link]\nurll = 1\n", "link.urll: unknown key"),
    ],
)
def test_serve_refuses_a_bad_configuration_before_it_connects(tmp_path: Path, capsys: pytest.CaptureFixture[str], toml: str, words: str) -> None:
    config = tmp_path / "site.toml"
    config.write_text(toml + f'[log]\ndir = "{tmp_path / "logs"}"\n')
    assert main(["serve", "--config", str(config)]) == 2
    assert words in capsys.readouterr().err



def test_serve_refuses_a_log_folder_it_cannot_write(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    (tmp_path / "taken").write_text("a file, not a folder")
    config = tmp_path / "site.toml"
    config.write_text(f'[log]\ndir = "{tmp_path / "taken" / "logs"}"\n')
    assert main(["serve", "--config", str(config)]) == 2
    assert "log.dir: cannot write the flight log in" in capsys.readouterr().err


def test_serve_stops_at_once_on_sigterm_while_it_waits_for_the_autopilot(tmp_path: Path) -> None:
    import signal
    import time

    config = tmp_path / "site.toml"
    config.write_text(f'[link]\nurl = "udpin://127.0.0.1:{free_udp_port()}"\nconnect_timeout_s = 60\n[log]\ndir = "{tmp_path / "logs"}"\n')
    proc = subprocess.Popen([sys.executable, "-m", "riskland.cli", "serve", "--config", str(config)], stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 30
    while "connecting to the autopilot" not in (line := proc.stderr.readline()):
        assert line and time.monotonic() < deadline, "serve never started connecting"
    t = time.monotonic()
    proc.send_signal(signal.SIGTERM)
    assert proc.wait(timeout=10) == 0 and time.monotonic() - t < 5
    proc.stderr.close()


def test_the_cli_reference_page_is_the_parsers_own_help() -> None:
    from riskland.cli.reference import markdown

    page = (ROOT / "docs" / "cli.md").read_text(encoding="utf-8")
    assert page == markdown(), "docs/cli.md is stale: run `python -m riskland.cli.reference > docs/cli.md`"
    for command in ("serve", "trials", "bench", "install-service"):
        assert f"## `riskland {command}`" in page
