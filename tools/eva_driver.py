"""Eva drivers for the generated C: one ``main`` per analysed function, with the input contract's boxes.

Used by ``tools/eva.py``. A driver is a C file that the analysis compiles together with the generated
library (``generated/c/mrm_aci.c`` or ``mrm_aci_f32.c``). It sets every input element, one statement
each (no loop, so Eva keeps each element's own interval and never sees an uninitialised one), calls one
function, and shows what Eva concluded about the result through ``Frama_C_show_each_*``.

The initial state Eva is given (docs/reliability.md, "Absence of run-time errors"):

- ``params``: the spec's values (``<prefix>default_params``), the parameters the contract's guarantees
  are stated for; a component law's ``jparams``: joint 1's block of the same values.
- ``meas``/``ref``: every element anywhere in its physical range (``backends.contract.INPUTS``), i.e.
  the whole contract box; in float, the float roundings of that box (a caller's double in range rounds
  to a float in ``[-fl(bound), fl(bound)]``, since rounding to nearest is monotone).
- ``state`` and a component law's internal inputs (weights, filtered signals, activations): every
  element in ``[-S, S]``. The contract admits *any* finite state; ``S`` is the analysis' choice
  (``--state-bound``), and the run with ``S`` = the largest finite value shows what happens beyond.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from mrm_codegen.backends.contract import INPUTS, joint_params

#: The precisions of the generated library: (manifest key, C type, source file, header, prefix).
PRECISIONS: dict[str, tuple[str, str, str, str]] = {
    "double": ("double", "mrm_aci.c", "mrm_aci.h", "mrm_"),
    "single": ("float", "mrm_aci_f32.c", "mrm_aci_f32.h", "mrm_f32_"),
}

#: Models of the libm calls the generated C makes, for the analysis only. Frama-C 25 has neither code
#: nor a specification for fmin/fmax (Eva would then assume any result) and only "finite" for tan;
#: exp, atan, sqrt are Eva built-ins and fabs has an exact ACSL contract. The min/max models are C99's
#: for non-NaN arguments, which is all they can receive: Eva raises an alarm on a non-finite value
#: before it reaches them. tan: Eva's sin/cos built-ins give [-1, 1] for a wide interval, so tan is
#: modelled by its bound on the E9 cap of (13): the argument must lie in [-cap, cap] (an assertion Eva
#: checks; cap = pi/2 - 2^-13 as printed in the code), where |tan| <= tan(cap) = 8191.99996 (double) or
#: tan(1.5706743f) = 8194.93 (the float cap rounds up); the bounds 8193 / 8196 leave far more than
#: libm's few-ulp error. The torque estimate is then bounded by 8193/c_F, not tau_clamp: coarse, finite.
LIBM_MODELS: dict[str, str] = {
    "double": """\
double fmin(double a, double b) { return a < b ? a : b; }
double fmax(double a, double b) { return a > b ? a : b; }
double tan(double x)
{
    /*@ assert tan_argument_capped: -1.5706742564823966 <= x <= 1.5706742564823966; */
    return Frama_C_double_interval(-8193.0, 8193.0);
}
""",
    "float": """\
float fminf(float a, float b) { return a < b ? a : b; }
float fmaxf(float a, float b) { return a > b ? a : b; }
float tanf(float x)
{
    /*@ assert tan_argument_capped: -1.5706743f <= x <= 1.5706743f; */
    return Frama_C_float_interval(-8196.0f, 8196.0f);
}
""",
}


@dataclass(frozen=True)
class Box:
    """The interval ``[lo, hi]`` of one input element, and where the bound comes from."""

    lo: float
    hi: float
    why: str  # "contract meas.q_link", "default params", "state bound S" ...


@dataclass(frozen=True)
class Driver:
    """One analysis: its name, the library it analyses and the C text of its ``main``."""

    name: str
    precision: str  # "double" or "single"
    function: str  # the analysed C function
    source: str  # generated/c/<file> the driver is analysed with
    text: str
    boxes: dict[str, tuple[float, float]]  # port -> the hull of its elements' boxes (for the report)


def round_to(ctype: str, x: float) -> float:
    """``x`` rounded to nearest in ``ctype`` (the caller's conversion of an exact bound)."""
    return float(np.float32(x)) if ctype == "float" else float(x)


def literal(ctype: str, x: float) -> str:
    """A C literal that denotes exactly ``x`` (already a value of ``ctype``)."""
    text = f"{x:.9g}" if ctype == "float" else repr(x)
    if not any(c in text for c in ".en"):  # "2" is an int in C: "2.0"
        text += ".0"
    return text + "f" if ctype == "float" else text


def largest(ctype: str) -> float:
    return float(np.finfo(np.float32).max) if ctype == "float" else float(np.finfo(np.float64).max)


def contract_boxes(port: str, n_joints: int, names: Sequence[str], values: Sequence[float],
                   ctype: str, joints: Sequence[int] | None = None) -> list[Box]:
    """The contract box of a ``meas``/``ref`` port (joint-major), rounded to ``ctype``."""
    out = []
    for i in (range(n_joints) if joints is None else joints):
        jp = joint_params(names, values, i)
        for r in INPUTS:
            if r.port == port:
                b = round_to(ctype, r.bound(jp))
                out.append(Box(-b, b, f"contract {port}.{r.field}"))
    return out


def symmetric(n: int, bound: float, why: str) -> list[Box]:
    return [Box(-bound, bound, why) for _ in range(n)]


#: State fields with a bound that holds for every state init and step write (what the contract's
#: "what init/step wrote" gives), instead of the analysis' [-S, S]: field -> (bound, why).
#: pos_prev is a copy of the last accepted q_link (a contract input); the identifier weights are
#: projected onto ||w_iv|| <= W_bar by (42), so each element is within W_bar (with a rounding margin).
def state_boxes(state_names: Sequence[str], names: Sequence[str], values: Sequence[float], ctype: str,
                state_bound: float) -> list[Box]:
    q_link = next(r for r in INPUTS if r.port == "meas" and r.field == "q_link")
    out = []
    for sname in state_names:
        joint, fname = sname.split("_", 1)
        jp = joint_params(names, values, int(joint[1:]) - 1)
        if fname == "pos_prev":
            b = round_to(ctype, q_link.bound(jp))
            out.append(Box(-b, b, "state pos_prev: the last accepted meas.q_link"))
        elif fname.startswith("w_iv_"):
            b = round_to(ctype, jp["W_bar"] * (1.0 + 2.0**-10))
            out.append(Box(-b, b, "state w_iv: projected onto ||w_iv|| <= W_bar (42), + 2^-10 for rounding"))
        else:
            out.append(Box(-state_bound, state_bound, f"state {fname}: bound S"))
    return out


def _fill(ctype: str, var: str, boxes: Sequence[Box]) -> list[str]:
    fn = "Frama_C_float_interval" if ctype == "float" else "Frama_C_double_interval"
    lines = []
    for k, b in enumerate(boxes):
        if b.lo == b.hi:
            lines.append(f"    {var}[{k}] = {literal(ctype, b.lo)};  /* {b.why} */")
        else:
            lines.append(f"    {var}[{k}] = {fn}({literal(ctype, b.lo)}, {literal(ctype, b.hi)});  /* {b.why} */")
    return lines


def _hull(boxes: Sequence[Box]) -> tuple[float, float]:
    return (min(b.lo for b in boxes), max(b.hi for b in boxes))


def _prologue(precision: str, what: str) -> list[str]:
    ctype, source, header, _ = PRECISIONS[precision]
    return [
        f"/* Eva driver (generated by tools/eva.py; do not edit): {what}, analysed with generated/c/{source}. */",
        "#include <float.h>",
        "#include <math.h>",
        '#include "__fc_builtin.h"',
        f'#include "{header}"',
        "",
        "/* libm models for the analysis (tools/eva_driver.py LIBM_MODELS says why) */",
        *LIBM_MODELS[ctype].splitlines(),
        "",
    ]


def flat_driver(precision: str, function: str, n_joints: int, names: Sequence[str],
                values: Sequence[float], state_names: Sequence[str], state_bound: float) -> Driver:
    """A driver of the flat API: ``aci_init`` (``function == "init"``), ``aci_step`` from a state box
    (``"step"``), ``aci_init`` followed by ``aci_step`` (``"init_step"``: the state init wrote), or
    ``aci_step_degraded`` from a state box and a degraded struct anywhere in its range (``"step_degraded"``;
    ``"step_degraded_error"``: the same with T = 0, so every call takes the hold/ramp/safe rule), or
    ``aci_prepare`` then ``aci_step_prepared`` from a state box (``"step_prepared"``)."""
    ctype, source, _, prefix = PRECISIONS[precision]
    if function.startswith("step_degraded"):
        return _degraded_driver(precision, function, n_joints, names, values, state_names, state_bound)
    meas = contract_boxes("meas", n_joints, names, values, ctype)
    ref = contract_boxes("ref", n_joints, names, values, ctype)
    state = state_boxes(state_names, names, values, ctype, state_bound)
    L = _prologue(precision, f"{prefix}aci_{function}, params = the spec's values, meas/ref = the contract box")
    L += ["int main(void)", "{",
          f"    {prefix}params p;", f"    {prefix}meas m;", f"    {prefix}ref r;", f"    {prefix}state s;",
          f"    {prefix}output o;", "    int status;", f"    {prefix}default_params(&p);"]
    L += _fill(ctype, "m.v", meas) + _fill(ctype, "r.v", ref)
    boxes = {"meas": _hull(meas), "ref": _hull(ref)}
    if function == "step":
        L += _fill(ctype, "s.v", state)
        boxes["state"] = _hull(state)
        L += [f"    status = {prefix}aci_step(&p, &s, &m, &r, &o);"]
        analysed = f"{prefix}aci_step"
    elif function == "step_prepared":
        # the prepared step (issue 15): prepare from the spec's values, then the step from the state box
        L += _fill(ctype, "s.v", state)
        boxes["state"] = _hull(state)
        L += [f"    {prefix}prepared q;", f"    status = {prefix}aci_prepare(&p, &q);",
              "    Frama_C_show_each_prepare_status(status);",
              f"    status = {prefix}aci_step_prepared(&p, &q, &s, &m, &r, &o);"]
        analysed = f"{prefix}aci_prepare + {prefix}aci_step_prepared"
    elif function == "init":
        L += [f"    status = {prefix}aci_init(&p, &m, &r, &s);"]
        analysed = f"{prefix}aci_init"
    else:
        L += [f"    status = {prefix}aci_init(&p, &m, &r, &s);",
              "    Frama_C_show_each_init_status(status);"]
        # a second sample anywhere in the contract box, independent of the first
        L += _fill(ctype, "m.v", meas) + _fill(ctype, "r.v", ref)
        L += [f"    status = {prefix}aci_step(&p, &s, &m, &r, &o);"]
        analysed = f"{prefix}aci_init + {prefix}aci_step"
    L += ["    Frama_C_show_each_status(status);"]
    if function != "init":
        # u, and the signals the critic update (57) is bounded with (eva_critic, docs/reliability.md)
        L += [f"    Frama_C_show_each_{what}(o.f.j{j + 1}_{what});"
              for what in ("u", "l", "ldot", "U") for j in range(n_joints)]
    L += ["    return status;", "}", ""]
    return Driver(f"{function}_{precision}", precision, analysed, source, "\n".join(L), boxes)


def _degraded_driver(precision: str, function: str, n_joints: int, names: Sequence[str],
                     values: Sequence[float], state_names: Sequence[str], state_bound: float) -> Driver:
    """``aci_step_degraded``: params, meas/ref and state as for ``"step"``; the degraded struct from
    ``degraded_init`` (the spec's K, Rh, H, R, F, u_safe) with the counter m anywhere in [0, K + Rh + H + R]
    (m = 0: the plain step; m > 0: the resume through init; saturated at K + Rh + H + R) and each u_last and
    u_hold in [-u_max, u_max] (the last OK step's torque, saturated by (71); the holding torque, clamped to
    u_max). ``"step_degraded_error"`` sets T = 0 (a divisor out of check_params' range: ERR_PARAMS on every
    path), so Eva analyses the rule's arithmetic for every m."""
    ctype, source, _, prefix = PRECISIONS[precision]
    macro = prefix.upper()
    meas = contract_boxes("meas", n_joints, names, values, ctype)
    ref = contract_boxes("ref", n_joints, names, values, ctype)
    state = state_boxes(state_names, names, values, ctype, state_bound)
    u_last = [Box(-(b := round_to(ctype, joint_params(names, values, j)["u_max"])), b,
                  f"degraded u_last of joint {j + 1}: within u_max (71)") for j in range(n_joints)]
    u_hold = [Box(-(b := round_to(ctype, joint_params(names, values, j)["u_max"])), b,
                  f"degraded u_hold of joint {j + 1}: clamped to u_max") for j in range(n_joints)]
    error = function == "step_degraded_error"
    L = _prologue(precision, f"{prefix}aci_step_degraded, params = the spec's values{' but T = 0' if error else ''}, "
                  "meas/ref = the contract box, m in [0, K + Rh + H + R], |u_last|, |u_hold| <= u_max")
    L += ["int main(void)", "{",
          f"    {prefix}params p;", f"    {prefix}meas m;", f"    {prefix}ref r;", f"    {prefix}state s;",
          f"    {prefix}output o;", f"    {prefix}degraded dg;", "    int status;", f"    {prefix}default_params(&p);"]
    if error:
        L.append(f"    p.v[{list(names).index('T')}] = {literal(ctype, 0.0)};  /* T = 0: ERR_PARAMS */")
    L += _fill(ctype, "m.v", meas) + _fill(ctype, "r.v", ref) + _fill(ctype, "s.v", state)
    L += [f"    {prefix}degraded_init(&dg);",
          f"    dg.n_bad = Frama_C_long_interval(0L, {macro}DEGRADED_HOLD_PERIODS + "
          f"{macro}DEGRADED_HOLDING_RAMP_PERIODS + {macro}DEGRADED_HOLDING_PERIODS + {macro}DEGRADED_RAMP_PERIODS);"]
    L += _fill(ctype, "dg.u_last", u_last) + _fill(ctype, "dg.u_hold", u_hold)
    L += [f"    status = {prefix}aci_step_degraded(&p, &s, &m, &r, &dg, &o);", "    Frama_C_show_each_status(status);",
          "    Frama_C_show_each_n_bad(dg.n_bad);"]
    L += [f"    Frama_C_show_each_u(o.f.j{j + 1}_u);" for j in range(n_joints)]
    if not error:  # the critic signals, as for "step" (eva_critic bounds (57) with them)
        L += [f"    Frama_C_show_each_{what}(o.f.j{j + 1}_{what});"
              for what in ("l", "ldot", "U") for j in range(n_joints)]
    L += ["    return status;", "}", ""]
    # the counter's box [0, K + Rh + H + R] is written with the header's macros (not a float hull)
    boxes = {"meas": _hull(meas), "ref": _hull(ref), "state": _hull(state), "u_last": _hull(u_last),
             "u_hold": _hull(u_hold)}
    return Driver(f"{function}_{precision}", precision, f"{prefix}aci_step_degraded", source, "\n".join(L), boxes)


#: Component inputs that carry contract signals: port -> the contract port whose joint-1 box they take.
CONTRACT_PORTS = {("torque_estimate", "meas"): "meas", ("u1", "ref"): "ref"}


def component_driver(precision: str, fn: Mapping, n_joints: int, names: Sequence[str],
                     values: Sequence[float], state_bound: float) -> Driver:
    """A driver of one component law's ``<prefix><name>_eval`` (manifest entry ``fn``): ``jparams`` =
    joint 1's spec values, contract ports = joint 1's contract box, other inputs in ``[-S, S]``."""
    ctype, source, _, prefix = PRECISIONS[precision]
    name = fn["name"]
    L = _prologue(precision, f"component law {name} ({', '.join(fn['equations'])})")
    L += ["int main(void)", "{"]
    args, boxes = [], {}
    for port in fn["inputs"]:
        pname, size = port["name"], port["size"]
        L.append(f"    {ctype} {pname}[{size}];")
    for port in fn["outputs"]:
        L.append(f"    {ctype} out_{port['name']}[{port['size']}];")
    for port in fn["inputs"]:
        pname, size = port["name"], port["size"]
        if pname == "jparams":
            jp = joint_params(names, values, 0)
            vals = [values[names.index("T")] if s["name"] == "T" else jp[s["name"]] for s in port["signals"]]
            bx = [Box(round_to(ctype, v), round_to(ctype, v), f"default params j1_{s['name']}")
                  for v, s in zip(vals, port["signals"], strict=True)]
        elif (name, pname) in CONTRACT_PORTS:
            bx = contract_boxes(CONTRACT_PORTS[name, pname], n_joints, names, values, ctype, joints=[0])
        else:
            bx = symmetric(size, state_bound, f"internal input {pname}: bound S")
        if len(bx) != size:
            raise ValueError(f"{name}.{pname}: {len(bx)} boxes for {size} elements")
        L += _fill(ctype, pname, bx)
        boxes[pname] = _hull(bx)
        args.append(pname)
    args += [f"out_{p['name']}" for p in fn["outputs"]]
    L.append(f"    {prefix}{name}_eval({', '.join(args)});")
    for port in fn["outputs"]:
        L += [f"    Frama_C_show_each_{port['name']}(out_{port['name']}[{k}]);" for k in range(port["size"])]
    L += ["    return 0;", "}", ""]
    return Driver(f"{name}_{precision}", precision, f"{prefix}{name}_eval", source, "\n".join(L), boxes)


def split_driver(precision: str, fn: Mapping, names: Sequence[str], values: Sequence[float],
                 port: str, pieces: Sequence[tuple[float, float]], joint: int) -> Driver:
    """A driver that calls one component law once per piece of a split box of its one-element input
    ``port`` (``jparams``: joint ``joint``'s spec values, 0-based), showing each output per piece."""
    ctype, source, _, prefix = PRECISIONS[precision]
    name = fn["name"]
    (other,) = [p for p in fn["inputs"] if p["name"] != port]
    (out,) = fn["outputs"]
    jp = joint_params(names, values, joint)
    vals = [values[names.index("T")] if s["name"] == "T" else jp[s["name"]] for s in other["signals"]]
    L = _prologue(precision, f"component law {name} over {len(pieces)} pieces of its {port} box")
    L += ["int main(void)", "{", f"    {ctype} {port}[1];", f"    {ctype} {other['name']}[{other['size']}];",
          f"    {ctype} y[{out['size']}];"]
    L += _fill(ctype, other["name"], [Box(round_to(ctype, v), round_to(ctype, v), "default params") for v in vals])
    fn_ = "Frama_C_float_interval" if ctype == "float" else "Frama_C_double_interval"
    for lo, hi in pieces:
        L.append(f"    {port}[0] = {fn_}({literal(ctype, lo)}, {literal(ctype, hi)});")
        L.append(f"    {prefix}{name}_eval({port}, {other['name']}, y);")
        L += [f"    Frama_C_show_each_piece_{k}(y[{k}]);" for k in range(out["size"])]
    L += ["    return 0;", "}", ""]
    lo, hi = pieces[0][0], pieces[-1][1]
    return Driver(f"{name}_{precision}_j{joint + 1}_split", precision, f"{prefix}{name}_eval", source, "\n".join(L),
                  {port: (lo, hi)})
