"""What ``robot.base_link``, ``robot.tip_link`` and ``robot.locked`` select in a URDF (docs/spec.md), and the
pieces of :mod:`.urdf`'s chain walk they need: a locked joint's position in SI within its limits, its motion
at that position, the one-line failure that names the element or field, the listing of valid names.
"""

from __future__ import annotations

import difflib
import json
import math
import re
from dataclasses import dataclass
from typing import Any

import numpy as np

from mrm_codegen.spec import units

#: joints ``robot.locked`` may fix: one position each (a floating or planar joint has several)
LOCKABLE = ("revolute", "continuous", "prismatic")
_BARE_KEY = re.compile(r"[A-Za-z0-9_-]+")


class Defect(Exception):
    """A defect of the URDF: the element it is about and what was expected. ``field``: the spec field the line
    names when it is not ``robot.urdf`` (a base or tip link, a locked joint), ``value`` the value it shows."""

    def __init__(self, element: str, expected: str, field: str = "", value: object = None) -> None:
        super().__init__(element, expected)
        self.element, self.expected, self.field, self.value = element, expected, field, value


@dataclass(frozen=True)
class Selection:
    """What the spec says of the chain besides the file: ``robot.base_link``, ``robot.tip_link`` (empty: the
    file's root link, the one serial chain below the base) and ``robot.locked`` (joint name → position as the
    spec wrote it: a number, rad or m, or a quantity string of the angle or length units)."""

    base_link: str = ""
    tip_link: str = ""
    locked: tuple[tuple[str, object], ...] = ()


def finite(values: Any, element: str, what: str) -> np.ndarray:
    try:
        a = np.asarray(values, dtype=float)
    except (TypeError, ValueError):
        raise Defect(element, f"numbers in {what}") from None
    if not np.all(np.isfinite(a)):
        raise Defect(element, f"finite numbers in {what}")
    return a


def listing(name: str, names: list[str], what: str, limit: int = 6) -> str:
    """A few valid names for a one-line error (the file's first ones), and the closest to ``name``."""
    close = difflib.get_close_matches(name, names, n=1, cutoff=0.6)
    more = ", ..." if len(names) > limit else ""
    hint = f"; did you mean {close[0]!r}?" if close else ""
    return f"{len(names)} {what}: " + ", ".join(names[:limit]) + more + hint


def toml_key(name: str) -> str:
    """A TOML key as it appears in a field path (quoted unless bare, as the loader shows keys)."""
    return name if _BARE_KEY.fullmatch(name) else json.dumps(name)


def unit_axis(j: Any, element: str) -> np.ndarray:
    axis = finite(j.axis if j.axis is not None else (1.0, 0.0, 0.0), element, "<axis xyz>")
    norm = float(np.linalg.norm(axis)) if axis.shape == (3,) else 0.0
    if not norm > 0:
        raise Defect(element, "a nonzero 3-vector <axis xyz>")
    return axis / norm


def joint_motion(j: Any, value: float) -> np.ndarray:
    """The joint's motion at position ``value`` in its own frame (URDF: child = origin · motion): a rotation
    about the unit axis (Rodrigues) or a translation along it."""
    a = unit_axis(j, f'joint "{j.name}"')
    T = np.eye(4)
    if j.type == "prismatic":
        T[:3, 3] = a * value
    else:
        K = np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])
        T[:3, :3] = np.eye(3) + np.sin(value) * K + (1.0 - np.cos(value)) * (K @ K)
    return T


def locked_positions(select: Selection, joints: dict[str, Any], given: str) -> dict[str, float]:
    """``robot.locked`` in SI: each name a lockable joint of the file, each position in its unit and limits."""
    out: dict[str, float] = {}
    for name, raw in select.locked:
        field = f"robot.locked.{toml_key(name)}"
        j = joints.get(name)
        if j is None:
            raise Defect("", f"a joint of {given} ({listing(name, list(joints), 'joints')})", field, raw)
        if j.type not in LOCKABLE:
            raise Defect("", f"a revolute, continuous or prismatic joint to lock (joint {name!r} of {given} is "
                        f"{j.type})", field, raw)
        dim, unit = ("length", "m") if j.type == "prismatic" else ("angle", "rad")
        try:
            value = units.to_si(raw, dim)
        except ValueError as exc:
            raise Defect("", f"{exc}: the position of a {j.type} joint, a number in {unit}", field, raw) from None
        if not math.isfinite(value):
            raise Defect("", "a finite position", field, raw)
        lim = j.limit
        if j.type != "continuous" and lim is not None and lim.lower is not None and lim.upper is not None:
            lo, hi = float(lim.lower), float(lim.upper)
            if not lo <= value <= hi:
                raise Defect("", f"a position within joint \"{name}\"'s URDF limits [{lo:.6g}, {hi:.6g}] {unit}",
                            field, raw)
        out[name] = value
    return out
