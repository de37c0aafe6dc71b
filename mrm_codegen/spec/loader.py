"""Read a TOML spec into a validated :class:`~mrm_codegen.spec.schema.Spec` (all values SI).

Validation happens entirely here, before anything runs: every failure raises
:class:`~mrm_codegen.errors.SpecError` naming the field path, the value and what was expected.
Cross-field physics (e.g. unit axis vectors, ordered ranges) is checked in :func:`_check_physics`.
"""

from __future__ import annotations

import dataclasses
import hashlib
import math
import tomllib
import typing
from importlib import resources
from pathlib import Path
from typing import Any

from mrm_codegen.errors import SpecError
from mrm_codegen.spec import schema, units

DEFAULT_SPEC = "reference.toml"


def shipped_spec_path(name: str = DEFAULT_SPEC) -> Path:
    """Path of a spec shipped inside the package (``mrm_codegen/specs`` mirrors top-level ``specs/``)."""
    return Path(str(resources.files("mrm_codegen.specs") / name))


def spec_sha256(path: Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def load_spec(path: str | Path | None = None) -> schema.Spec:
    """Load and validate a spec file; ``None`` loads the embedded default (``reference.toml``)."""
    p = Path(path) if path is not None else shipped_spec_path()
    try:
        raw = p.read_bytes()
    except OSError as exc:
        raise SpecError(str(p), None, f"a readable spec file ({exc.strerror})", source="spec") from None
    return parse_spec(raw, source=str(p))


def parse_spec(raw: bytes | str, source: str = "spec") -> schema.Spec:
    text_ = raw.decode("utf-8", errors="strict") if isinstance(raw, bytes) else raw
    try:
        data = tomllib.loads(text_)
    except tomllib.TOMLDecodeError as exc:
        raise SpecError("<toml>", None, f"valid TOML ({exc})", source=source) from None
    except UnicodeDecodeError:  # pragma: no cover - decode above raises first
        raise SpecError("<file>", None, "UTF-8 text", source=source) from None
    n = _peek_n(data, source)
    spec = _build(schema.Spec, data, "", n, source)
    _check_physics(spec, source)
    return spec


def _peek_n(data: dict[str, Any], source: str) -> int:
    robot = data.get("robot")
    if not isinstance(robot, dict):
        raise SpecError("robot", robot, "a table [robot] with n_joints", source=source)
    n = robot.get("n_joints")
    if isinstance(n, bool) or not isinstance(n, int) or not 1 <= n <= 64:
        raise SpecError("robot.n_joints", n, "an integer in [1, 64]", source=source)
    return n


def _build(cls: type, data: object, prefix: str, n: int, source: str) -> Any:
    if not isinstance(data, dict):
        raise SpecError(prefix or "<root>", data, "a table", source=source)
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}
    for key in data:
        if key not in fields:
            raise SpecError(f"{prefix}{key}", data[key], f"one of the known keys of [{prefix.rstrip('.') or 'root'}]: "
                            + ", ".join(fields), source=source)
    values: dict[str, Any] = {}
    for name, f in fields.items():
        path = f"{prefix}{name}"
        if name not in data:
            if f.default is not dataclasses.MISSING:
                raw: Any = f.default
            else:
                raise SpecError(path, None, "a value (the key is missing)", source=source)
        else:
            raw = data[name]
        hint = hints[name]
        if dataclasses.is_dataclass(hint):
            values[name] = _build(hint, raw, path + ".", n, source)
        else:
            values[name] = _value(f.metadata, raw, path, n, source)
    return cls(**values)


def _value(meta: typing.Mapping[str, Any], raw: Any, path: str, n: int, source: str) -> Any:
    if "choices" in meta:
        if not isinstance(raw, str) or raw not in meta["choices"]:
            raise SpecError(path, raw, "one of " + ", ".join(repr(c) for c in meta["choices"])
                            + (f" ({meta['ref']})" if meta.get("ref") else ""), source=source)
        return raw
    if meta.get("bool"):
        if not isinstance(raw, bool):
            raise SpecError(path, raw, "true or false", source=source)
        return raw
    if meta.get("text"):
        if not isinstance(raw, str):
            raise SpecError(path, raw, "a string", source=source)
        return raw
    if "int" in meta:
        lo, hi = meta["int"]
        if isinstance(raw, bool) or not isinstance(raw, int) or not lo <= raw <= hi:
            raise SpecError(path, raw, f"an integer in [{lo}, {hi}]", source=source)
        return raw
    # numeric field
    length = meta.get("length")
    if meta.get("per_joint"):
        if isinstance(raw, list):
            if len(raw) != n:
                raise SpecError(path, raw, f"a scalar or a list of n_joints = {n} values", source=source)
            return tuple(_number(meta, v, f"{path}[{i}]", source) for i, v in enumerate(raw))
        return (_number(meta, raw, path, source),) * n
    if length is not None:
        want = n if length == "n" else int(length)
        if not isinstance(raw, list) or len(raw) != want:
            raise SpecError(path, raw, f"a list of {want} values", source=source)
        if path.startswith("robot.z_"):
            return tuple(_vector3(meta, v, f"{path}[{i}]", source) for i, v in enumerate(raw))
        return tuple(_number(meta, v, f"{path}[{i}]", source) for i, v in enumerate(raw))
    return _number(meta, raw, path, source)


def _vector3(meta: typing.Mapping[str, Any], raw: Any, path: str, source: str) -> tuple[float, ...]:
    if not isinstance(raw, list) or len(raw) != 3:
        raise SpecError(path, raw, "a 3-vector [x, y, z]", source=source)
    vec = tuple(_number(meta, v, f"{path}[{i}]", source) for i, v in enumerate(raw))
    norm = math.sqrt(sum(c * c for c in vec))
    if abs(norm - 1.0) > 1e-9:
        raise SpecError(path, raw, "a unit vector (|z| = 1 within 1e-9)", source=source)
    return vec


def _number(meta: typing.Mapping[str, Any], raw: Any, path: str, source: str) -> float:
    dim = meta.get("dim", "1")
    try:
        value = units.to_si(raw, dim)
    except ValueError as exc:
        raise SpecError(path, raw, str(exc), source=source) from None
    if not math.isfinite(value):
        raise SpecError(path, raw, "a finite number", source=source)
    check = meta.get("check", "any")
    if check == "pos" and not value > 0:
        raise SpecError(path, raw, "a positive number (> 0)" + _ref(meta), source=source)
    if check == "nonneg" and not value >= 0:
        raise SpecError(path, raw, "a non-negative number (>= 0)" + _ref(meta), source=source)
    return value


def _ref(meta: typing.Mapping[str, Any]) -> str:
    return f"; {meta['ref']}" if meta.get("ref") else ""


def _check_physics(spec: schema.Spec, source: str) -> None:
    """Relations between fields that single-field checks cannot see."""
    for name in ("amplitude", "duration", "gap"):
        lo, hi = getattr(spec.plant.collisions, name)
        if lo > hi:
            raise SpecError(f"plant.collisions.{name}", [lo, hi], "[min, max] with min <= max", source=source)
    T = spec.controller.sample_period
    if spec.plant.dt > T or abs(T / spec.plant.dt - round(T / spec.plant.dt)) > 1e-9:
        raise SpecError("plant.dt", spec.plant.dt, f"a divisor of controller.sample_period = {T} s", source=source)
    nyquist = 0.5 / T
    for name in ("velocity_filter_hz", "ldot_filter_hz"):
        f = getattr(spec.controller, name)
        if f >= nyquist:
            raise SpecError(f"controller.{name}", f, f"a cutoff below the Nyquist frequency {nyquist:g} Hz",
                            source=source)
    if spec.reference.duration < T:
        raise SpecError("reference.duration", spec.reference.duration, "at least one sample period", source=source)
