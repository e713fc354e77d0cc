"""Typed settings: frozen dataclasses built from plain data (TOML tables, ``--set`` pairs).

Every settings class in ``dqtcp`` declares its fields with :func:`setting`, which carries a one-line help
text. :func:`from_mapping` builds an instance from a mapping and rejects unknown keys and values of the
wrong type with a :class:`~dqtcp.errors.ConfigError` that names the key. Range checks live in each class's
``__post_init__`` (they know the meaning); this module only knows types. Nothing here evaluates strings.
"""

from __future__ import annotations

import dataclasses
import sys
import types
import typing
from collections.abc import Mapping
from pathlib import Path
from typing import Any, TypeVar

from dqtcp.errors import ConfigError, UnknownSettingError
from dqtcp.files import FileRefused, read_bytes

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

T = TypeVar("T")


def setting(default: Any, help: str) -> Any:
    """A dataclass field with its help text (shown by ``--help``-style listings and ``dqtcp config``)."""
    if isinstance(default, list | dict):
        raise TypeError("mutable defaults are not allowed; use a tuple")
    return dataclasses.field(default=default, metadata={"help": help})


def _type_name(tp: Any) -> str:
    origin = typing.get_origin(tp)
    if origin is None:
        return getattr(tp, "__name__", str(tp))
    if origin in (typing.Union, types.UnionType):
        return " or ".join(_type_name(a) for a in typing.get_args(tp))
    if origin is typing.Literal:
        return "one of " + ", ".join(repr(a) for a in typing.get_args(tp))
    if origin is tuple:
        args = typing.get_args(tp)
        if len(args) == 2 and args[1] is Ellipsis:
            return f"a list of {_type_name(args[0])}"
        return "a list [" + ", ".join(_type_name(a) for a in args) + "]"
    return str(tp)


def coerce(value: Any, tp: Any, key: str) -> Any:
    """Return ``value`` as type ``tp`` (lists become tuples), or raise a ConfigError naming ``key``."""
    origin = typing.get_origin(tp)
    if tp is Any:
        return value
    if tp is type(None):
        if value is None:
            return None
        raise ConfigError(key, f"expected nothing, got {value!r}")
    if origin in (typing.Union, types.UnionType):
        for arg in typing.get_args(tp):
            try:
                return coerce(value, arg, key)
            except ConfigError:
                continue
        raise ConfigError(key, f"expected {_type_name(tp)}, got {value!r}")
    if origin is typing.Literal:
        allowed = typing.get_args(tp)
        if value in allowed and type(value) is type(allowed[0]):
            return value
        raise ConfigError(key, f"expected {_type_name(tp)}, got {value!r}")
    if origin is tuple:
        if not isinstance(value, list | tuple):
            raise ConfigError(key, f"expected {_type_name(tp)}, got {value!r}")
        args = typing.get_args(tp)
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(coerce(v, args[0], f"{key}[{i}]") for i, v in enumerate(value))
        if len(value) != len(args):
            raise ConfigError(key, f"expected {_type_name(tp)}, got {value!r}")
        return tuple(coerce(v, a, f"{key}[{i}]") for i, (v, a) in enumerate(zip(value, args)))
    if tp is bool:
        if isinstance(value, bool):
            return value
    elif tp is int:
        if isinstance(value, int) and not isinstance(value, bool):
            return value
    elif tp is float:
        if isinstance(value, int | float) and not isinstance(value, bool):
            return float(value)
    elif tp is str:
        if isinstance(value, str):
            return value
    elif isinstance(tp, type) and isinstance(value, tp):
        return value
    raise ConfigError(key, f"expected {_type_name(tp)}, got {value!r}")


_FIELD_TYPES: dict[type, dict[str, Any]] = {}


def field_types(cls: type) -> dict[str, Any]:
    """Resolved type hints of a settings dataclass (read-only: the dict is shared, resolved once)."""
    if cls not in _FIELD_TYPES:
        hints = typing.get_type_hints(cls)
        _FIELD_TYPES[cls] = {f.name: hints[f.name] for f in dataclasses.fields(cls)}
    return _FIELD_TYPES[cls]


def from_mapping(cls: type[T], data: Mapping[str, Any], section: str = "", base: T | None = None) -> T:
    """Build ``cls`` from ``data``, on top of ``base`` (or the defaults); unknown keys are errors."""
    types_ = field_types(cls)
    prefix = f"{section}." if section else ""
    for key in data:
        if key not in types_:
            known = ", ".join(sorted(types_))
            raise UnknownSettingError(prefix + key, f"no such setting; known settings are: {known}")
    values = {k: coerce(v, types_[k], prefix + k) for k, v in data.items()}
    if base is not None:
        return dataclasses.replace(base, **values)  # type: ignore[type-var]
    return cls(**values)


def to_mapping(obj: Any) -> dict[str, Any]:
    """A settings instance as plain TOML-ready data (tuples become lists, ``None`` is left out)."""

    def plain(v: Any) -> Any:
        if isinstance(v, tuple | list):
            return [plain(x) for x in v]
        return v

    return {f.name: plain(getattr(obj, f.name)) for f in dataclasses.fields(obj) if getattr(obj, f.name) is not None}


FILE_LIMIT = 16 * 2**20
"""Largest config, sweep or layouts file read (bytes): a mistaken /dev/zero must not fill the memory."""


def read_text(path: Path, what: str) -> str:
    """The text of a small input file, or a ConfigError naming ``what`` and the problem (missing, a
    folder, a FIFO or device, too large, not UTF-8)."""
    path = Path(path)
    try:
        data = read_bytes(path, FILE_LIMIT)
    except FileRefused as exc:
        raise ConfigError(what, f"file {str(path)!r} {exc.reason}") from None
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError:
        raise ConfigError(what, f"file {str(path)!r} is not UTF-8 text") from None


def parse_toml(text: str, what: str) -> dict[str, Any]:
    """TOML as data, or a ConfigError naming ``what`` (nesting too deep for the parser included)."""
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(what, f"is not valid TOML: {exc}") from None
    except RecursionError:
        raise ConfigError(what, "is nested too deeply to read") from None


def parse_override(text: str) -> tuple[str, Any]:
    """Split ``key=value`` into the key and a value read as TOML (bare words are strings)."""
    key, sep, raw = text.partition("=")
    key = key.strip()
    if not sep or not key:
        raise ConfigError(text, "an override is written key=value, for example radius=5 or agent.lr=0.001")
    raw = raw.strip()
    try:
        value = tomllib.loads(f"v = {raw}")["v"]
    except (tomllib.TOMLDecodeError, ValueError):  # ValueError: an integer past Python's digit limit
        value = raw
    return key, value


def choices(cls: type, name: str) -> tuple[Any, ...]:
    """The values a ``Literal`` setting allows, read from its type: the one list of them."""
    tp = field_types(cls)[name]
    if typing.get_origin(tp) is not typing.Literal:
        raise TypeError(f"{cls.__name__}.{name} is not a choice of values")
    return typing.get_args(tp)


def check_choices(obj: Any, section: str = "") -> None:
    """A ConfigError for the first ``Literal`` field of ``obj`` whose value its type does not allow
    (built from code, a settings class skips :func:`coerce`, so ``__post_init__`` calls this)."""
    prefix = f"{section}." if section else ""
    for name, tp in field_types(type(obj)).items():
        if typing.get_origin(tp) is typing.Literal and getattr(obj, name) not in typing.get_args(tp):
            raise ConfigError(prefix + name, f"expected {_type_name(tp)}, got {getattr(obj, name)!r}")


def require(ok: bool, key: str, problem: str) -> None:
    """Raise a ConfigError for ``key`` unless ``ok``."""
    if not ok:
        raise ConfigError(key, problem)
