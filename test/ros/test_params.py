"""ROS parameters declared from a config dataclass and read back, validated."""

from dataclasses import dataclass

import pytest
from rclpy.node import Node
from rclpy.parameter import Parameter

from seeknet_core.config import ConfigError, help_field
from seeknet_ros.params import declare_config, read_config


@dataclass(frozen=True)
class Inner:
    beams: int = help_field(512, "number of beams")


@dataclass(frozen=True)
class Settings:
    rate: float = help_field(10.0, "publish rate, Hz")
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
