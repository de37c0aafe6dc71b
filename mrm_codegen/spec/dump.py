"""Write a validated :class:`~mrm_codegen.spec.schema.Spec` back to TOML, every number in SI.

``parse_spec(dump_spec(s)) == s`` for every valid spec ``s``: floats are written with ``repr`` (the
shortest text that reads back to the same double), per-joint values always as lists of n values, and
fields with defaults explicitly. ``mrm-codegen spec`` prints this text, so a user sees exactly the SI
values the loader derived from the units they wrote. A URDF spec's ``robot.urdf`` is written as the spec wrote
it, relative to the spec file: the text reads back to ``s`` from a file next to the spec (``load_spec``), or
with ``base`` that folder (``spec_from_dict``), as the spec itself does. A text saved in another folder
(``tune``'s ``best.toml``, ``sweep``'s worst cases) passes that ``folder``: ``robot.urdf`` is then the file the
spec read, relative to it, so the saved spec reads the same URDF.
"""

from __future__ import annotations

import dataclasses
import math
import os
import re
import typing
from pathlib import Path
from typing import Any

from mrm_codegen.spec import schema
from mrm_codegen.spec.urdf import UrdfChain

HEADER = "# mrm-codegen spec, all values in SI units (written by mrm_codegen.spec.dump)\n"

#: TOML basic-string escapes; every other control character becomes \\uXXXX (TOML forbids them raw).
_BARE_KEY = re.compile(r"[A-Za-z0-9_-]+")
_ESCAPES = {'"': '\\"', "\\": "\\\\", "\b": "\\b", "\t": "\\t", "\n": "\\n", "\f": "\\f", "\r": "\\r"}


def dump_spec(spec: schema.Spec, folder: Path | None = None) -> str:
    """The spec as TOML text that :func:`~mrm_codegen.spec.loader.parse_spec` reads back to an equal Spec.
    ``folder``: where the text will be saved, when not next to the spec; a URDF spec's ``robot.urdf`` is then the
    resolved file relative to it (without it, the text names a URDF beside the saved file that is not there)."""
    out = [HEADER]
    urdf = spec.urdf_chain
    if urdf is not None and folder is not None:
        urdf = dataclasses.replace(urdf, given=Path(os.path.relpath(urdf.path, Path(folder).resolve())).as_posix())
    _table(spec, "", out, urdf)
    return "".join(out)


def _table(obj: Any, prefix: str, out: list[str], urdf: UrdfChain | None) -> None:
    """``urdf``: the chain of the spec's ``robot.urdf`` (None: a planar spec); the keys the URDF gives are then
    left out, and ``robot.urdf`` is written as the spec wrote it (relative to the spec file: the text reads back
    to the same spec next to it, as the spec itself does)."""
    hints = typing.get_type_hints(type(obj))
    nested = []
    scalars = []
    for f in dataclasses.fields(obj):
        value = getattr(obj, f.name)
        if f.metadata.get("derived") or (urdf is not None and f.metadata.get("urdf") == "absent"):
            continue
        if prefix == "robot" and f.name in ("urdf", *schema.URDF_ONLY):
            if urdf is None:
                continue  # a planar spec's text is what it was before the fields existed
            if f.name == "urdf":
                value = urdf.given
        if f.metadata.get("joint_positions"):
            scalars.append(f"{f.name} = {{" + ", ".join(f"{_toml_key(k)} = {toml_value(v)}" for k, v in value)
                           + "}\n")
        elif dataclasses.is_dataclass(hints[f.name]):
            nested.append(f.name)
        else:
            scalars.append(f"{f.name} = {toml_value(value)}\n")
    if prefix and scalars:  # TOML: a table's own keys before any of its sub-tables
        out.append(f"\n[{prefix}]\n")
        out.extend(scalars)
    for name in nested:
        _table(getattr(obj, name), f"{prefix}.{name}" if prefix else name, out, urdf)


def toml_value(value: Any) -> str:
    """One TOML value: bool, int, float, string or (nested) array."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if not math.isfinite(value):  # a validated Spec never holds one; refuse rather than write nan
            raise ValueError(f"cannot dump non-finite {value!r}")
        return repr(value)  # '1e-05', '100.0', '-0.0': all valid TOML floats that read back exactly
    if isinstance(value, str):
        return '"' + "".join(_escape(c) for c in value) + '"'
    if isinstance(value, (tuple, list)):
        return "[" + ", ".join(toml_value(v) for v in value) + "]"
    raise TypeError(f"cannot dump {type(value).__name__}")


def _toml_key(key: str) -> str:
    """A TOML key: bare when it may be, else a basic string (a URDF joint name may hold any character)."""
    return key if _BARE_KEY.fullmatch(key) else toml_value(key)


def _escape(c: str) -> str:
    if c in _ESCAPES:
        return _ESCAPES[c]
    if ord(c) < 0x20 or ord(c) == 0x7F:
        return f"\\u{ord(c):04X}"
    return c
