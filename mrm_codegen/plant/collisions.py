"""Environmental collisions (docs/plant.md §4): smooth half-sine pulses at seeded random times.

Mode A puts the pulse on the motor side as d_ic of (15)/(19) (|d_ic| ≤ ρ_dic); mode B applies it on the
link side as τ_ext; "none" is the collision-free run. Pulses never overlap (each gap starts when the
previous pulse ends), so at most one is active at a time and the plant sees one pulse row per sample.
The shape is smooth (E21): a sin(π s), s = clip((t − t0)/D, 0, 1), which is exactly 0 outside the pulse.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import sympy as sp

from mrm_codegen.spec.schema import Collisions
from mrm_codegen.symbolic.ir import Port, PortBuilder

Expr = sp.Expr


@dataclass(frozen=True)
class Pulse:
    t0: float
    duration: float
    joint: int  # 0-based
    amplitude: float  # signed, Nm (motor side in mode A, link side in mode B)


def half_sine(t: Expr, t0: Expr, duration: Expr, amplitude: Expr) -> Expr:
    """a sin(π clip((t − t0)/D, 0, 1)): C¹ at the ends up to the sine's slope, zero outside [t0, t0 + D]."""
    s = sp.Min(sp.Max((t - t0) / duration, 0), 1)
    return amplitude * sp.sin(sp.pi * s)


def schedule(c: Collisions, n: int, duration: float, seed: int | None = None) -> list[Pulse]:
    """Random pulses on [start, duration): gap, duration, amplitude uniform in their ranges; joint and sign
    uniform. ``seed`` overrides the spec's seed. Mode "none" gives no pulses."""
    if c.mode == "none":
        return []
    rng = np.random.default_rng(c.seed if seed is None else seed)
    out: list[Pulse] = []
    t = c.start
    while True:
        dur = float(rng.uniform(*c.duration))
        amp = float(rng.uniform(*c.amplitude))
        sign = 1.0 if rng.random() < 0.5 else -1.0
        joint = int(rng.integers(n))
        gap = float(rng.uniform(*c.gap))
        if t + dur > duration:
            break
        out.append(Pulse(t, dur, joint, sign * amp))
        t += dur + gap
    return out


def pulse_port(n: int) -> tuple[Port, dict[str, list[Expr] | Expr]]:
    pb = PortBuilder("pulse", "the active collision pulse (zero amplitudes when none)")
    t0 = pb.add("pulse_t0", "s", "pulse start")
    dur = pb.add("pulse_duration", "s", "pulse duration")
    a_m = [pb.add(f"pulse_j{i + 1}_motor", "Nm", "motor-side amplitude (mode A, d_ic)") for i in range(n)]
    a_l = [pb.add(f"pulse_j{i + 1}_link", "Nm", "link-side amplitude (mode B, tau_ext)") for i in range(n)]
    return pb.freeze(), {"t0": t0, "duration": dur, "motor": a_m, "link": a_l}


def disturbances(pulse: dict, t: Expr) -> tuple[list[Expr], list[Expr]]:
    """(d_c, τ_ext) per joint at time t."""
    d_c = [half_sine(t, pulse["t0"], pulse["duration"], a) for a in pulse["motor"]]
    tau_ext = [half_sine(t, pulse["t0"], pulse["duration"], a) for a in pulse["link"]]
    return d_c, tau_ext


def pulse_rows(pulses: list[Pulse], n: int, mode: str) -> np.ndarray:
    """One row per pulse, in the layout of :func:`pulse_port`; row 0 is the zero pulse."""
    rows = np.zeros((len(pulses) + 1, 2 + 2 * n))
    rows[0, 1] = 1.0  # any positive duration: amplitudes are zero
    for k, p in enumerate(pulses, start=1):
        rows[k, 0], rows[k, 1] = p.t0, p.duration
        rows[k, (2 if mode == "A" else 2 + n) + p.joint] = p.amplitude
    return rows


def active_row(pulses: list[Pulse], t_start: np.ndarray, t_end: np.ndarray) -> np.ndarray:
    """Index into :func:`pulse_rows` of the pulse overlapping each interval [t_start, t_end] (0: none)."""
    idx = np.zeros(len(t_start), dtype=np.int64)
    for k, p in enumerate(pulses, start=1):
        idx[(t_end >= p.t0) & (t_start <= p.t0 + p.duration)] = k
    return idx
