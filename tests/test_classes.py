from pathlib import Path

import numpy as np
import pytest

from riskland.errors import ConfigError
from riskland.perception.classes import NO_GROUND, Cls, class_name, load_risk_table, risk_lut
from riskland.risk.memory import UNKNOWN


def test_the_default_table_rates_every_class_and_people_and_vehicles_critical() -> None:
    table = load_risk_table()
    assert set(table) == set(Cls)
    assert table[Cls.PERSON] == table[Cls.VEHICLE] == table[Cls.BIKE] == 4
    assert table[Cls.GRASS] == 0
    assert min(table[Cls.TREE], table[Cls.BUILDING], table[Cls.WATER], table[Cls.UNKNOWN]) >= 3


def test_the_lookup_maps_no_ground_to_unknown() -> None:
    lut = risk_lut(load_risk_table())
    labels = np.array([[Cls.GRASS, Cls.PERSON, NO_GROUND]], np.uint8)
    assert lut[labels].tolist() == [[0, 4, UNKNOWN]]


def test_a_user_table_overrides_the_levels(tmp_path: Path) -> None:
    text = Path(load_risk_table.__code__.co_filename).with_name("risk_table.toml").read_text().replace("paved = 2", "paved = 1")
    (tmp_path / "mine.toml").write_text(text)
    assert load_risk_table(tmp_path / "mine.toml")[Cls.PAVED] == 1


@pytest.mark.parametrize(
    "text, message",
    [("grass = 0\n", "no risk level given"), ("lawn = 0\n", "lawn: unknown class"), ("grass = 9\n", "grass: risk level must be an integer 0..4")],
)
def test_a_bad_table_names_the_class(tmp_path: Path, text: str, message: str) -> None:
    (tmp_path / "t.toml").write_text(text)
    with pytest.raises(ConfigError, match=message):
        load_risk_table(tmp_path / "t.toml")


def test_class_names_are_the_risk_tables_and_off_the_map_is_no_ground() -> None:
    assert [class_name(int(c)) for c in (Cls.TREE, Cls.PERSON, Cls.BUILDING)] == ["tree", "person", "building"]
    assert class_name(NO_GROUND) == "no ground" and class_name(200) == "id 200"
