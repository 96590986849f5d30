"""avisd's configuration: one TOML file loaded with tomllib into frozen dataclasses, validated once.

Rules:
- The loader is generic: it walks the section dataclasses by their type hints and enforces each field's
  metadata {"doc", "unit", "min", "max", "choices"}; sections own their dataclasses in their own package
  (hal.settings, hal.sim.settings, controller.settings) and this module only composes them into `Config`.
- Every error is a `ConfigError` whose text is one line: `PATH: key.path: what was expected, got X`.
  Unknown keys get a "did you mean"; a bool is never an int; an int is accepted for a float; NaN never is.
- Omitted keys take their defaults. A table overlays the section's default *instance*, so a partial
  `[joints.M2]` keeps M2's published limits from `hal.settings.DEFAULT_JOINTS`.
- Cross-field checks live in each section's optional `validate()` (ValueError("key: message")); checks
  that span sections (servo ids unique across [joints.*]) live here.
- `reference_toml()` renders every key with its doc, unit, range and default as comments; the repo's
  config.toml is exactly that text (a test keeps it current), so nobody edits it by hand.
- A top-level `include = ["mose-calibration.toml", ...]` merges other files under this one: paths are
  relative to the including file, included files are merged first (in order, each expanding its own
  includes), then the including file's own keys win, table by table (deep merge; arrays replace). An error
  in a key names the file that set it; a missing included file or an include cycle is one ConfigError.
"""

from __future__ import annotations

import dataclasses
import difflib
import json
import math
import tomllib
import types
import typing
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import tomli_w

from avisd.telemetry import TelemetrySettings
from controller.settings import ControllerSettings
from hal.ports import JOINT_NAMES
from hal.settings import (
    DEFAULT_JOINTS,
    DynamixelSettings,
    JointSettings,
    MagnetSettings,
    SensorBoardSettings,
)
from hal.settings import setting_meta as _m
from hal.sim.settings import SimSettings

DEFAULT_CONFIG_PATH = "/etc/avisd/config.toml"


class ConfigError(ValueError):
    """A configuration problem, rendered as one line naming the file and the key path."""

    def __init__(self, path: str, key: str, message: str) -> None:
        self.path = path
        self.key = key
        self.message = message
        super().__init__(f"{path}: {key}: {message}" if key else f"{path}: {message}")


@dataclass(frozen=True)
class LoopSettings:
    """The tick loop: absolute deadlines on a monotonic clock, missed slots skipped."""

    period_s: float = field(default=1 / 30, metadata=_m("tick period (30 Hz)", "s", min=0.002, max=1.0))
    tick_stats_interval_s: float = field(
        default=10.0,
        metadata=_m("one tick_stats log event per interval (loop clock time)", "s", min=0.1, max=3600.0),
    )
    healthy_lateness_s: float = field(
        default=0.010,
        metadata=_m(
            "a tick starting later than this is unhealthy (no WATCHDOG=1 that tick)", "s", min=0.0, max=1.0
        ),
    )
    open_deadline_s: float = field(
        default=10.0, metadata=_m("deadline for opening the servo bus at start-up", "s", min=0.1, max=120.0)
    )
    close_deadline_s: float = field(
        default=2.0, metadata=_m("deadline for each HAL call while shutting down", "s", min=0.05, max=10.0)
    )
    sensor_grace_s: float = field(
        default=1.0,
        metadata=_m("time after open before a missing first sensor frame is a fault", "s", min=0.0, max=60.0),
    )


@dataclass(frozen=True)
class ControlSettings:
    """The control socket (newline-delimited JSON; avisctl talks to it)."""

    socket_path: str = field(default="/run/avisd/control.sock", metadata=_m("Unix socket path"))
    socket_mode: int = field(
        default=0o660, metadata=_m("permission bits of the socket", "octal", min=0, max=0o777, format="octal")
    )
    socket_group: str = field(default="", metadata=_m("group owning the socket; empty = the daemon's group"))
    max_line_bytes: int = field(
        default=4096, metadata=_m("longest request line", "bytes", min=64, max=1 << 20)
    )
    idle_timeout_s: float = field(
        default=30.0,
        metadata=_m("a client that says nothing for this long is disconnected", "s", min=0.1, max=3600.0),
    )


@dataclass(frozen=True)
class InterlockSettings:
    """The pure interlock between controller and HAL, applied every tick."""

    max_step_rad: float = field(
        default=0.05,
        metadata=_m(
            "largest goal change per joint per tick (0.05 rad at 30 Hz = 1.5 rad/s)",
            "rad",
            min=0.001,
            max=1.0,
        ),
    )
    require_steel: bool = field(
        default=True, metadata=_m("a foot counts as attached only with its inductive sensor on steel")
    )


@dataclass(frozen=True)
class LoggingSettings:
    """structlog on stdout: JSON off a TTY, pretty on one."""

    level: str = field(
        default="info", metadata=_m("lowest level logged", choices=("debug", "info", "warning", "error"))
    )
    format: str = field(
        default="auto",
        metadata=_m("auto = console on a TTY, json otherwise", choices=("auto", "json", "console")),
    )


@dataclass(frozen=True)
class HalSettings:
    """Which HAL the daemon drives. The simulation is only ever selected here or by `avisd sim`."""

    kind: str = field(
        default="real",
        metadata=_m(
            "real = the robot; sim = MuJoCo world; emulated = pty device emulators",
            choices=("real", "sim", "emulated"),
        ),
    )
    scenario: str = field(default="straight", metadata=_m("kind = sim: shipped scenario name or path"))
    seed: int = field(default=0, metadata=_m("kind = sim: random seed of the world", min=0, max=2**31 - 1))


def _default_joints() -> dict[str, JointSettings]:
    return dict(DEFAULT_JOINTS)


@dataclass(frozen=True)
class Config:
    """The whole configuration; every section has defaults, so an empty file is a valid config."""

    loop: LoopSettings = field(default_factory=LoopSettings)
    control: ControlSettings = field(default_factory=ControlSettings)
    interlock: InterlockSettings = field(default_factory=InterlockSettings)
    logging: LoggingSettings = field(default_factory=LoggingSettings)
    telemetry: TelemetrySettings = field(default_factory=TelemetrySettings)
    hal: HalSettings = field(default_factory=HalSettings)
    joints: Mapping[str, JointSettings] = field(
        default_factory=_default_joints, metadata={"doc": "joints M0..M5", "keys": JOINT_NAMES}
    )
    dynamixel: DynamixelSettings = field(default_factory=DynamixelSettings)
    sensorboard: SensorBoardSettings = field(default_factory=SensorBoardSettings)
    magnets: MagnetSettings = field(default_factory=MagnetSettings)
    sim: SimSettings = field(default_factory=SimSettings)
    controller: ControllerSettings = field(default_factory=ControllerSettings)


# --------------------------------------------------------------------------------------------- loading


def _type_name(tp: Any) -> str:
    origin = typing.get_origin(tp)
    if tp is bool:
        return "a boolean"
    if tp is int:
        return "an integer"
    if tp is float:
        return "a number"
    if tp is str:
        return "a string"
    if origin in (tuple, list):
        return "an array"
    if dataclasses.is_dataclass(tp) or origin in (dict, Mapping):
        return "a table"
    return str(tp)


def _got(value: Any) -> str:
    if isinstance(value, bool):
        return f"boolean {str(value).lower()}"
    if isinstance(value, dict):
        return "a table"
    if isinstance(value, list):
        return "an array"
    if isinstance(value, str):
        return repr(value)
    return repr(value)


class _Loader:
    def __init__(self, path: str) -> None:
        self.path = path

    def error(self, key: str, message: str) -> ConfigError:
        return ConfigError(self.path, key, message)

    def section(self, cls: type, default: Any, table: Any, key: str) -> Any:
        """A dataclass from a TOML table, overlaying `default` (an instance of cls)."""
        if not isinstance(table, dict):
            raise self.error(key, f"expected a table, got {_got(table)}")
        hints = typing.get_type_hints(cls)
        fields = {f.name: f for f in dataclasses.fields(cls) if f.init}
        for name in table:
            if name not in fields:
                raise self.error(_join(key, name), _unknown(name, fields))
        values: dict[str, Any] = {}
        for name, value in table.items():
            f = fields[name]
            values[name] = self.value(
                hints[name], value, _join(key, name), f.metadata, getattr(default, name)
            )
        result = dataclasses.replace(default, **values) if values else default
        validate = getattr(result, "validate", None)
        if callable(validate):
            try:
                validate()
            except ValueError as exc:
                sub, _, msg = str(exc).partition(": ")
                raise self.error(_join(key, sub) if msg else key, msg or sub) from None
        return result

    def value(self, tp: Any, value: Any, key: str, meta: Mapping[str, Any], default: Any) -> Any:
        origin = typing.get_origin(tp)
        args = typing.get_args(tp)
        if origin in (types.UnionType, typing.Union):
            options = [a for a in args if a is not type(None)]
            if len(options) == 1:
                return self.value(options[0], value, key, meta, default)
            raise self.error(key, f"unsupported type {tp}")
        if dataclasses.is_dataclass(tp) and isinstance(tp, type):
            return self.section(tp, default, value, key)
        if origin in (dict, Mapping) or tp in (dict, Mapping):
            return self.mapping(args, value, key, meta, default)
        if origin in (tuple, list):
            return self.sequence(origin, args, value, key, meta)
        return self.scalar(tp, value, key, meta)

    def mapping(
        self, args: tuple[Any, ...], value: Any, key: str, meta: Mapping[str, Any], default: Any
    ) -> Any:
        if not isinstance(value, dict):
            raise self.error(key, f"expected a table, got {_got(value)}")
        item_tp = args[1] if len(args) == 2 else Any
        allowed = meta.get("keys")
        result = dict(default) if isinstance(default, Mapping) else {}
        for name, item in value.items():
            if allowed is not None and name not in allowed:
                raise self.error(_join(key, name), _unknown(name, allowed))
            item_default = result.get(name)
            if item_default is None and dataclasses.is_dataclass(item_tp) and isinstance(item_tp, type):
                item_default = item_tp()
            result[name] = self.value(item_tp, item, _join(key, name), {}, item_default)
        return result

    def sequence(
        self, origin: Any, args: tuple[Any, ...], value: Any, key: str, meta: Mapping[str, Any]
    ) -> Any:
        if not isinstance(value, list):
            raise self.error(key, f"expected an array, got {_got(value)}")
        if origin is tuple and args and args[-1] is not Ellipsis:
            if len(value) != len(args):
                raise self.error(key, f"expected an array of {len(args)} items, got {len(value)}")
            item_types = list(args)
        else:
            item_types = [args[0] if args else Any] * len(value)
        items = [
            self.value(t, v, f"{key}[{i}]", meta, None)
            for i, (t, v) in enumerate(zip(item_types, value, strict=True))
        ]
        return tuple(items) if origin is tuple else items

    def scalar(self, tp: Any, value: Any, key: str, meta: Mapping[str, Any]) -> Any:
        if tp is Any:
            return value
        if tp is bool:
            if not isinstance(value, bool):
                raise self.error(key, f"expected a boolean (true or false), got {_got(value)}")
        elif tp is int:
            if isinstance(value, bool) or not isinstance(value, int):
                raise self.error(key, f"expected an integer, got {_got(value)}")
        elif tp is float:
            if isinstance(value, bool) or not isinstance(value, int | float):
                raise self.error(key, f"expected a number, got {_got(value)}")
            value = float(value)
            if math.isnan(value):
                raise self.error(key, "expected a number, got nan")
        elif tp is str:
            if not isinstance(value, str):
                raise self.error(key, f"expected a string, got {_got(value)}")
        else:
            raise self.error(key, f"unsupported type {tp}")
        choices = meta.get("choices")
        if choices is not None and value not in choices:
            hint = ""
            if isinstance(value, str):
                close = difflib.get_close_matches(value, [str(c) for c in choices], n=1)
                hint = f" (did you mean {close[0]!r}?)" if close else ""
            raise self.error(key, f"expected one of {_choices(choices)}, got {_got(value)}{hint}")
        lo, hi = meta.get("min"), meta.get("max")
        if (lo is not None and value < lo) or (hi is not None and value > hi):
            raise self.error(key, f"must be in {_range(lo, hi, meta)}, got {_fmt(value, meta)}")
        return value


def _key_part(name: str) -> str:
    # A key holding a line break is quoted TOML-style, so every error stays one line; the empty key too,
    # so the error names it (`""`) instead of rendering it as nothing.
    if not name or "\n" in name or "\r" in name:
        return json.dumps(name)
    return name


def _join(key: str, name: str) -> str:
    part = _key_part(name)
    return f"{key}.{part}" if key else part


def _unknown(name: str, allowed: Any) -> str:
    names = [str(a) for a in allowed]
    close = difflib.get_close_matches(name, names, n=1)
    hint = f"; did you mean {close[0]!r}?" if close else f"; expected one of {', '.join(names)}"
    return f"unknown key{hint}"


def _choices(choices: Any) -> str:
    return ", ".join(_toml_value(c) for c in choices)


def _fmt(value: Any, meta: Mapping[str, Any]) -> str:
    if meta.get("format") == "octal" and isinstance(value, int):
        return oct(value)
    return repr(value)


def _range(lo: Any, hi: Any, meta: Mapping[str, Any]) -> str:
    if lo is not None and hi is not None:
        return f"{_fmt(lo, meta)}..{_fmt(hi, meta)}"
    if lo is not None:
        return f">= {_fmt(lo, meta)}"
    return f"<= {_fmt(hi, meta)}"


def _check_cross_sections(cfg: Config, path: str) -> None:
    seen: dict[int, str] = {}
    for name in JOINT_NAMES:
        joint = cfg.joints.get(name)
        if joint is None:
            raise ConfigError(path, f"joints.{name}", "missing joint")
        if joint.id in seen:
            raise ConfigError(
                path,
                f"joints.{name}.id",
                f"duplicate servo id {joint.id}, already used by joints.{seen[joint.id]}.id",
            )
        seen[joint.id] = name


INCLUDE_KEY = "include"


def _read_toml(p: Path) -> dict[str, Any]:
    """One TOML file as a dict; every problem is a one-line ConfigError naming the file."""
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ConfigError(str(p), "", "no such file") from None
    except IsADirectoryError:
        raise ConfigError(str(p), "", "is a directory, expected a TOML file") from None
    except PermissionError:
        raise ConfigError(str(p), "", "permission denied") from None
    except UnicodeDecodeError as exc:
        raise ConfigError(str(p), "", f"not UTF-8 text ({exc.reason} at byte {exc.start})") from None
    return _parse_toml(text, str(p))


def _parse_toml(text: str, path: str) -> dict[str, Any]:
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(path, "", f"TOML syntax error: {exc}") from None


def _include_paths(data: Mapping[str, Any], path: str) -> list[Path]:
    """The files `include` names, resolved against the including file's directory."""
    value = data.get(INCLUDE_KEY, [])
    if isinstance(value, str):
        value = [value]
    if not isinstance(value, list):
        raise ConfigError(path, INCLUDE_KEY, f"expected an array of file paths, got {_got(value)}")
    base = Path(path).parent if not path.startswith("<") else Path.cwd()
    paths = []
    for i, item in enumerate(value):
        if not isinstance(item, str) or not item:
            raise ConfigError(path, f"{INCLUDE_KEY}[{i}]", f"expected a file path, got {_got(item)}")
        paths.append(base / Path(item).expanduser())
    return paths


def _merge(
    into: dict[str, Any], data: Mapping[str, Any], source: str, origin: dict[str, str], key: str = ""
) -> None:
    """Deep-merge `data` into `into` (tables merge, anything else replaces) and note who set each key."""
    for name, value in data.items():
        k = _join(key, name)
        origin[k] = source
        if isinstance(value, dict) and isinstance(into.get(name), dict):
            _merge(into[name], value, source, origin, k)
        elif isinstance(value, dict):
            into[name] = {}
            _merge(into[name], value, source, origin, k)
        else:
            into[name] = value


def _expand(
    data: Mapping[str, Any], path: str, origin: dict[str, str], chain: tuple[Path, ...]
) -> dict[str, Any]:
    """`data` with its includes merged under it (recursively); fills origin: key path -> file."""
    own = {k: v for k, v in data.items() if k != INCLUDE_KEY}
    if INCLUDE_KEY not in data:
        merged: dict[str, Any] = {}
        _merge(merged, own, path, origin)
        return merged
    merged = {}
    for i, inc in enumerate(_include_paths(data, path)):
        resolved = inc.resolve()
        if resolved in chain:
            loop = " -> ".join(str(p) for p in (*chain[chain.index(resolved) :], resolved))
            raise ConfigError(path, f"{INCLUDE_KEY}[{i}]", f"include cycle: {loop}")
        if not inc.is_file():
            what = "is a directory, expected a TOML file" if inc.is_dir() else "no such file"
            raise ConfigError(path, f"{INCLUDE_KEY}[{i}]", f"{inc}: {what}")
        sub_origin: dict[str, str] = {}
        sub = _expand(_read_toml(inc), str(inc), sub_origin, (*chain, resolved))
        _merge_with_origin(merged, sub, sub_origin, origin)
    _merge(merged, own, path, origin)
    return merged


def _merge_with_origin(
    into: dict[str, Any], data: Mapping[str, Any], data_origin: Mapping[str, str], origin: dict[str, str]
) -> None:
    _merge(into, data, "", origin)
    for k in list(origin):
        if k in data_origin:
            origin[k] = data_origin[k]


def _source_of(key: str, origin: Mapping[str, str], default: str) -> str:
    """The file that set `key` (or the nearest enclosing table it set)."""
    k = key
    while k:
        if k in origin:
            return origin[k]
        cut = max(k.rfind("."), k.rfind("["))
        k = k[:cut] if cut > 0 else ""
    return default


def config_from_dict(data: Mapping[str, Any], path: str = "<config>") -> Config:
    """Validate a parsed TOML document into a Config (expanding `include`); raises ConfigError."""
    if INCLUDE_KEY not in data:
        cfg = _Loader(path).section(Config, Config(), dict(data), "")
        _check_cross_sections(cfg, path)
        return typing.cast(Config, cfg)
    origin: dict[str, str] = {}
    chain = (Path(path).resolve(),) if not path.startswith("<") else ()
    merged = _expand(data, path, origin, chain)
    try:
        cfg = _Loader(path).section(Config, Config(), merged, "")
        _check_cross_sections(cfg, path)
    except ConfigError as exc:
        source = _source_of(exc.key, origin, path)
        if source == exc.path:
            raise
        raise ConfigError(source, exc.key, exc.message) from None
    return typing.cast(Config, cfg)


def loads(text: str, path: str = "<config>") -> Config:
    """Validate TOML text; `include` paths are relative to `path`'s directory (the cwd for "<...>")."""
    return config_from_dict(_parse_toml(text, path), path)


def load(path: str | Path) -> Config:
    """Read and validate one config file and its includes; every problem is a one-line ConfigError."""
    p = Path(path)
    return config_from_dict(_read_toml(p), str(p))


# ------------------------------------------------------------------------------------------- rendering


def to_dict(obj: Any) -> Any:
    """A Config (or section) as plain TOML-able data."""
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {f.name: to_dict(getattr(obj, f.name)) for f in dataclasses.fields(obj) if f.init}
    if isinstance(obj, Mapping):
        return {str(k): to_dict(v) for k, v in obj.items()}
    if isinstance(obj, tuple | list):
        return [to_dict(v) for v in obj]
    return obj


def defaults_toml() -> str:
    """The default configuration as plain TOML (what `avisd config init` writes)."""
    return tomli_w.dumps(to_dict(Config()))


def _toml_value(value: Any, meta: Mapping[str, Any] | None = None) -> str:
    if (
        meta is not None
        and meta.get("format") == "octal"
        and isinstance(value, int)
        and not isinstance(value, bool)
    ):
        return f"0o{value:o}"
    return tomli_w.dumps({"v": to_dict(value)}).strip()[len("v = ") :]


def _comment(meta: Mapping[str, Any], value: Any) -> str:
    parts = [str(meta.get("doc", "")).strip() or "(undocumented)"]
    unit = meta.get("unit")
    details = []
    if unit:
        details.append(f"unit {unit}")
    if meta.get("choices") is not None:
        details.append(f"one of {_choices(meta['choices'])}")
    if meta.get("min") is not None or meta.get("max") is not None:
        details.append(f"range {_range(meta.get('min'), meta.get('max'), meta)}")
    details.append(f"default {_toml_value(value, meta)}")
    return f"# {parts[0]} [{'; '.join(details)}]"


def _render_section(lines: list[str], header: str, cls: type, obj: Any) -> None:
    doc = (cls.__doc__ or "").strip().splitlines()
    lines.append("")
    if doc:
        lines.append(f"# {doc[0]}")
    lines.append(f"[{header}]")
    fields = [f for f in dataclasses.fields(cls) if f.init]
    if not fields:
        lines.append("# (no keys yet)")
    for f in fields:
        value = getattr(obj, f.name)
        lines.append(_comment(f.metadata, value))
        lines.append(f"{f.name} = {_toml_value(value, f.metadata)}")


def reference_toml() -> str:
    """The commented reference configuration: every key with its doc, unit, range and default."""
    cfg = Config()
    lines = [
        "# avisd reference configuration: every key with its unit, range and default.",
        "# GENERATED by `avisd config reference` from the settings dataclasses; do not edit by hand.",
        "# Copy it to /etc/avisd/config.toml and change what differs on your robot; omitted keys",
        "# take the defaults shown here. Check a file with `avisd config check PATH`.",
        "",
        "# Other config files merged under this one, e.g. the MoSe thresholds written by",
        "# `avisd calibrate mose`: paths relative to this file; included files are merged first, in",
        "# order, and this file's own keys win, table by table. Top-level key: keep it above any [table].",
        "# [array of file paths; default []]",
        f"{INCLUDE_KEY} = []",
    ]
    hints = typing.get_type_hints(Config)
    for f in dataclasses.fields(Config):
        value = getattr(cfg, f.name)
        tp = hints[f.name]
        if dataclasses.is_dataclass(tp) and isinstance(tp, type):
            _render_section(lines, f.name, tp, value)
        else:
            item_tp = typing.get_args(tp)[1]
            for name, item in value.items():
                _render_section(lines, f"{f.name}.{name}", item_tp, item)
    return "\n".join(lines) + "\n"
