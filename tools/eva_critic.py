"""The one kind of Eva alarm the non-relational domain cannot remove: the critic normalisation of (57).

Used by ``tools/eva.py``. The critic update (57) divides by ``(1 + psi_c^T psi_c)^2`` with the regressor
``psi_c,k = grad_sigma_c,k(l) * ldot``. The gradient of a Gaussian basis function is bounded (at most
``4/b sqrt(b/2) e^-1/2`` for ``-4/b exp(-l^2/b) l``), but Eva bounds ``exp(..)`` and ``l`` separately,
so over the contract's ``|l| <= 2e4`` it sees ``|grad_sigma_c| <= 4/b * 2e4`` and, in float, an
overflow of the square. Splitting ``l`` restores the relation: Eva analyses the generated component
law ``grad_sigma_c`` on ``[-L, -1]``, ``PIECES`` equal pieces of ``[-1, 1]`` and ``[1, L]`` (every
Gaussian of the basis is below ``exp(-(1 - 4 s)^2 / b)`` outside ``[-1, 1]``) and the largest enclosure
of each output bounds ``|grad_sigma_c,k|`` for every ``|l| <= L``. With Eva's own enclosures of ``l``
and ``ldot`` from the step analysis (L, D), ``(1 + sum_k (G_k D)^2)^2`` (with a rounding margin) must
be below the largest finite number; then the alarm cannot occur for any input of the analysed box.

The step's own expression for ``grad_sigma_c`` is printed by the same printer from the same IR as the
component law (the factors of a product may come in another order: a rounding difference, covered by
the margin :data:`MARGIN`).
"""

from __future__ import annotations

import re
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path

import numpy as np
from eva_driver import Driver, largest, split_driver

#: pieces of [-1, 1]: a power of two, so every end point is a float
PIECES = 512
#: relative margin for the printed enclosures (Eva prints 12 digits), the order of a product's factors
#: and each rounding of the bound's own formula: far above the float unit roundoff 2^-24 times the
#: dozen operations, far below the distance to overflow it decides
MARGIN = 2.0**-16

NUMBER = r"[-+]?(?:[0-9]+\.?[0-9]*(?:e[-+]?[0-9]+)?|inf|nan)"
VALUE = re.compile(rf"\[(?P<lo>{NUMBER}) \.\. (?P<hi>{NUMBER})\]|\{{(?P<set>[^}}]*)\}}")
#: the normalisation in the generated C: ``.../(cse*cse)`` where cse = 1 + (j<i>_psi_c_0*j<i>_psi_c_0) + ...
SQUARE = re.compile(r"/\((?P<x>cse[0-9]+)\*(?P=x)\)")


def magnitude(value: str) -> float:
    """The largest |x| of an Eva value-set text (``[a .. b]``, ``{a; b}``, several of them joined by
    ``; `` when the joints differ), with the print margin; ``inf`` when the text holds none."""
    parts: list[str] = []
    for m in VALUE.finditer(value):
        parts += [m["lo"], m["hi"]] if m["set"] is None else [p for p in m["set"].split(";") if p.strip()]
    try:
        return max(abs(float(p)) for p in parts) * (1.0 + MARGIN) if parts else float("inf")
    except ValueError:
        return float("inf")


def normalisation_joint(source: Path, line: int, assertion: str) -> int | None:
    """The joint (1-based) whose (57) normalisation square an alarm is on, or None if it is another."""
    lines = source.read_text().splitlines()
    m = re.fullmatch(r"\\is_finite\(\\mul_(?:float|double)\((cse[0-9]+), \1\)\)", assertion)
    if m is None or not 0 < line <= len(lines) or f"/({m[1]}*{m[1]})" not in lines[line - 1]:
        return None
    # the step names a joint's signals j<i>_...; a component law (joint 1's jparams) does not
    definition = re.compile(rf"const (?:float|double) {m[1]} = 1\.0F? \+ \(((?:j[0-9]+_)?)psi_c_0\*\1psi_c_0\)")
    for text in lines:
        d = definition.search(text)
        if d:
            return int(d[1][1:-1]) if d[1] else 1
    return None


def update_joint(source: Path, line: int, assertion: str) -> int | None:
    """The joint (1-based) whose (57) weight step ``cse * psi_c,k`` an alarm is on, or None: cse is
    ``T*j<i>_alpha_c*(j<i>_U + psi_c^T w_c)/(n*n)`` with n the normalisation."""
    m = re.fullmatch(r"\\is_finite\(\\mul_(?:float|double)\((cse[0-9]+), (j[0-9]+)_psi_c_[0-9]+\)\)", assertion)
    if m is None:
        return None
    definition = re.compile(rf"const (?:float|double) {m[1]} = T\*{m[2]}_alpha_c\*\({m[2]}_U \+ {m[2]}_psi_c_0\*"
                            rf"{m[2]}_w_c_0 .*\)/\((cse[0-9]+)\*\1\);")
    lines = source.read_text().splitlines()
    if not 0 < line <= len(lines) or not any(definition.search(t) for t in lines):
        return None
    return int(m[2][1:])


#: max over t >= 0 of t / (1 + t^2)^2 (at t^2 = 1/3), and of s / (1 + s)^2 (at s = 1)
PEAK_T, PEAK_S = 9.0 / (16.0 * 3.0**0.5), 0.25


def update_bound(T: float, alpha_c: float, u_max: float, w_c_norm: float, limit: float) -> dict:
    """|T alpha_c (U + psi^T w_c) psi_k / (1 + psi^T psi)^2| <= T alpha_c (PEAK_T |U| + PEAK_S ||w_c||)
    for every psi (|psi_k| <= |psi|, Cauchy-Schwarz), whatever bound psi itself has."""
    value = T * alpha_c * (PEAK_T * u_max + PEAK_S * w_c_norm) * (1.0 + MARGIN)
    return {"U_max": u_max, "w_c_norm_max": w_c_norm, "step_max": value, "holds": value < limit}


def pieces(ctype: str, limit: float) -> list[tuple[float, float]]:
    """[-L, -1], PIECES pieces of [-1, 1], [1, L]; L rounded up to ``ctype``."""
    dtype = np.float32 if ctype == "float" else np.float64
    top = dtype(limit)
    if float(top) < limit:
        top = np.nextafter(top, dtype(np.inf))
    L = max(float(top), 1.0)
    inner = [(-1.0 + 2.0 * k / PIECES, -1.0 + 2.0 * (k + 1) / PIECES) for k in range(PIECES)]
    return [(-L, -1.0), *inner, (1.0, L)]


def bound(precision: str, ctype: str, joint: int, l_max: float, ldot_max: float, fn: Mapping,
          names: Sequence[str], values: Sequence[float], run: Callable[[Driver], str]) -> dict:
    """Run the split analysis of ``grad_sigma_c`` for one joint and decide the normalisation bound.
    ``run`` analyses a driver and returns Eva's log."""
    driver = split_driver(precision, fn, names, values, "error", pieces(ctype, l_max), joint - 1)
    log = run(driver)
    shown: dict[int, float] = {}
    for m in re.finditer(r"Frama_C_show_each_piece_(\d+):\s*([^\n]+)", log):
        k = int(m[1])
        shown[k] = max(shown.get(k, 0.0), magnitude(m[2]))
    size = fn["outputs"][0]["size"]
    alarms = log.count("[eva:alarm]")
    grad = [shown.get(k, float("inf")) for k in range(size)]
    psi = [g * ldot_max * (1.0 + MARGIN) for g in grad]
    square = ((1.0 + sum(p * p for p in psi)) * (1.0 + MARGIN)) ** 2 * (1.0 + MARGIN)
    return {
        "joint": joint, "l_max": l_max, "ldot_max": ldot_max, "pieces": PIECES + 2,
        "split_alarms": alarms, "grad_sigma_c_max": grad, "psi_c_max": psi,
        "normalisation_square_max": square, "largest_finite": largest(ctype),
        "holds": alarms == 0 and square < largest(ctype),
    }
