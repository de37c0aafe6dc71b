"""Spec variants for the closed-loop tests: collisions compressed into short runs, friction mismatch."""

from __future__ import annotations

import dataclasses

from plant_cases import reference


def with_collisions(spec=None, mode: str = "A", start: float = 0.1, gap: tuple[float, float] = (0.1, 0.2),
                    amplitude: tuple[float, float] | None = None, duration: tuple[float, float] | None = None,
                    seed: int | None = None):
    s = spec or reference()
    c = s.plant.collisions
    c = dataclasses.replace(c, mode=mode, start=start, gap=gap, amplitude=amplitude or c.amplitude,
                            duration=duration or c.duration, seed=c.seed if seed is None else seed)
    return dataclasses.replace(s, plant=dataclasses.replace(s.plant, collisions=c))


def with_friction_mismatch(spec, fractions: tuple[float, float, float, float]):
    """True friction = estimate + fraction·ρ for (f_b, f_c, f_s, f_τ), floored at 0 (docs/plant.md §3: |Δ| ≤ ρ)."""
    m, b = spec.model, spec.bounds
    pairs = ((m.fb, b.rho_fb), (m.fc, b.rho_fc), (m.fs, b.rho_fs), (m.ftau, b.rho_ftau))
    fb, fc, fs, ftau = (tuple(max(0.0, e + f * r) for e, r in zip(est, rho, strict=True))
                        for (est, rho), f in zip(pairs, fractions, strict=True))
    fr = dataclasses.replace(spec.plant.friction, fb=fb, fc=fc, fs=fs, ftau=ftau)
    return dataclasses.replace(spec, plant=dataclasses.replace(spec.plant, friction=fr))


def without_saturation(spec):
    return dataclasses.replace(spec, model=dataclasses.replace(spec.model, u_max=(1e3,) * spec.n))
