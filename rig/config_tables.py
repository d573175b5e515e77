"""Reading one TOML file and one of its tables: the one-line :class:`ConfigError`, a table onto a
frozen dataclass (unknown keys, missing keys, each value's type against the field's annotation)
and the file itself (size and nesting limits of :mod:`rig.config_limits`, and every way a file can
fail to read: missing, a directory, not readable, not UTF-8, TOML syntax). :mod:`rig.config`
builds the session's configuration from these and validates the values.
"""
from __future__ import annotations

import dataclasses
import tomllib
import types
import typing
from pathlib import Path
from typing import Any


class ConfigError(ValueError):
    """A configuration problem; the message is the one line shown to the user."""


def _type_ok(value: Any, annotation: Any) -> tuple[bool, Any]:
    """Check ``value`` against a field annotation; returns (ok, converted value)."""
    origin = typing.get_origin(annotation)
    if origin in (typing.Union, types.UnionType):
        for arg in typing.get_args(annotation):
            if arg is type(None):
                continue
            ok, conv = _type_ok(value, arg)
            if ok:
                return True, conv
        return False, value
    if origin is tuple:
        (item_type, *_rest) = typing.get_args(annotation)
        if not isinstance(value, list):
            return False, value
        out = []
        for item in value:
            ok, conv = _type_ok(item, item_type)
            if not ok:
                return False, value
            out.append(conv)
        return True, tuple(out)
    if annotation is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            return False, value
        return True, float(value)
    if annotation is int:
        return (isinstance(value, int) and not isinstance(value, bool)), value
    if annotation is bool:
        return isinstance(value, bool), value
    if annotation is str:
        return isinstance(value, str), value
    if annotation is dict:
        return isinstance(value, dict), value
    return True, value


def _type_name(annotation: Any) -> str:
    origin = typing.get_origin(annotation)
    if origin in (typing.Union, types.UnionType):
        return " or ".join(_type_name(a) for a in typing.get_args(annotation) if a is not type(None))
    if origin is tuple:
        return f"array of {_type_name(typing.get_args(annotation)[0])}"
    return getattr(annotation, "__name__", str(annotation))


def build_section(cls, data: Any, file: str, where: str):
    """Validate a TOML table into dataclass ``cls``; ``where`` names it in messages."""
    if not isinstance(data, dict):
        raise ConfigError(f"{file}: [{where}] must be a table, not {type(data).__name__}")
    hints = typing.get_type_hints(cls)
    known = {f.name: f for f in dataclasses.fields(cls)}
    for key in data:
        if key not in known:
            raise ConfigError(f"{file}: [{where}] unknown key {key!r} (known: {', '.join(known)})")
    values = {}
    for name, f in known.items():
        if name not in data:
            if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
                raise ConfigError(f"{file}: [{where}] missing required key {name!r}")
            continue
        ok, conv = _type_ok(data[name], hints[name])
        if not ok:
            raise ConfigError(f"{file}: [{where}] {name} = {data[name]!r}: expected {_type_name(hints[name])}")
        values[name] = conv
    return cls(**values)


def read_toml(path: str | Path) -> dict:
    from rig.config_limits import LimitError, check_tree

    p = Path(path)
    try:
        with p.open("rb") as fh:
            data = tomllib.load(fh)
        check_tree(data)
        return data
    except LimitError as exc:
        raise ConfigError(f"{p}: {exc}") from None
    except RecursionError:
        raise ConfigError(f"{p}: TOML nested too deeply to read") from None
    except FileNotFoundError:
        raise ConfigError(f"{p}: file not found") from None
    except IsADirectoryError:
        raise ConfigError(f"{p}: is a directory, not a TOML file") from None
    except PermissionError:
        raise ConfigError(f"{p}: permission denied") from None
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{p}: not UTF-8 text ({exc.reason})") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{p}: TOML syntax error: {exc}") from None
    except ValueError as exc:  # an integer of more than 4,300 digits cannot even be converted
        why = "an integer with more than 4300 digits" if "digits" in str(exc) else str(exc).splitlines()[0][:120]
        raise ConfigError(f"{p}: TOML value cannot be read: {why}") from None
