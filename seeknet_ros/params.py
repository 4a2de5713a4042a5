"""ROS parameters declared from a core config dataclass, and read back into one.

The dataclass is the single definition: each field becomes a parameter of the same name with
its help string as the description; nested dataclasses become dotted names (``lidar.beams``).
Tuples/lists of numbers become arrays; ``None`` defaults are declared as empty strings.
"""

from __future__ import annotations

import dataclasses
import typing
from collections.abc import Callable
from typing import Any, TypeVar

from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from rclpy.exceptions import InvalidParameterTypeException
from rclpy.node import Node
from rclpy.parameter import Parameter

from seeknet_core.config import ConfigError, from_dict

T = TypeVar("T")
# Parameters rclpy itself reads; they may appear in any node's parameter file.
_ROS_PARAMETERS = {"use_sim_time", "start_type_description_service"}


def _flatten(cls: type, instance: Any, prefix: str = "") -> list[tuple[str, Any, str, bool]]:
    """(dotted name, ROS default, help, is_float) per leaf field."""
    rows = []
    hints = typing.get_type_hints(cls)
    for f in dataclasses.fields(cls):
        value = getattr(instance, f.name)
        hint = hints[f.name]
        if dataclasses.is_dataclass(hint):
            rows += _flatten(hint, value, prefix + f.name + ".")
            continue
        if isinstance(value, tuple):
            value = list(value)
        if value is None:
            value = ""
        elif hasattr(value, "__fspath__"):
            value = str(value)
        is_float = hint is float or hint == (float | None)
        rows.append((prefix + f.name, value, str(f.metadata.get("help", "")), is_float))
    return rows


def declare_config(node: Node, cls: type[T], defaults: T | None = None) -> None:
    """Declare one ROS parameter per (nested) field of ``cls``, with its help as description.

    Float fields accept integers too (``real_time_factor: 2`` in a parameter file): they are
    declared with dynamic typing and ``read_config`` validates and converts the value.
    """
    defaults = defaults if defaults is not None else cls()
    for name, value, help_text, is_float in _flatten(cls, defaults):
        descriptor = ParameterDescriptor(description=help_text, dynamic_typing=is_float)
        try:
            node.declare_parameter(name, value, descriptor)
        except InvalidParameterTypeException as exc:  # a parameter file's value of another type
            raise ConfigError(f"{name}: expected {type(value).__name__}, got {exc}") from exc
    # rclpy has no public list of a node's overrides (its --params-file values)
    unknown = sorted(
        name
        for name in set(node._parameter_overrides) - _ROS_PARAMETERS
        if not node.has_parameter(name) and not name.startswith("qos_overrides.")
    )
    if unknown:  # a misspelt name in a parameter file would otherwise be ignored silently
        node.get_logger().warning(
            f"ignoring parameters this node does not have: {', '.join(unknown)} "
            "(see its parameter list: config/*.yaml)"
        )


def read_config(node: Node, cls: type[T], changes: dict[str, Any] | None = None) -> T:
    """Read the declared parameters back into a validated ``cls`` (raises ConfigError), with
    the values in ``changes`` (dotted name -> value) instead of the current ones."""
    defaults = cls()
    changes = changes or {}
    data: dict[str, Any] = {}
    for name, default, _, _ in _flatten(cls, defaults):
        value = changes[name] if name in changes else node.get_parameter(name).value
        if value == "" and default == "":
            value = None if _default_is_none(cls, name) else ""
        if isinstance(value, (list, tuple)) or type(value).__name__ == "array":
            value = list(value)
        cursor = data
        *parents, leaf = name.split(".")
        for parent in parents:
            cursor = cursor.setdefault(parent, {})
        cursor[leaf] = value
    return from_dict(cls, data)


def _default_is_none(cls: type, dotted: str) -> bool:
    instance: Any = cls()
    for part in dotted.split("."):
        instance = getattr(instance, part)
    return instance is None


def guard_config_changes(node: Node, cls: type, settable: Callable[[], bool], when: str) -> None:
    """Refuse a run-time change of ``cls``'s parameters that is invalid, or that comes while
    the node cannot take it (``settable()`` false; ``when`` says when it can), instead of
    accepting a value that the running node never reads. Other parameters pass."""
    names = {name for name, *_ in _flatten(cls, cls())}

    def check(parameters: list[Parameter]) -> SetParametersResult:
        ours = {p.name: p.value for p in parameters if p.name in names}
        if not ours:
            return SetParametersResult(successful=True)
        if not settable():
            return SetParametersResult(successful=False, reason=f"{', '.join(ours)}: {when}")
        try:
            read_config(node, cls, ours)
        except (ConfigError, ValueError) as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    node.add_on_set_parameters_callback(check)
