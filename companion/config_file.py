"""``emcon-companion --config FILE.toml``: every long option from a TOML file.

The keys are the long option names without the dashes (``mavlink = "serial:/dev/ttyAMA0:921600"``,
``zenoh-connect = ["tcp/10.0.0.1:7447"]``, ``uav = 3``; ``zenoh_connect`` is taken as
``zenoh-connect``); the command line overrides the file. A file that is not TOML, an unknown key
or a value of the wrong kind (a string for an integer, a choice not among the option's) raises
:class:`ConfigFileError` naming the key and the file, which the CLI turns into exit status 2
before it opens anything. Relative paths (``signing-key``, ``zenoh-config``, ``mission``, a
``formation`` JSON file) are taken from the file's directory, so a service's config file can
sit beside its keys. ``docs/companion.example.toml`` is a commented example.
"""

from __future__ import annotations

import argparse
import re
import tomllib
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any


class ConfigFileError(ValueError):
    """A bad config file; ``path`` and ``key`` (None for the file as a whole) say where."""

    def __init__(self, path: Path, key: str | None, reason: str) -> None:
        where = f"{path}" if key is None else f"{path}: key {key!r}"
        super().__init__(f"{where}: {reason}")
        self.path = path
        self.key = key
        self.reason = reason


def _long_options(parser: argparse.ArgumentParser) -> dict[str, argparse.Action]:
    """``name`` (a long option without its dashes) -> the action, for every settable option."""
    out: dict[str, argparse.Action] = {}
    for action in parser._actions:
        if isinstance(action, argparse._HelpAction):
            continue
        for opt in action.option_strings:
            if opt.startswith("--"):
                out[opt[2:]] = action
    return out


def _convert(path: Path, key: str, action: argparse.Action, value: Any) -> Any:
    """The file's ``value`` for ``action`` as the command line would give it, or
    :class:`ConfigFileError` naming ``key``."""
    if isinstance(action, argparse._StoreConstAction):  # store_true / store_false
        if not isinstance(value, bool):
            raise ConfigFileError(path, key, f"expected true or false, got {value!r}")
        return action.const if value else action.default
    if isinstance(action, argparse._AppendAction):
        items = value if isinstance(value, list) else [value]
        return [_one(path, key, action, v) for v in items]
    if isinstance(value, list):
        raise ConfigFileError(path, key, f"expected one value, got a list {value!r}")
    return _one(path, key, action, value)


def _one(path: Path, key: str, action: argparse.Action, value: Any) -> Any:
    kind = action.type
    if isinstance(value, bool | dict | list):
        raise ConfigFileError(path, key, f"expected a {_kind_name(kind)}, got {value!r}")
    if kind is int:
        if not isinstance(value, int):
            raise ConfigFileError(path, key, f"expected an integer, got {value!r}")
        out: Any = value
    elif kind is float:
        if not isinstance(value, int | float):
            raise ConfigFileError(path, key, f"expected a number, got {value!r}")
        out = float(value)
    elif kind is Path:
        if not isinstance(value, str) or not value:
            raise ConfigFileError(path, key, f"expected a file path (a string), got {value!r}")
        p = Path(value).expanduser()
        out = p if p.is_absolute() else path.parent / p
    else:
        if not isinstance(value, str):
            raise ConfigFileError(path, key, f"expected a string, got {value!r}")
        out = value
        if kind is not None:
            try:
                out = kind(value)
            except (TypeError, ValueError, argparse.ArgumentTypeError) as exc:
                raise ConfigFileError(path, key, str(exc)) from exc
        if key == "formation" and value.endswith(".json") and not Path(value).is_absolute():
            out = str(path.parent / value)
    if action.choices is not None and out not in action.choices:
        choices = ", ".join(map(str, action.choices))
        raise ConfigFileError(path, key, f"{value!r} is not one of {choices}")
    return out


def _kind_name(kind: Any) -> str:
    return {int: "integer", float: "number", Path: "file path"}.get(kind, "string")


def read_config_file(path: Path) -> dict[str, Any]:
    """The TOML table of ``path``; :class:`ConfigFileError` when it cannot be read or parsed."""
    try:
        with path.open("rb") as f:
            return tomllib.load(f)
    except OSError as exc:
        raise ConfigFileError(path, None, f"cannot read: {exc.strerror or exc}") from exc
    except tomllib.TOMLDecodeError as exc:
        raise ConfigFileError(path, None, f"not TOML: {exc}") from exc


def file_defaults(
    parser: argparse.ArgumentParser,
    path: Path,
    table: Mapping[str, Any],
    *,
    not_settable: Sequence[str] = ("config",),
) -> dict[str, Any]:
    """``dest -> value`` for every key of ``table``; :class:`ConfigFileError` for an unknown
    key (not a long option of ``parser``) or a bad value."""
    options = _long_options(parser)
    out: dict[str, Any] = {}
    seen: dict[str, str] = {}
    for raw_key, value in table.items():
        key = raw_key.replace("_", "-")
        if key in not_settable:
            raise ConfigFileError(path, raw_key, "cannot be set in a config file")
        action = options.get(key)
        if action is None:
            if isinstance(value, dict):
                raise ConfigFileError(
                    path, raw_key, "unknown key (tables are not used: put every key at the top)"
                )
            raise ConfigFileError(
                path, raw_key, "unknown key (the keys are the long options of emcon-companion)"
            )
        if action.dest in seen:
            raise ConfigFileError(
                path, raw_key, f"sets the same option as key {seen[action.dest]!r}"
            )
        seen[action.dest] = raw_key
        out[action.dest] = _convert(path, raw_key, action, value)
    return out


def parse_with_config(
    parser: argparse.ArgumentParser, argv: Sequence[str] | None
) -> tuple[argparse.Namespace, Path | None, dict[str, str]]:
    """Parse ``argv`` with the ``--config FILE`` values (if any) as defaults under it.

    Returns the namespace, the config file (or None) and ``dest -> key`` of the options the
    file set that the command line did not override (to name the key in later errors). A bad
    file exits 2 through ``parser.error`` naming the key and the file."""
    pre = argparse.ArgumentParser(add_help=False)
    pre.add_argument("--config", type=Path, default=None)
    known, _ = pre.parse_known_args(argv)
    if known.config is None:
        return parser.parse_args(argv), None, {}
    path: Path = known.config
    try:
        values = file_defaults(parser, path, read_config_file(path))
    except ConfigFileError as exc:
        parser.exit(2, f"{parser.prog}: error: {exc}\n")
    keys = {dest: dest.replace("_", "-") for dest in values}
    required: list[argparse.Action] = []
    for action in parser._actions:
        if action.dest in values and action.required:
            action.required = False  # the file gives it
            required.append(action)
    try:
        parser.set_defaults(**values)
        ns = parser.parse_args(argv)
    finally:
        for action in required:
            action.required = True
    # what the command line set overrides the file: keep only the keys still in effect
    from_file = {d: k for d, k in keys.items() if getattr(ns, d, None) == values[d]}
    return ns, path, from_file


def name_key(exc: Exception, path: Path | None, from_file: Mapping[str, str]) -> str:
    """``exc``'s message, with the config file and key named when a key of the file set the
    option it is about (the message names ``--key``, ``key`` or the option's dest)."""
    msg = str(exc)
    if path is None:
        return msg
    for key in from_file.values():  # the option named as on the command line first
        if re.search(rf"--{re.escape(key)}\b(?!-)", msg):
            return f"{path}: key {key!r}: {msg}"
    for dest, key in from_file.items():  # then the field name of the configuration
        if re.search(rf"(?<![\w-])({re.escape(dest)}|{re.escape(key)})(?![\w-])", msg):
            return f"{path}: key {key!r}: {msg}"
    return f"{msg} (with the settings of {path})"


__all__ = [
    "ConfigFileError",
    "file_defaults",
    "name_key",
    "parse_with_config",
    "read_config_file",
]
