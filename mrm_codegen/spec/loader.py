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
   (8)/(13), c_W e_W10 of (11), γ_p² of (65) — and every controller parameter must be a normal IEEE
   single because the generator also emits a float32 build. (The scalar game P of A13 and the
   divisor range of the generated library are checked on the parameter vector, see below.)
4. *Sampling*: plant.dt divides the controller period T, filter cutoffs below Nyquist, at least one
   sample in the run.
5. *What the commands can build*: without a URDF the arm is the planar ``[plant.links]`` tables, so all
   link axes must be parallel (:func:`mrm_codegen.spec.arm.require_planar`; the simulated plant itself is a
   spatial arm, docs/plant.md §2).

6. *A file the spec names*: ``robot.urdf`` (relative to the spec file) is read and checked when the spec is
   loaded (:mod:`mrm_codegen.spec.urdf`: a serial chain of revolute joints, positive masses, positive definite
   inertias, ``robot.n_joints`` joints); with it the link tables are not given, the axes are derived (or must
   agree) and the reference stays within the joint limits (docs/spec.md).

Items 3 to 5 relate several fields of the built spec: :mod:`mrm_codegen.spec.relations`.

The rules that need the controller's derived parameter vector and IR (every parameter the generated
``check_params`` holds to [2^-40, 2^40]) sit one layer up, in :mod:`mrm_codegen.validation`, whose
:func:`~mrm_codegen.validation.load_valid_spec` is the one entry point of every command.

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
from mrm_codegen.spec import axes, schema, units
from mrm_codegen.spec.relations import FLT_MAX, FLT_MIN, check_relations, joint_path
from mrm_codegen.spec.urdf import Selection, UrdfChain, read_urdf

DEFAULT_SPEC = "reference.toml"
#: how errors name the shipped default (its absolute path differs between checkouts and installs)
DEFAULT_SOURCE = f"{DEFAULT_SPEC} (shipped default)"

#: Shipped specs are ~5 KB; the cap keeps a wrong path (a log, an image, /dev/zero) from being parsed.
MAX_SPEC_BYTES = 1 << 20
#: |z| = 1 within this: (17) uses z_mi^T z_lj as a cosine; 1e-6 is far below the 0.01 rad misalignment
#: the plant models, and loose enough for axes typed with 7 significant digits.
UNIT_TOL = 1e-6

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
    """Path of a spec shipped with the package: the package data ``mrm_codegen.specs``, the same lookup
    for an installed copy and a source checkout (where its files link to the top-level ``specs/``)."""
    return Path(str(resources.files("mrm_codegen.specs") / name))


def spec_sha256(path: Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def display_path(path: str) -> str:
    """A path as shown in a one-line message: control characters (a newline in a file name) escaped."""
    return path if path.isprintable() else json.dumps(path)[1:-1]


def load_spec(path: str | Path | None = None) -> schema.Spec:
    """Load and validate a spec file; ``None`` loads the embedded default (``reference.toml``).

    The commands load through :func:`mrm_codegen.validation.load_valid_spec`, which adds the rules on
    the controller's parameter vector."""
    data, source = read_document(path)
    return spec_from_dict(data, source=source, base=document_dir(path))


def read_document(path: str | Path | None = None) -> tuple[dict[str, Any], str]:
    """The parsed TOML document of a spec file and the name errors give it (the file-level checks)."""
    if path is not None and not str(path):  # Path("") would silently mean the current directory
        raise SpecError("<file>", "", "a spec file path (got an empty string)", source="--spec")
    p = Path(path) if path is not None else shipped_spec_path()
    source = display_path(str(p)) if path is not None else DEFAULT_SOURCE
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
    return parse_document(raw, source=source), source


def parse_spec(raw: bytes | str, source: str = "<text>") -> schema.Spec:
    """Validate a spec given as TOML text (or its UTF-8 bytes)."""
    return spec_from_dict(parse_document(raw, source), source=source)


def parse_document(raw: bytes | str, source: str = "<text>") -> dict[str, Any]:
    """TOML text (or its UTF-8 bytes) to a document: size, encoding and syntax checks."""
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
        return tomllib.loads(text_)
    except tomllib.TOMLDecodeError as exc:
        raise SpecError("<toml>", _toml_line(text_, str(exc)), f"valid TOML: {exc}", source=source) from None
    except RecursionError:  # tomllib recurses once per nesting level of arrays and inline tables
        raise SpecError("<toml>", _Shown("<deeply nested value>"), "valid TOML nested less than ~900 levels",
                        source=source) from None


def document_dir(path: str | Path | None) -> Path:
    """The folder a spec file's relative paths (``robot.urdf``) are relative to: the spec file's own."""
    return (Path(path) if path is not None else shipped_spec_path()).parent


def spec_from_dict(data: dict[str, Any], source: str = "<document>", base: Path | None = None) -> schema.Spec:
    """Validate an already parsed TOML document (``tomllib.loads`` output); ``base``: the folder a relative
    ``robot.urdf`` is relative to (the spec file's, :func:`document_dir`; None: the working folder)."""
    if not data:
        raise SpecError("<root>", _Shown("<empty>"), "a spec with the tables "
                        + ", ".join(f"[{f.name}]" for f in dataclasses.fields(schema.Spec)
                                    if not f.metadata.get("derived")), source=source)
    n = _peek_n(data, source)
    chain = _peek_urdf(data, n, source, base)
    # the command tables (``[tune]``: the search space of ``mrm-codegen tune``) are not part of the Spec: the
    # command that reads one validates it; here only its type is checked, so every command accepts the file
    for table in schema.COMMAND_TABLES:
        if table in data and not isinstance(data[table], dict):
            raise SpecError(table, data[table], "a table", source=source)
    spec = _build(schema.Spec, {k: v for k, v in data.items() if k not in schema.COMMAND_TABLES}, "", n, source,
                  chain)
    if chain is not None:
        _check_urdf_axes(spec, chain, source)
        _check_urdf_limits(spec, chain, data, source)
        spec = dataclasses.replace(spec, urdf_chain=chain)
    check_relations(spec, data, source)
    return spec


def _peek_urdf(data: dict[str, Any], n: int, source: str, base: Path | None) -> UrdfChain | None:
    """The chain of ``robot.urdf`` (None when the spec has none), read before the tables are built because it
    decides which [plant.links] and [robot] keys the spec must give."""
    robot = data["robot"]  # _peek_n checked that [robot] is a table
    raw = robot.get("urdf", "")
    if raw == "":
        for key in schema.URDF_ONLY:
            if robot.get(key, "") not in ("", {}):
                raise SpecError(f"robot.{key}", robot[key], "no value without robot.urdf (it selects joints of a "
                                "URDF file; the planar [plant.links] tables have none)", source=source)
        return None
    given, p = _text(raw, "robot.urdf", source), Path(raw)
    base_link, tip_link = (_text(robot.get(key, ""), f"robot.{key}", source) for key in ("base_link", "tip_link"))
    if not isinstance(locked := robot.get("locked", {}), dict):
        raise SpecError("robot.locked", locked, "a table of joint positions, {joint_name = position}", source=source)
    select = Selection(base_link, tip_link, tuple(locked.items()))
    return read_urdf(p if p.is_absolute() else (base or Path.cwd()) / p, n, given, source, select)


def _check_urdf_limits(spec: schema.Spec, chain: UrdfChain, data: dict[str, Any], source: str) -> None:
    """The reference trajectory q_id = offset ± amplitude (E23) stays within each joint's URDF limits: the
    plant starts at q_d(0) and follows it, and a joint driven past its stop is not the URDF's arm."""
    r = spec.reference
    for i, body in enumerate(chain.bodies):
        if body.limits is None:
            continue
        lo, hi = body.limits
        if not (lo <= r.offset[i] - abs(r.amplitude[i]) and r.offset[i] + abs(r.amplitude[i]) <= hi):
            raise SpecError(joint_path(data, "reference.amplitude", i), r.amplitude[i],
                            f"offset +- amplitude within joint \"{body.joint}\"'s URDF limits [{lo:.6g}, {hi:.6g}] "
                            f"rad (here offset = {r.offset[i]:.6g} rad)", source=source)


def _check_urdf_axes(spec: schema.Spec, chain: UrdfChain, source: str) -> None:
    """Axes given with a URDF must be the URDF's at q = 0 (same direction within UNIT_TOL rad): the controller's
    (17) and verify's Property 2 read them, the plant reads the URDF, and the two must describe one arm."""
    for name in ("z_link", "z_motor"):
        for i, (z, ref) in enumerate(zip(getattr(spec.robot, name), chain.axes_at_zero(), strict=True)):
            if not (axes.sin_squared(z, ref) <= UNIT_TOL**2 and sum(a * b for a, b in zip(z, ref, strict=True)) > 0):
                raise SpecError(f"robot.{name}[{i}]", list(z), "the axis of joint \"" + chain.bodies[i].joint
                                + "\" at q = 0 in the URDF's base frame, [" + ", ".join(f"{c:.9g}" for c in ref)
                                + "] (or leave robot." + name + " out: it is derived from robot.urdf)", source=source)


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


def _build(cls: type, data: object, prefix: str, n: int, source: str, chain: UrdfChain | None = None) -> Any:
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
        if f.metadata.get("derived"):  # not TOML: set after the build (urdf_chain)
            continue
        if f.metadata.get("joint_positions"):  # robot.locked: read (and checked) with the URDF by _peek_urdf
            values[name] = chain.locked if chain is not None else ()
            continue
        urdf = f.metadata.get("urdf") if chain is not None else None
        if urdf == "absent":
            if name in data:
                raise SpecError(path, data[name], f"no value with robot.urdf = {chain.given!r} (the URDF gives the "
                                "links' masses, centres of mass and inertias; leave the key out)", source=source)
            values[name] = ()
            continue
        if urdf == "derived" and name not in data:
            values[name] = chain.axes_at_zero()
            continue
        if name not in data and dataclasses.is_dataclass(hints[name]) and f.default_factory is not dataclasses.MISSING:
            data = {**data, name: {}}  # an optional table ([degraded]): every field at its default
        if name not in data:
            if f.default is dataclasses.MISSING:
                what = "a table" if dataclasses.is_dataclass(hints[name]) else "a value"
                raise SpecError(path, MISSING, f"{what} (the key is missing)", source=source)
            raw: Any = f.default
        else:
            raw = data[name]
        hint = hints[name]
        if dataclasses.is_dataclass(hint):
            values[name] = _build(hint, raw, path + ".", n, source, chain)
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
