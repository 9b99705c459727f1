import tomllib
from pathlib import Path

import pytest

from riskland.config import Config, config_from_dict, defaults_toml, load_config
from riskland.errors import ConfigError


def test_no_file_gives_the_defaults() -> None:
    assert load_config(None) == Config()


def test_the_documented_defaults_load_back_as_the_defaults(tmp_path: Path) -> None:
    path = tmp_path / "defaults.toml"
    path.write_text(defaults_toml())
    assert load_config(path) == Config()
    assert "# α: weight of the expanded risk" in defaults_toml()


def test_a_partial_file_overrides_only_what_it_names(tmp_path: Path) -> None:
    path = tmp_path / "c.toml"
    path.write_text("[selection]\nalpha = 2\n[lander]\nno_spot_policy = 'climb'\n")
    config = load_config(path)
    assert config.selection.alpha == 2.0 and isinstance(config.selection.alpha, float)
    assert config.lander.no_spot_policy == "climb"
    assert config.stabilizer == Config().stabilizer


@pytest.mark.parametrize(
    "data, key, words",
    [
        ({"selection": {"alpah": 1.0}}, "selection.alpah", "unknown key"),
        ({"selecton": {}}, "selecton", "unknown key"),
        ({"stabilizer": {"window": 0}}, "stabilizer.window", "≥ 1"),
        ({"stabilizer": {"window": 2.5}}, "stabilizer.window", "integer"),
        ({"stabilizer": {"tau_m": 0}}, "stabilizer.tau_m", "> 0"),
        ({"camera": {"hfov_deg": 200}}, "camera.hfov_deg", "≤ 170"),
        ({"camera": {"mount": "wing"}}, "camera.mount", "one of body, gimbal"),
        ({"control": {"horizontal_kp": "fast"}}, "control.horizontal_kp", "number"),
        ({"control": {"horizontal_kp": float("nan")}}, "control.horizontal_kp", "finite"),
        ({"control": {"horizontal_kp": True}}, "control.horizontal_kp", "float"),
        ({"memory": 5}, "memory", "table"),
        ({"lander": {"ceiling_m": 1.0}}, "lander.ceiling_m", "final_altitude_m"),
        ({"triggers": {"accept_system_ids": 255}}, "triggers.accept_system_ids", "array"),
        ({"triggers": {"accept_system_ids": [255, 0]}}, "triggers.accept_system_ids[1]", "≥ 1"),
        ({"triggers": {"accept_system_ids": [255, "gcs"]}}, "triggers.accept_system_ids[1]", "integer"),
        ({"camera": {"origin_ne_m": [1.0]}}, "camera.origin_ne_m", "2 values"),
        ({"camera": {"source": "usb"}}, "camera.source", "one of scene, device, file, rtsp, gstreamer"),
        ({"camera": {"source": "device"}}, "camera.uri", "needs the device"),
        ({"camera": {"source": "file", "uri": "a.mp4"}, "perception": {"segmenter": "oracle"}}, "perception.segmenter", "real camera"),
        ({"link": {"component_id": 195}}, "link.setpoint_component_id", "differ"),
        ({"triggers": {"signing_key": "beef"}}, "triggers.signing_key", "64 hex digits"),
        ({"triggers": {"statustext_regex": "(unclosed"}}, "triggers.statustext_regex", "regular expression"),
        ({"vehicle": {"min_thrust": 0.95}}, "vehicle.min_thrust", "below"),
    ],
)
def test_a_bad_value_is_refused_naming_the_key(data: dict, key: str, words: str) -> None:
    with pytest.raises(ConfigError) as err:
        config_from_dict(data, "site.toml")
    assert str(err.value).startswith(f"site.toml: {key}")
    assert words in str(err.value)


def test_arrays_load_as_tuples_of_their_element_type() -> None:
    config = config_from_dict({"triggers": {"accept_system_ids": [255, 10]}, "camera": {"origin_ne_m": [12, -3.5]}})
    assert config.triggers.accept_system_ids == (255, 10)
    assert config.camera.origin_ne_m == (12.0, -3.5) and isinstance(config.camera.origin_ne_m[0], float)


def test_the_shipped_configurations_are_valid() -> None:
    root = Path(__file__).resolve().parents[1]
    paths = sorted((root / "sitl_configs").glob("*/*.toml")) + [root / "systemd" / "riskland.toml"]
    assert {p.parent.name for p in paths} >= {"ardupilot", "px4", "systemd"}
    for path in paths:
        load_config(path)


def test_a_file_that_is_not_toml_names_the_file(tmp_path: Path) -> None:
    path = tmp_path / "broken.toml"
    path.write_text("[selection\nalpha = 1")
    with pytest.raises(ConfigError, match="broken.toml: not valid TOML"):
        load_config(path)


def test_a_missing_file_names_the_file(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="nowhere.toml: cannot read config"):
        load_config(tmp_path / "nowhere.toml")


def test_every_default_is_inside_its_own_range() -> None:
    config_from_dict(tomllib.loads(defaults_toml()))


def test_the_docs_table_lists_every_key_as_the_schema_does() -> None:
    from riskland.config import reference_markdown

    page = (Path(__file__).resolve().parents[1] / "docs" / "configuration.md").read_text(encoding="utf-8")
    start, end = "<!-- config-table:start -->\n", "<!-- config-table:end -->"
    assert start in page and end in page, "docs/configuration.md lost its configuration table's markers"
    table = page[page.index(start) + len(start) : page.index(end)]
    assert table == reference_markdown(), "docs/configuration.md's table is stale: paste `riskland config --markdown` between its markers"


def test_units_come_from_the_key_names() -> None:
    from riskland.config import key_unit

    assert [key_unit(k) for k in ("max_climb_m_s", "ceiling_m", "open_timeout_s", "warm_rate_hz", "hfov_deg", "beta_per_m", "alpha")] == ["m/s", "m", "s", "Hz", "°", "1/m", ""]
