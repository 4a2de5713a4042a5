"""ROS parameters declared from a config dataclass and read back, validated."""

from dataclasses import dataclass

import pytest
from rclpy.node import Node
from rclpy.parameter import Parameter

from seeknet_core.config import ConfigError, help_field
from seeknet_ros.params import declare_config, guard_config_changes, read_config


@dataclass(frozen=True)
class Inner:
    beams: int = help_field(512, "number of beams")


@dataclass(frozen=True)
class Settings:
    rate: float = help_field(10.0, "publish rate, Hz")

    def __post_init__(self) -> None:
        if self.rate <= 0.0:
            raise ConfigError(f"rate must be > 0, got {self.rate}")

    checkpoint: str | None = help_field(None, "model file; none = built-in")
    size: tuple[int, int] = help_field((320, 240), "pixels")
    inner: Inner = help_field(Inner(), "nested")


def make_node(ros_context, overrides):
    return Node(
        "params_probe",
        context=ros_context,
        parameter_overrides=[Parameter(name, value=value) for name, value in overrides.items()],
    )


def test_declared_with_descriptions_and_read_back(ros_context):
    node = make_node(ros_context, {"inner.beams": 360, "size": [64, 48]})
    try:
        declare_config(node, Settings)
        assert node.describe_parameter("rate").description == "publish rate, Hz"
        assert read_config(node, Settings) == Settings(size=(64, 48), inner=Inner(beams=360))
    finally:
        node.destroy_node()


def test_float_fields_accept_integers(ros_context):
    node = make_node(ros_context, {"rate": 2})
    try:
        declare_config(node, Settings)
        config = read_config(node, Settings)
        assert config.rate == 2.0 and isinstance(config.rate, float)
    finally:
        node.destroy_node()


def test_wrong_type_is_a_config_error_naming_the_field(ros_context):
    node = make_node(ros_context, {"rate": "fast"})
    try:
        declare_config(node, Settings)
        with pytest.raises(ConfigError, match="rate: expected a number"):
            read_config(node, Settings)
    finally:
        node.destroy_node()


def test_run_time_changes_are_validated_and_refused_when_not_read(ros_context):
    node = make_node(ros_context, {})
    settable = [True]
    try:
        declare_config(node, Settings)
        guard_config_changes(node, Settings, lambda: settable[0], "restart to change it")
        assert node.set_parameters([Parameter("inner.beams", value=90)])[0].successful
        assert read_config(node, Settings).inner.beams == 90
        refused = node.set_parameters([Parameter("rate", value=-1.0)])[0]
        assert not refused.successful and "rate must be > 0" in refused.reason
        assert node.get_parameter("rate").value == 10.0  # the old value stays
        settable[0] = False  # e.g. a configured lifecycle node
        refused = node.set_parameters([Parameter("rate", value=5.0)])[0]
        assert not refused.successful and refused.reason == "rate: restart to change it"
        node.declare_parameter("unrelated", 1)
        assert node.set_parameters([Parameter("unrelated", value=2)])[0].successful
    finally:
        node.destroy_node()


def test_a_value_of_another_type_is_a_config_error_and_unknown_names_are_logged(ros_context):
    node = make_node(ros_context, {"inner.beams": "many"})
    try:
        with pytest.raises(ConfigError, match=r"inner\.beams"):
            declare_config(node, Settings)
    finally:
        node.destroy_node()
    node = make_node(ros_context, {"rat": 5.0, "use_sim_time": False})  # "rate", misspelt
    warnings = []
    try:
        node.get_logger().warning = lambda message, **_: warnings.append(message)
        declare_config(node, Settings)
        assert len(warnings) == 1 and "does not have: rat " in warnings[0]
    finally:
        node.destroy_node()
