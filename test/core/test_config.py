"""Config dataclasses from YAML: types checked, bad fields named by their dotted path."""

from dataclasses import dataclass
from typing import Literal

import pytest

from seeknet_core.config import ConfigError, field_help, from_dict, help_field, load_yaml, to_dict


@dataclass(frozen=True)
class Inner:
    beams: int = help_field(512, "number of beams")
    fov: float = help_field(3.14, "radians")


@dataclass(frozen=True)
class Outer:
    name: str = help_field("a", "a name")
    mode: Literal["fast", "slow"] = help_field("fast", "speed mode")
    size: tuple[int, int] = help_field((320, 240), "pixels")
    scale: float | None = help_field(None, "optional factor")
    inner: Inner = help_field(Inner(), "nested section")


def test_defaults_and_round_trip():
    config = from_dict(Outer, {"inner": {"beams": 360}, "size": [64, 48], "scale": 2})
    assert config.inner == Inner(beams=360)
    assert config.size == (64, 48)
    assert config.scale == 2.0
    assert from_dict(Outer, to_dict(config)) == config
    assert field_help(Inner, "fov") == "radians"


@pytest.mark.parametrize(
    ("data", "message"),
    [
        ({"inner": {"beams": "many"}}, "inner.beams: expected an integer, got 'many'"),
        ({"inner": {"beam": 3}}, "inner.beam: unknown field"),
        ({"mode": "medium"}, "mode: expected one of ['fast', 'slow']"),
        ({"size": [1, 2, 3]}, "size: expected 2 values, got 3"),
        ({"inner": {"fov": float("nan")}}, "inner.fov: expected a finite number"),
        ({"inner": 5}, "inner: expected a mapping"),
        ({"name": True}, "name: expected a string"),
        ({"inner": {"beams": True}}, "inner.beams: expected an integer, got True"),
    ],
)
def test_errors_name_the_bad_field(data, message):
    with pytest.raises(ConfigError) as exc:
        from_dict(Outer, data)
    assert str(exc.value).startswith(message)


def test_load_yaml_errors(tmp_path):
    with pytest.raises(ConfigError, match="no such file"):
        load_yaml(tmp_path / "missing.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("a: [1, 2\n")
    with pytest.raises(ConfigError, match="invalid YAML"):
        load_yaml(bad)
    listing = tmp_path / "list.yaml"
    listing.write_text("- 1\n- 2\n")
    with pytest.raises(ConfigError, match="expected a mapping at the top level, got list"):
        load_yaml(listing)
