"""The one place where spec units are converted to SI.

A quantity in a spec is either a bare number (already SI) or a string ``"<number> <unit>"`` whose unit
must belong to the field's dimension, e.g. ``"120 g*cm^2"`` for an inertia or ``"12 mNm*s/rad"`` for a
viscous friction coefficient (Table 1 prints it "12mNm/s/rad"; read as mNm·s/rad, E10 of docs/decisions.md).

A whitelist per dimension (rather than a general unit parser such as pint) keeps the accepted
spellings explicit and the error messages precise; the table below is the complete unit vocabulary.
"""

from __future__ import annotations

import math
import re

#: dimension -> {unit spelling -> factor to SI}
UNITS: dict[str, dict[str, float]] = {
    "1": {"": 1.0, "1": 1.0},
    "angle": {"rad": 1.0, "mrad": 1e-3, "deg": math.pi / 180.0},
    "angular_velocity": {"rad/s": 1.0, "deg/s": math.pi / 180.0},
    "time": {"s": 1.0, "ms": 1e-3, "us": 1e-6},
    "frequency": {"Hz": 1.0, "kHz": 1e3},
    "rate": {"1/s": 1.0},  # gains with unit 1/s (alpha_e, alpha_iv, beta_iv)
    "rate2": {"1/s^2": 1.0},  # gamma_iv when x_iv is a velocity
    "torque": {"Nm": 1.0, "mNm": 1e-3},
    "inv_torque": {"1/Nm": 1.0, "1/mNm": 1e3},
    "inertia": {"kg*m^2": 1.0, "g*cm^2": 1e-7},
    "viscous": {"Nm*s/rad": 1.0, "mNm*s/rad": 1e-3},
    "stribeck": {"s^2/rad^2": 1.0},
    "stiffness": {"Nm/rad": 1.0, "mNm/rad": 1e-3},
    "length": {"m": 1.0, "mm": 1e-3, "cm": 1e-2},
    "mass": {"kg": 1.0, "g": 1e-3},
    "acceleration": {"m/s^2": 1.0},
    "jerk_rad": {"rad/s^3": 1.0},  # eta_iv1 when x_iv is a velocity (E10)
    "cost_q": {"Nm^2*s^2/rad^2": 1.0},  # Q_i weights l^2 (rad/s)^2 in the units of R u^2
    "cost_r": {"1/Nm^2": 1.0, "": 1.0},
}

_QUANTITY = re.compile(r"^\s*([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)\s*(.*?)\s*$")


def to_si(value: object, dimension: str) -> float:
    """Convert a spec quantity to SI; raise ``ValueError`` with what was expected otherwise."""
    table = UNITS[dimension]
    if isinstance(value, bool):
        raise ValueError("a number")
    if isinstance(value, (int, float)):
        try:
            return float(value)
        except OverflowError:  # a TOML integer beyond the float range (tomllib keeps arbitrary ints)
            raise ValueError("a number within the float range") from None
    if not isinstance(value, str):
        raise ValueError("a number" + _unit_hint(dimension))
    match = _QUANTITY.match(value)
    if match is None:
        raise ValueError("'<number> <unit>'" + _unit_hint(dimension))
    number, unit = float(match.group(1)), match.group(2).replace(" ", "")
    if unit not in table:
        raise ValueError("a unit of " + dimension + _unit_hint(dimension))
    return number * table[unit]


def _unit_hint(dimension: str) -> str:
    units = [u for u in UNITS[dimension] if u]
    return f" (units: {', '.join(units)})" if units else ""
