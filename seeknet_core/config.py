"""Frozen-dataclass configuration: one definition, filled from YAML, CLI flags or ROS parameters.

Every component keeps its settings in a frozen ``@dataclass`` whose fields carry a help string
and a unit in ``field(metadata={"help": ...})``. This module turns plain mappings (parsed YAML,
ROS parameter dicts) into those dataclasses and reports the first bad field by its dotted path,
e.g. ``lidar.beams: expected int, got 'many'``.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import json
import math
import types
import typing
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any, TypeVar

import yaml

from seeknet_core.errors import UserError

T = TypeVar("T")


class ConfigError(UserError, ValueError):
    """A configuration value is missing, unknown or of the wrong type; the message names it."""


def help_field(default: Any, help: str, **kwargs: Any) -> Any:
    """A dataclass field with a help string (shown by CLIs and as ROS parameter descriptions)."""
    if isinstance(default, (list, dict, set)):
        value = default
        return dataclasses.field(
            default_factory=lambda: type(value)(value), metadata={"help": help}, **kwargs
        )
    if dataclasses.is_dataclass(default) and not isinstance(default, type):
        value = default
        return dataclasses.field(default_factory=lambda: value, metadata={"help": help}, **kwargs)
    return dataclasses.field(default=default, metadata={"help": help}, **kwargs)


def field_help(cls: type, name: str) -> str:
    """The help string of field ``name`` of dataclass ``cls`` ('' if none)."""
    for f in dataclasses.fields(cls):
        if f.name == name:
            return str(f.metadata.get("help", ""))
    raise KeyError(name)


def _coerce(value: Any, annotation: Any, path: str) -> Any:
    origin = typing.get_origin(annotation)
    args = typing.get_args(annotation)
    if annotation is Any:
        return value
    if origin in (typing.Union, types.UnionType):
        if value is None and type(None) in args:
            return None
        errors = []
        for arg in args:
            if arg is type(None):
                continue
            try:
                return _coerce(value, arg, path)
            except ConfigError as exc:
                errors.append(str(exc))
        raise ConfigError(errors[0] if errors else f"{path}: unexpected value {value!r}")
    if origin is typing.Literal:
        if value not in args:
            raise ConfigError(f"{path}: expected one of {list(args)}, got {value!r}")
        return value
    if dataclasses.is_dataclass(annotation):
        if isinstance(value, annotation):
            return value
        if not isinstance(value, Mapping):
            raise ConfigError(f"{path}: expected a mapping, got {value!r}")
        return from_dict(annotation, value, _prefix=path + ".")
    if origin in (tuple, list):
        if isinstance(value, (str, bytes)) or not isinstance(value, (list, tuple)):
            raise ConfigError(f"{path}: expected a list, got {value!r}")
        if origin is tuple and args and args[-1] is not Ellipsis:
            if len(value) != len(args):
                raise ConfigError(f"{path}: expected {len(args)} values, got {len(value)}")
            items = [
                _coerce(v, a, f"{path}[{i}]")
                for i, (v, a) in enumerate(zip(value, args, strict=True))
            ]
        else:
            item_type = args[0] if args else Any
            items = [_coerce(v, item_type, f"{path}[{i}]") for i, v in enumerate(value)]
        return tuple(items) if origin is tuple else items
    if origin is dict:
        if not isinstance(value, Mapping):
            raise ConfigError(f"{path}: expected a mapping, got {value!r}")
        key_type, value_type = args if args else (Any, Any)
        return {
            _coerce(k, key_type, f"{path}.{k}"): _coerce(v, value_type, f"{path}.{k}")
            for k, v in value.items()
        }
    if annotation is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{path}: expected true or false, got {value!r}")
        return value
    if annotation is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{path}: expected an integer, got {value!r}")
        return value
    if annotation is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{path}: expected a number, got {value!r}")
        if not math.isfinite(float(value)):
            raise ConfigError(f"{path}: expected a finite number, got {value!r}")
        return float(value)
    if annotation is str:
        if not isinstance(value, str):
            raise ConfigError(f"{path}: expected a string, got {value!r}")
        return value
    if annotation is Path:
        if not isinstance(value, (str, Path)):
            raise ConfigError(f"{path}: expected a path, got {value!r}")
        return Path(value)
    return value


def from_dict(cls: type[T], data: Mapping[str, Any] | None, _prefix: str = "") -> T:
    """Build dataclass ``cls`` from a mapping, validating types; unknown keys are errors.

    Raises:
        ConfigError: naming the dotted path of the first bad field.
    """
    data = dict(data or {})
    hints = typing.get_type_hints(cls)
    known = {f.name for f in dataclasses.fields(cls) if f.init}
    unknown = sorted(set(data) - known)
    if unknown:
        raise ConfigError(
            f"{_prefix}{unknown[0]}: unknown field (known: {', '.join(sorted(known))})"
        )
    kwargs = {name: _coerce(value, hints[name], _prefix + name) for name, value in data.items()}
    try:
        instance = cls(**kwargs)
    except (TypeError, ValueError) as exc:
        if isinstance(exc, ConfigError):
            raise
        raise ConfigError(f"{_prefix.rstrip('.') or cls.__name__}: {exc}") from exc
    return instance


def load_yaml(path: str | Path) -> dict[str, Any]:
    """Parse a YAML file into a mapping, with a clear error for a missing or malformed file."""
    path = Path(path)
    if path.is_dir():
        raise ConfigError(f"{path}: is a directory, expected a YAML file")
    if not path.is_file():
        raise ConfigError(f"{path}: no such file")
    try:
        data = yaml.safe_load(path.read_text())
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{path}: not a text (YAML) file") from exc
    except yaml.YAMLError as exc:
        raise ConfigError(f"{path}: invalid YAML: {exc}") from exc
    if data is None:
        return {}
    if not isinstance(data, dict):
        kind = type(data).__name__
        raise ConfigError(f"{path}: expected a mapping at the top level, got {kind}")
    return data


@contextlib.contextmanager
def errors_naming(path: str | Path | None, plain_mapping: bool = True) -> Iterator[None]:
    """Prefix a ConfigError raised inside with the config file it came from (when there is
    one); for a command that takes a ``plain_mapping`` of fields, say so when that file is a
    ROS parameter file."""
    try:
        yield
    except ConfigError as exc:
        if not path or str(exc).startswith(str(path)):
            raise
        hint = ""
        text = Path(path).read_text(errors="replace") if Path(path).is_file() else ""
        if plain_mapping and "ros__parameters" in text:
            hint = " (a ROS parameter file, for the node; --config takes a plain mapping)"
        raise ConfigError(f"{path}: {exc}{hint}") from exc


def load_json_object(path: str | Path, what: str) -> dict[str, Any]:
    """A JSON file holding an object, or a UserError saying why it is not ``what`` (e.g.
    "an eval-policy results file")."""
    path = Path(path)
    if not path.is_file():
        raise UserError(f"{path}: no such file ({what})")
    try:
        data = json.loads(path.read_text())
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise UserError(f"{path}: not a JSON file ({what}): {exc}") from exc
    if not isinstance(data, dict):
        raise UserError(f"{path}: expected a JSON object ({what})")
    return data


def to_dict(instance: Any) -> dict[str, Any]:
    """A dataclass as plain YAML-safe data (tuples become lists, paths strings)."""

    def plain(value: Any) -> Any:
        if dataclasses.is_dataclass(value) and not isinstance(value, type):
            return {f.name: plain(getattr(value, f.name)) for f in dataclasses.fields(value)}
        if isinstance(value, (list, tuple)):
            return [plain(v) for v in value]
        if isinstance(value, dict):
            return {k: plain(v) for k, v in value.items()}
        if isinstance(value, Path):
            return str(value)
        return value

    return plain(instance)


# -- argparse types: a bad command-line value is a usage error naming the flag ---------------


def non_negative_int(text: str) -> int:
    """An integer >= 0 (seeds, counts where 0 means "all" or "none")."""
    value = int(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {value}")
    return value


def positive_int(text: str) -> int:
    """An integer >= 1."""
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {value}")
    return value


def positive_float(text: str) -> float:
    """A finite number > 0 (durations, scales)."""
    value = float(text)
    if not (math.isfinite(value) and value > 0.0):
        raise argparse.ArgumentTypeError(f"must be a finite number > 0, got {text}")
    return value


def unit_interval(text: str) -> float:
    """A number in [0, 1] (thresholds, fractions)."""
    value = float(text)
    if not 0.0 <= value <= 1.0:  # NaN fails too
        raise argparse.ArgumentTypeError(f"must be in [0, 1], got {text}")
    return value
