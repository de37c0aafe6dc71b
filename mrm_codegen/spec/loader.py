"""Read a TOML spec into a validated :class:`~mrm_codegen.spec.schema.Spec` (all values SI).

Validation happens entirely here, before anything runs: every failure raises
:class:`~mrm_codegen.errors.SpecError` naming the field path, the value and what was expected, on one
line. File-level failures use the pseudo-paths ``<file>`` (unreadable, not a regular file, too large,
not UTF-8), ``<toml>`` (syntax) and ``<root>`` (an empty document).

Validation policy (what is an error and what is not, so the rule stays principled):

1. *Schema*: unknown keys (with the closest known key suggested), missing keys, wrong types, wrong list
   lengths, unknown switch values, integers out of range.
2. *Domain of one field*: finiteness (TOML has ``nan``/``inf`` literals), sign (masses, gains,
   stiffnesses > 0, friction >= 0), unit vectors for the axes of (17).
3. *Where the math breaks*: a formula of the controller or plant would divide by zero, overflow or take
   the root of a negative number for the spec's own values — the divisors I_im γ_i of (21), c_F e_F10 of
   (8)/(13), c_W e_W10 of (11), R of (64), γ_p² of (65), the scalar game P of A13 — and every controller
   parameter must be a normal IEEE single because the generator also emits a float32 build.
4. *Sampling*: plant.dt divides the controller period T, filter cutoffs below Nyquist, at least one
   sample in the run.

Physically implausible but computable values are *accepted*: true friction outside the ρ bounds of
Table 1, a centre of mass beyond the link, u_max below the friction, a critic that cannot move (A9 with
zero initial weights). They are the experiments a robustness study runs; ``verify`` reports them.
"""

from __future__ import annotations

import dataclasses
import difflib
import hashlib
import json
import math
import re
import tomllib
import typing
from importlib import resources
from pathlib import Path
from typing import Any

from mrm_codegen.errors import SpecError
from mrm_codegen.spec import schema, units

#: E9: largest c_F·τ_clamp; arctan of it stays below the tan-argument cap of (13)
#: (``symbolic.compliance.TAN_ARG_MAX`` = π/2 − 2⁻¹³, tan ≈ 8192), which float32 resolves.
TAN_PRODUCT_MAX = 8000.0

DEFAULT_SPEC = "reference.toml"

#: Shipped specs are ~5 KB; the cap keeps a wrong path (a log, an image, /dev/zero) from being parsed.
MAX_SPEC_BYTES = 1 << 20
#: Normal IEEE-754 single range: the float32 build must hold every controller parameter and divisor.
FLT_MIN = 1.1754943508222875e-38
FLT_MAX = 3.4028234663852886e38
#: |z| = 1 within this: (17) uses z_mi^T z_lj as a cosine; 1e-6 is far below the 0.01 rad misalignment
#: the plant models, and loose enough for axes typed with 7 significant digits.
UNIT_TOL = 1e-6
#: Plant RK4 sub-steps per controller sample; beyond this a simulation cannot finish (dt typo, e.g. "50 ns").
MAX_SUBSTEPS = 1_000_000

_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]{0,63}")
_BARE_KEY = re.compile(r"[A-Za-z0-9_-]+")
_TOML_LINE = re.compile(r"\(at line (\d+), column \d+\)")


class _Shown:
    """A placeholder value whose repr is its text (``<missing>``, ``<empty>``) in error messages."""

    def __init__(self, text: str) -> None:
        self.text = text

    def __repr__(self) -> str:
        return self.text


MISSING = _Shown("<missing>")


def shipped_spec_path(name: str = DEFAULT_SPEC) -> Path:
    """Path of a spec shipped with the package.

    Installed, the top-level ``specs/`` folder is the package data ``mrm_codegen.specs``; imported from a
    source checkout (e.g. ``python -m pytest`` in the repository, which puts the checkout first on
    sys.path), that subpackage does not exist and the checkout's ``specs/`` is used.
    """
    try:
        return Path(str(resources.files("mrm_codegen.specs") / name))
    except ModuleNotFoundError:
        return Path(__file__).resolve().parents[2] / "specs" / name


def spec_sha256(path: Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def display_path(path: str) -> str:
    """A path as shown in a one-line message: control characters (a newline in a file name) escaped."""
    return path if path.isprintable() else json.dumps(path)[1:-1]


def load_spec(path: str | Path | None = None) -> schema.Spec:
    """Load and validate a spec file; ``None`` loads the embedded default (``reference.toml``)."""
    if path is not None and not str(path):  # Path("") would silently mean the current directory
        raise SpecError("<file>", "", "a spec file path (got an empty string)", source="--spec")
    p = Path(path) if path is not None else shipped_spec_path()
    source = display_path(str(p))
    # Check the kind of file before opening it: reading a FIFO blocks, a device may never end.
    try:
        if p.is_dir():
            raise SpecError("<file>", str(p), "a TOML spec file, not a directory", source=source)
        if not p.exists():
            raise SpecError("<file>", str(p), "an existing spec file (no such file)", source=source)
        if not p.is_file():
            raise SpecError("<file>", str(p), "a regular file (not a device, FIFO or socket)", source=source)
        size = p.stat().st_size
        if size > MAX_SPEC_BYTES:
            raise SpecError("<file>", f"{size} bytes", f"a spec of at most {MAX_SPEC_BYTES} bytes", source=source)
        with p.open("rb") as fh:
            raw = fh.read(MAX_SPEC_BYTES + 1)
    except OSError as exc:
        raise SpecError("<file>", str(p), f"a readable spec file ({exc.strerror or exc})", source=source) from None
    return parse_spec(raw, source=source)


def parse_spec(raw: bytes | str, source: str = "spec") -> schema.Spec:
    """Validate a spec given as TOML text (or its UTF-8 bytes)."""
    if len(raw) > MAX_SPEC_BYTES:
        raise SpecError("<file>", f"{len(raw)} bytes", f"a spec of at most {MAX_SPEC_BYTES} bytes", source=source)
    if isinstance(raw, bytes):
        try:
            text_ = raw.decode("utf-8")
        except UnicodeDecodeError as exc:
            line = raw.count(b"\n", 0, exc.start) + 1
            raise SpecError("<file>", raw[exc.start:exc.start + 4],
                            f"UTF-8 text (invalid byte at offset {exc.start}, line {line})", source=source) from None
    else:
        text_ = raw
    text_ = text_.removeprefix("\ufeff")  # a byte-order mark is encoding, not content (editors on Windows add it)
    try:
        data = tomllib.loads(text_)
    except tomllib.TOMLDecodeError as exc:
        raise SpecError("<toml>", _toml_line(text_, str(exc)), f"valid TOML: {exc}", source=source) from None
    except RecursionError:  # tomllib recurses once per nesting level of arrays and inline tables
        raise SpecError("<toml>", _Shown("<deeply nested value>"), "valid TOML nested less than ~900 levels",
                        source=source) from None
    return spec_from_dict(data, source=source)


def spec_from_dict(data: dict[str, Any], source: str = "spec") -> schema.Spec:
    """Validate an already parsed TOML document (``tomllib.loads`` output)."""
    if not data:
        raise SpecError("<root>", _Shown("<empty>"), "a spec with the tables "
                        + ", ".join(f"[{f.name}]" for f in dataclasses.fields(schema.Spec)), source=source)
    n = _peek_n(data, source)
    spec = _build(schema.Spec, data, "", n, source)
    _check_physics(spec, data, source)
    return spec


def _toml_line(text_: str, message: str) -> object:
    """The offending line of a TOML syntax error, shown as the 'value' of the message."""
    m = _TOML_LINE.search(message)
    lines = text_.splitlines()
    if m is None or not 1 <= int(m.group(1)) <= len(lines):
        return MISSING
    return lines[int(m.group(1)) - 1].strip()


def _key(name: str) -> str:
    """A key as it appears in a field path; odd keys (spaces, newlines) are quoted as TOML would."""
    return name if _BARE_KEY.fullmatch(name) else json.dumps(name)


def _peek_n(data: dict[str, Any], source: str) -> int:
    robot = data.get("robot", MISSING)
    if not isinstance(robot, dict):
        missing = " (the key is missing)" if robot is MISSING else ""
        raise SpecError("robot", robot, "a table [robot] with n_joints" + missing, source=source)
    n = robot.get("n_joints", MISSING)
    if isinstance(n, bool) or not isinstance(n, int) or not 1 <= n <= 64:
        missing = " (the key is missing)" if n is MISSING else ""
        raise SpecError("robot.n_joints", n, "an integer in [1, 64]" + missing, source=source)
    return n


def _build(cls: type, data: object, prefix: str, n: int, source: str) -> Any:
    if not isinstance(data, dict):
        raise SpecError(prefix.rstrip(".") or "<root>", data, "a table", source=source)
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}
    for key in data:
        if key not in fields:
            _unknown_key(prefix, key, data[key], list(fields), source)
    values: dict[str, Any] = {}
    for name, f in fields.items():
        path = f"{prefix}{name}"
        if name not in data:
            if f.default is dataclasses.MISSING:
                what = "a table" if dataclasses.is_dataclass(hints[name]) else "a value"
                raise SpecError(path, MISSING, f"{what} (the key is missing)", source=source)
            raw: Any = f.default
        else:
            raw = data[name]
        hint = hints[name]
        if dataclasses.is_dataclass(hint):
            values[name] = _build(hint, raw, path + ".", n, source)
        else:
            values[name] = _value(f.metadata, raw, path, n, source)
    return cls(**values)


def _unknown_key(prefix: str, key: str, value: object, known: list[str], source: str) -> typing.NoReturn:
    table = f"[{prefix.rstrip('.')}]" if prefix else "the top level"
    close = difflib.get_close_matches(key, known, n=1, cutoff=0.7) or \
        difflib.get_close_matches(key.lower(), known, n=1, cutoff=0.7)
    hint = f"did you mean {close[0]!r}?" if close else "one of " + ", ".join(known)
    raise SpecError(prefix + _key(key), value, f"a known key of {table}: {hint}", source=source)


def _value(meta: typing.Mapping[str, Any], raw: Any, path: str, n: int, source: str) -> Any:
    if "choices" in meta:
        if not isinstance(raw, str) or raw not in meta["choices"]:
            close = difflib.get_close_matches(raw, meta["choices"], n=1, cutoff=0.6) if isinstance(raw, str) else []
            hint = f"; did you mean {close[0]!r}?" if close else ""
            raise SpecError(path, raw, "one of " + ", ".join(repr(c) for c in meta["choices"])
                            + (f" ({meta['ref']})" if meta.get("ref") else "") + hint, source=source)
        return raw
    if meta.get("bool"):
        if not isinstance(raw, bool):
            raise SpecError(path, raw, "true or false", source=source)
        return raw
    if meta.get("text"):
        return _text(raw, path, source)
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
            what = f"n_joints = {n}" if length == "n" else str(want)
            raise SpecError(path, raw, f"a list of {what} values", source=source)
        if path.startswith("robot.z_"):
            return tuple(_vector3(meta, v, f"{path}[{i}]", source) for i, v in enumerate(raw))
        return tuple(_number(meta, v, f"{path}[{i}]", source) for i, v in enumerate(raw))
    return _number(meta, raw, path, source)


def _text(raw: Any, path: str, source: str) -> str:
    if not isinstance(raw, str):
        raise SpecError(path, raw, "a string", source=source)
    if path == "meta.name":
        # the name may become part of file names and C identifiers of generated code
        if not _NAME.fullmatch(raw):
            raise SpecError(path, raw, "1-64 characters [A-Za-z0-9_.-], starting with a letter or digit",
                            source=source)
    elif len(raw) > 500 or not raw.isprintable() or "*/" in raw:
        # free text is quoted in one-line comments of generated C, where a newline or */ would end them
        raise SpecError(path, raw, "at most 500 printable characters on one line, without '*/'", source=source)
    return raw


def _vector3(meta: typing.Mapping[str, Any], raw: Any, path: str, source: str) -> tuple[float, ...]:
    if not isinstance(raw, list) or len(raw) != 3:
        raise SpecError(path, raw, "a 3-vector [x, y, z]", source=source)
    vec = tuple(_number(meta, v, f"{path}[{i}]", source) for i, v in enumerate(raw))
    norm = math.sqrt(sum(c * c for c in vec))
    if abs(norm - 1.0) > UNIT_TOL:
        raise SpecError(path, raw, f"a unit vector (|z| = {norm:.6g}, must be 1 within {UNIT_TOL:g}); (17)",
                        source=source)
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
    if check == "prob" and not 0 < value < 1:
        raise SpecError(path, raw, "a number in (0, 1)" + _ref(meta), source=source)
    if path.split(".", 1)[0] in schema.CONTROLLER_SECTIONS and value != 0 and not FLT_MIN <= abs(value) <= FLT_MAX:
        zero = "" if check == "pos" else "0 or "
        raise SpecError(path, raw, f"{zero}a magnitude in [{FLT_MIN:.3g}, {FLT_MAX:.3g}] (the float32 build)",
                        source=source)
    return value


def _ref(meta: typing.Mapping[str, Any]) -> str:
    return f"; {meta['ref']}" if meta.get("ref") else ""


def _joint_path(data: dict[str, Any], dotted: str, i: int) -> str:
    """Path of joint i's value: ``x[i]`` if the spec wrote a list, ``x`` if it wrote one broadcast scalar."""
    node: Any = data
    for part in dotted.split("."):
        node = node.get(part) if isinstance(node, dict) else None
    return f"{dotted}[{i}]" if isinstance(node, list) else dotted


def _check_divisor(value: float, lo: float, hi: float, path: str, what: str, source: str) -> None:
    if not lo <= value <= hi:
        raise SpecError(path, value, f"{what} in [{lo:.3g}, {hi:.3g}]", source=source)


def _check_physics(spec: schema.Spec, data: dict[str, Any], source: str) -> None:
    """Relations between fields that single-field checks cannot see (policy items 3 and 4)."""
    m, tc = spec.model, spec.plant.compliance
    for i in range(spec.n):
        # Divisors of the controller, held to the float32 range the generated float build computes in.
        _check_divisor(m.motor_inertia[i] * m.gear[i], FLT_MIN, FLT_MAX, _joint_path(data, "model.motor_inertia", i),
                       "I_im*gear (B_i = 1/(I_im gear), (21))", source)
        _check_divisor(m.c_F[i] * m.e_F10[i], FLT_MIN, FLT_MAX, _joint_path(data, "model.e_F10", i),
                       "c_F*e_F10 ((8) and (13) divide by it)", source)
        _check_divisor(m.c_W[i] * m.e_W10[i], FLT_MIN, FLT_MAX, _joint_path(data, "model.e_W10", i),
                       "c_W*e_W10 ((11) divides by it)", source)
        _check_divisor(2.0 * spec.gains.gamma_p[i] ** 2, FLT_MIN, FLT_MAX, _joint_path(data, "gains.gamma_p", i),
                       "2*gamma_p^2 ((65) divides by it)", source)
        # E9: the tan clamp of (13) must stay resolvable in float32 (compliance.TAN_PRODUCT_MAX).
        if not m.c_F[i] * m.tau_clamp[i] <= TAN_PRODUCT_MAX:
            raise SpecError(_joint_path(data, "model.tau_clamp", i), m.tau_clamp[i],
                            f"c_F*tau_clamp <= {TAN_PRODUCT_MAX:g} (the tan argument of (13) stays below pi/2 "
                            f"in float32, E9; here c_F = {m.c_F[i]:g} 1/Nm)", source=source)
        # The plant runs in double only.
        _check_divisor(tc.c_F[i] * tc.e_F10[i], 2.3e-308, 1.7e308, _joint_path(data, "plant.compliance.e_F10", i),
                       "c_F*e_F10 ((8) divides by it)", source)
        _check_divisor(tc.c_W[i] * tc.e_W10[i], 2.3e-308, 1.7e308, _joint_path(data, "plant.compliance.e_W10", i),
                       "c_W*e_W10 ((11) divides by it)", source)
        if spec.interpretation.critic_init == "game":
            # A13 "game" initial weights need the scalar game value P = sqrt(Q/(B^2/R - 1/gamma_p^2))
            # (docs/conditions.md §4).
            B = 1.0 / (m.motor_inertia[i] * m.gear[i])
            g, R = spec.gains.gamma_p[i], spec.cost.R[i]
            if not g * g * B * B > R:
                raise SpecError(_joint_path(data, "gains.gamma_p", i), g,
                                f"gamma_p > sqrt(R)/B = {math.sqrt(R) / B:.6g} for critic_init = 'game' "
                                "(the scalar game of docs/conditions.md §4 exists)", source=source)
    for name in ("amplitude", "duration", "gap"):
        lo, hi = getattr(spec.plant.collisions, name)
        if lo > hi:
            raise SpecError(f"plant.collisions.{name}", [lo, hi], "[min, max] with min <= max", source=source)
    T, dt = spec.controller.sample_period, spec.plant.dt
    ratio = T / dt
    if dt > T or abs(ratio - round(ratio)) > 1e-9 * max(1.0, ratio):
        raise SpecError("plant.dt", dt, f"a divisor of controller.sample_period = {T:g} s", source=source)
    if ratio > MAX_SUBSTEPS:
        raise SpecError("plant.dt", dt, f"at most {MAX_SUBSTEPS} plant steps per controller period {T:g} s",
                        source=source)
    nyquist = 0.5 / T
    for name in ("velocity_filter_hz", "ldot_filter_hz"):
        f = getattr(spec.controller, name)
        if f >= nyquist:
            raise SpecError(f"controller.{name}", f, f"a cutoff below the Nyquist frequency {nyquist:g} Hz",
                            source=source)
    if spec.reference.duration < T:
        raise SpecError("reference.duration", spec.reference.duration, "at least one sample period", source=source)
