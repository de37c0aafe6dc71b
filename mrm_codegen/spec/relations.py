"""The spec rules on relations between fields (policy items 3 to 5 of :mod:`mrm_codegen.spec.loader`).

A single field's checks (schema, type, sign, finiteness) are the loader's; here are the rules that need
several fields of a built :class:`~mrm_codegen.spec.schema.Spec`: the divisors of the controller and the
plant (products of fields), the E9 tan clamp, the sampling (plant.dt divides T, cutoffs below Nyquist, at
least one sample) and the planar arm. Each failure raises one :class:`~mrm_codegen.errors.SpecError`
naming the field the user would edit.
"""

from __future__ import annotations

from typing import Any

from mrm_codegen.errors import SpecError
from mrm_codegen.spec import arm, schema

#: E9: largest c_F·τ_clamp; arctan of it stays below the tan-argument cap of (13)
#: (``symbolic.compliance.TAN_ARG_MAX`` = π/2 − 2⁻¹³, tan ≈ 8192), which float32 resolves.
TAN_PRODUCT_MAX = 8000.0
#: Normal IEEE-754 single range: the float32 build must hold every controller parameter and divisor.
FLT_MIN = 1.1754943508222875e-38
FLT_MAX = 3.4028234663852886e38
#: Plant RK4 sub-steps per controller sample; beyond this a simulation cannot finish (dt typo, e.g. "50 ns").
MAX_SUBSTEPS = 1_000_000


def joint_path(data: dict[str, Any] | None, dotted: str, i: int) -> str:
    """Path of joint i's value: ``x[i]`` if the spec wrote a list, ``x`` if it wrote one broadcast scalar
    (``x[i]`` when there is no document, e.g. a spec built in code)."""
    if data is None:
        return f"{dotted}[{i}]"
    node: Any = data
    for part in dotted.split("."):
        node = node.get(part) if isinstance(node, dict) else None
    return f"{dotted}[{i}]" if isinstance(node, list) else dotted


def plant_substeps(T: float, dt: float) -> int | None:
    """RK4 steps of ``dt`` per controller period ``T`` (zero-order hold), or None when dt does not divide
    T to 1e-9 relative. The one rule for the loader and the simulation's timing."""
    ratio = T / dt
    n = round(ratio)
    if dt > T or n < 1 or abs(ratio - n) > 1e-9 * max(1.0, ratio):
        return None
    return n


def _check_divisor(value: float, lo: float, hi: float, path: str, what: str, source: str) -> None:
    if not lo <= value <= hi:
        raise SpecError(path, value, f"{what} in [{lo:.3g}, {hi:.3g}]", source=source)


def check_relations(spec: schema.Spec, data: dict[str, Any] | None, source: str) -> None:
    """Relations between fields that single-field checks cannot see (the loader's policy items 3 to 5);
    ``data``, the parsed document, only shapes the field paths of messages (:func:`joint_path`)."""
    m, tc = spec.model, spec.plant.compliance
    for i in range(spec.n):
        # Divisors of the controller, held to the float32 range the generated float build computes in.
        _check_divisor(m.motor_inertia[i] * m.gear[i], FLT_MIN, FLT_MAX, joint_path(data, "model.motor_inertia", i),
                       "I_im*gear (B_i = 1/(I_im gear), (21))", source)
        _check_divisor(m.c_F[i] * m.e_F10[i], FLT_MIN, FLT_MAX, joint_path(data, "model.e_F10", i),
                       "c_F*e_F10 ((8) and (13) divide by it)", source)
        _check_divisor(m.c_W[i] * m.e_W10[i], FLT_MIN, FLT_MAX, joint_path(data, "model.e_W10", i),
                       "c_W*e_W10 ((11) divides by it)", source)
        _check_divisor(2.0 * spec.gains.gamma_p[i] ** 2, FLT_MIN, FLT_MAX, joint_path(data, "gains.gamma_p", i),
                       "2*gamma_p^2 ((65) divides by it)", source)
        # E9: the tan clamp of (13) must stay resolvable in float32 (TAN_PRODUCT_MAX).
        if not m.c_F[i] * m.tau_clamp[i] <= TAN_PRODUCT_MAX:
            raise SpecError(joint_path(data, "model.tau_clamp", i), m.tau_clamp[i],
                            f"c_F*tau_clamp <= {TAN_PRODUCT_MAX:g} (the tan argument of (13) stays below pi/2 "
                            f"in float32, E9; here c_F = {m.c_F[i]:g} 1/Nm)", source=source)
        # The plant runs in double only.
        _check_divisor(tc.c_F[i] * tc.e_F10[i], 2.3e-308, 1.7e308, joint_path(data, "plant.compliance.e_F10", i),
                       "c_F*e_F10 ((8) divides by it)", source)
        _check_divisor(tc.c_W[i] * tc.e_W10[i], 2.3e-308, 1.7e308, joint_path(data, "plant.compliance.e_W10", i),
                       "c_W*e_W10 ((11) divides by it)", source)
        # The degraded mode's safe torque reaches the motor as is: it must be a command (71) could give.
        if not abs(spec.degraded.safe_torque[i]) <= m.u_max[i]:
            raise SpecError(joint_path(data, "degraded.safe_torque", i), spec.degraded.safe_torque[i],
                            f"|safe_torque| <= model.u_max = {m.u_max[i]:g} Nm (the saturation (71))", source=source)
    for name in ("amplitude", "duration", "gap"):
        lo, hi = getattr(spec.plant.collisions, name)
        if lo > hi:
            raise SpecError(f"plant.collisions.{name}", [lo, hi], "[min, max] with min <= max", source=source)
    T, dt = spec.controller.sample_period, spec.plant.dt
    ratio = T / dt
    if plant_substeps(T, dt) is None:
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
    _check_planar(spec, source)


def _check_planar(spec: schema.Spec, source: str) -> None:
    """Every command refuses what no command can build: without a URDF, a non-planar arm has no geometry
    (:func:`mrm_codegen.spec.arm.require_planar`, one validation for generate, verify and simulate). A URDF arm
    (``robot.urdf``) is spatial by construction."""
    if spec.robot.urdf:
        return
    arm.require_planar(spec, source)
