"""The input contract of the generated flat API (``<prefix>aci_init`` / ``<prefix>aci_step``).

One source for the contract table in the generated header (:func:`header_lines`, called by the C
backend), in ``docs/reliability.md`` (:func:`markdown_table`), for the ctypes tests
(``tests/backends/test_reliability_contract.py``) and for the fuzz harness tables (``fuzz/gen_tables.py``).

Each measurement and reference element has a *physical range*, a symmetric interval ``|x| <= bound``
where ``bound = scale`` or ``scale * <one joint parameter>`` (the motor-side encoder angle scales with
the gear ratio, the measured motor torque with the saturation). The guarantees:

- in range, with the spec's parameters, from ``init``, over sequences of samples (tested up to 10^5
  steps of random in-range samples): ``OK``, every
  output and the next state finite, ``|u_i| <= u_max_i`` (u is the saturation (71) of ``u_unsat``);
- NaN or +-inf anywhere in meas/ref: ``ERR_INPUT``; in the state: ``ERR_STATE``; a parameter not
  finite, a divisor or a guard parameter (:data:`GUARD_PARAMS`) outside :data:`DIVISOR_RANGE`: ``ERR_PARAMS``;
- finite but outside the range (huge values included): no range check, the value is used as is;
  the guards still hold, and the step returns ``OK`` with the guarantees above or ``ERR_RESULT``;
- every non-OK status leaves the state bitwise unchanged (held at the last good sample) and zeroes
  out (u = 0); the state therefore never holds NaN or inf (a step commits it only when all of it and
  all outputs are finite).
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

from mrm_codegen.backends.schedule import divisor_sites
from mrm_codegen.symbolic.ir import Function

#: joint parameters a wrapper guard relies on; the flat API rejects them outside DIVISOR_RANGE (ERR_PARAMS):
#: u_max bounds |u| (71), tau_clamp sets the tan clamp of (13) (E9)
GUARD_PARAMS: tuple[str, ...] = ("u_max", "tau_clamp")
GUARD_WHY: dict[str, str] = {"u_max": "the guard of the saturation |u| <= u_max (71)",
                             "tau_clamp": "the guard of the tan clamp of (13), E9"}


@dataclass(frozen=True)
class InputRange:
    """The physical range ``|x| <= scale * (params[j<i>_<per>] if per else 1)`` of one per-joint input."""

    port: str  # "meas" or "ref"
    field: str
    unit: str
    scale: float
    per: str | None  # joint parameter the bound scales with, or None
    range_text: str  # the range as a formula (ASCII)
    meaning: str  # why this range
    outside: str  # what a finite value outside the range does (besides the general rule)

    def bound(self, joint_params: Mapping[str, float]) -> float:
        return self.scale * (joint_params[self.per] if self.per else 1.0)


TWO_PI = 2.0 * math.pi

INPUTS: tuple[InputRange, ...] = (
    InputRange("meas", "q_link", "rad", TWO_PI, None, "|q_link| <= 2 pi",
               "one link turn either way (absolute encoder, unwrapped)",
               "enters e_i (24) and the differenced velocity linearly; u_i saturates"),
    InputRange("meas", "theta_motor", "rad", TWO_PI + 1.0, "gear", "|theta_motor| <= gear (2 pi + 1)",
               "the link range plus 1 rad of torsion, motor side",
               "the tan argument of (13) is clamped (E9): |tau_F_hat| <= tau_clamp for any finite value"),
    InputRange("meas", "tau_motor", "Nm", 2.0, "u_max", "|tau_motor| <= 2 u_max",
               "the motor torque from the current: the command (71) plus overshoot and noise",
               "the wave-generator term of (11) saturates at 1/(c_W e_W10 gear) for any finite value"),
    InputRange("ref", "q_d", "rad", TWO_PI, None, "|q_d| <= 2 pi", "one link turn either way",
               "enters e_i (24) linearly, the identifier RBFs (34) decay to 0; u_i saturates"),
    InputRange("ref", "qd_d", "rad/s", 10.0, None, "|qd_d| <= 10 rad/s",
               "above the link speed of the motor (about 6 rad/s at 6000 rpm and gear 100)",
               "enters the velocity error (24) linearly; u_i saturates"),
    InputRange("ref", "qdd_d", "rad/s^2", 1000.0, None, "|qdd_d| <= 1000 rad/s^2",
               "u_i1 (32) alone saturates u_i above about u_max B_i",
               "enters u_i1 (32) linearly; u_i saturates"),
)


def inputs_of(port: str) -> list[InputRange]:
    return [r for r in INPUTS if r.port == port]


def joint_params(names: Sequence[str], values: Sequence[float], joint: int) -> dict[str, float]:
    """Joint ``joint``'s (0-based) scalar parameters by name, from the params port's names and values."""
    pre = f"j{joint + 1}_"
    return {n[len(pre):]: float(v) for n, v in zip(names, values, strict=True) if n.startswith(pre)}


def bounds(names: Sequence[str], values: Sequence[float], port: str, n_joints: int) -> list[float]:
    """Half-widths of every element of ``port`` (joint-major: j1 fields, then j2 ...)."""
    out = []
    for i in range(n_joints):
        jp = joint_params(names, values, i)
        out += [r.bound(jp) for r in inputs_of(port)]
    return out


#: Run-time range of every divisor and guard parameter, [2^-40, 2^40] (about 9.1e-13 .. 1.1e12).
#: Every parameter-only denominator of the step is a product of at most three such parameters (or
#: 1 + such a product), so it stays a normal float32 number and its reciprocal is finite
#: (tests/spec/test_parameter_guards.py checks this on the IR). Each parameter being merely > 0 is not
#: enough: gear = I_m = 1e200 underflows B_i = 1/(I_m gear) to 0 and 1/B_i divides by zero.
DIVISOR_RANGE = (2.0**-40, 2.0**40)


def guard_indices(names: Sequence[str]) -> list[int]:
    """Indices of the guard parameters (:data:`GUARD_PARAMS`) of every joint in the params port."""
    pattern = re.compile(r"j[0-9]+_(" + "|".join(GUARD_PARAMS) + r")")
    return [k for k, n in enumerate(names) if pattern.fullmatch(n)]


@dataclass(frozen=True)
class CheckedParam:
    """A params element the flat API holds to :data:`DIVISOR_RANGE`, and why."""

    index: int  # position in the params port (step input 3 = init input 2)
    name: str
    why: str


def checked_params(step: Function, init: Function) -> tuple[CheckedParam, ...]:
    """The one list of parameters that must lie in :data:`DIVISOR_RANGE`: every params element in a
    denominator of ``step`` or ``init`` (``aci_init`` runs the same check) and the guards.

    Its consumers: the generated ``check_params`` (C backend), ``manifest.json``'s ``divisor_params``,
    the spec validation (:mod:`mrm_codegen.validation`, so a spec whose own values the library would
    reject is refused) and the fuzz tables (``fuzz/gen_tables.py``)."""
    names = [s.name for s in step.port("params").signals]
    if [s.name for s in init.port("params").signals] != names:
        raise ValueError("step and init must share the params port")
    why: dict[int, list[str]] = {}
    for fn in (step, init):
        for k, eq in divisor_sites(fn, "params").items():
            why.setdefault(k, [f"a divisor in {eq}"])
    for k in guard_indices(names):
        why.setdefault(k, []).append(GUARD_WHY[names[k].split("_", 1)[1]])
    return tuple(CheckedParam(k, names[k], "; ".join(why[k])) for k in sorted(why))


def _num(x: float) -> str:
    return f"{x:.4g}"


def header_lines(names: Sequence[str], values: Sequence[float], n_joints: int, prefix: str) -> list[str]:
    """The contract as C comment lines (`` * ...``), with this spec's bounds."""
    P = prefix.upper()
    L = [
        " * Input contract (per joint i, SI; tests/backends/test_reliability_contract.py and fuzz/ check it;",
        " * docs/reliability.md has the details and the measured results):",
        " *   input              physical range                    this spec",
    ]
    for r in INPUTS:
        vals = []
        for i in range(n_joints):
            vals.append(_num(r.bound(joint_params(names, values, i))))
        spec_vals = vals[0] if len(set(vals)) == 1 else ", ".join(f"j{i + 1}: {v}" for i, v in enumerate(vals))
        L.append(f" *   {r.port + '.' + r.field:<18} {r.range_text:<33} |x| <= {spec_vals} {r.unit}")
    L += [
        " *   state              any finite values (what init and step wrote)",
        " *   params             finite; divisors and the guards u_max, tau_clamp in [2^-40, 2^40] (else ERR_PARAMS);",
        " *                      then every parameter-only denominator is a normal number (no division by 0);",
        " *                      the guarantees below are tested with the spec validation's ranges",
        f" * In range, with the spec's parameters, from {prefix}aci_init, over sequences of samples (tested",
        " * up to 10^5 steps of random in-range samples):",
        f" *   {P}OK, every output and the next state finite, |u_i| <= u_max_i (u = saturated u_unsat).",
        f" * NaN or +-inf: in meas/ref {P}ERR_INPUT, in state {P}ERR_STATE, in params {P}ERR_PARAMS.",
        " * Finite but outside the range (huge values included): no range check, used as is; the guards",
        f" *   still hold (tan clamp (13), saturation (71), projection (42)); {P}OK as above or {P}ERR_RESULT.",
        " *   Subnormal values are ordinary finite values.",
        " * Every non-OK status: state bitwise unchanged (held at the last good sample), out zeroed (u = 0),",
        " *   so the state never holds NaN or inf: a step commits it only when all of it and out are finite.",
        " * The E9 clamp of (13) is capped at pi/2 - 2^-13, so tau_F_hat has the torsion's sign for any",
        " *   c_F tau_clamp (the spec validation keeps c_F tau_clamp <= 8000, where |tau_F_hat| <= tau_clamp).",
    ]
    return L


def markdown_table(names: Sequence[str], values: Sequence[float], n_joints: int) -> list[str]:
    """The contract table for docs/reliability.md."""
    L = ["| input (per joint) | unit | physical range | this spec | why | finite value outside the range |",
         "|---|---|---|---|---|---|"]
    def cell(text: str) -> str:  # a pipe would end the table cell, even inside a code span
        return text.replace("|", "\\|")

    for r in INPUTS:
        vals = sorted({_num(r.bound(joint_params(names, values, i))) for i in range(n_joints)})
        L.append(f"| `{r.port}.{r.field}` | {r.unit} | `{cell(r.range_text)}` | {' / '.join(vals)} | {r.meaning} | "
                 f"{cell(r.outside)}; `OK` or `ERR_RESULT` |")
    L += [
        "| `state` (62 values) | mixed | any finite values | – | what `init`/`step` wrote | "
        "non-finite: `ERR_STATE` |",
        "| `params` (153 values) | SI | finite; divisors and `u_max`, `tau_clamp` in [2^-40, 2^40] | "
        "`mrm_default_params` | parameter-only denominators stay normal numbers (Findings 3) | "
        "otherwise `ERR_PARAMS` |",
    ]
    return L
