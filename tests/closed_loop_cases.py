"""Spec variants for the closed-loop tests: collisions compressed into short runs, friction mismatch; and the
parameter perturbations a closed-loop bound must hold over (docs/simulation.md "Bounds over perturbations").

The quantised loop is chaotic at the encoder-count level: one differently rounded floor() changes every later
count, so a run is one draw of a distribution, and a machine whose least-squares fit of w_c0 (or whose libm)
differs in the last bits draws another. A bound a test asserts on a closed-loop quantity must therefore hold on
every case of :func:`perturbed_cases` (the worst case over the set), not only on this machine's run.
"""

from __future__ import annotations

import dataclasses
import itertools
from collections.abc import Iterator
from functools import cache

import numpy as np
from plant_cases import reference

#: the controller elements another machine can compute differently, by name fragment: the critic's initial
#: weights (a least-squares fit, A13: LAPACK/BLAS summation order) and the identifier's input scales and
#: centres (sin/cos, products with 2pi/period). The other gains are read from the spec: the same bits anywhere.
CONTROLLER_COMPUTED = ("w_c0", "id_scale", "id_c")
#: the plant: every element (the empty fragment matches every name). Most are read from the spec, but a few ulp
#: of a plant parameter stand for a last-bit difference anywhere in the plant's computation (libm sin/cos/tanh in
#: each RK4 step differ between machines), and they are what gives the float32 controller another draw: it
#: rounds its parameters to float, so their 1-4 double ulp almost always vanish (docs/simulation.md).
PLANT_ALL = ("",)
#: the seed of the perturbations' ulp counts and signs (issue 20)
PERTURBATION_SEED = 20


@dataclasses.dataclass(frozen=True)
class UlpPerturbation:
    """An ``edit_params`` (``mrm_codegen.simulate.scenario``): each selected element moved by k ulp,
    k uniform in {1, ..., max_ulps}, in a random direction, drawn from the fixed seed (PERTURBATION_SEED,
    ``index``, kind). Selected: a name containing one of the kind's fragments, and a value other than 0 and +-1
    (exact on every IEEE machine and libm, sin 0 and cos 0; nextafter(0) would be a denormal no machine
    computes). Frozen, so it is hashable and the cached baseline tuning accepts it."""

    index: int
    controller: tuple[str, ...] = CONTROLLER_COMPUTED
    plant: tuple[str, ...] = PLANT_ALL
    max_ulps: int = 4

    def selected(self, kind: str, names: tuple[str, ...], values: np.ndarray) -> np.ndarray:
        frags = self.controller if kind == "controller" else self.plant
        return np.array([any(f in nm for f in frags) and abs(v) not in (0.0, 1.0)
                         for nm, v in zip(names, values, strict=True)], dtype=bool)

    def __call__(self, kind: str, names: tuple[str, ...], values: np.ndarray) -> np.ndarray:
        rng = np.random.default_rng([PERTURBATION_SEED, self.index, 0 if kind == "controller" else 1])
        out = np.array(values, dtype=float)
        for i in np.flatnonzero(self.selected(kind, names, out)):
            k, towards = int(rng.integers(1, self.max_ulps + 1)), np.inf if rng.random() < 0.5 else -np.inf
            for _ in range(k):
                out[i] = np.nextafter(out[i], towards)
        return out

    def __str__(self) -> str:
        return f"ulp{self.index}"


def perturbations(count: int) -> tuple[UlpPerturbation | None, ...]:
    """This machine's run (None) and ``count`` perturbed ones."""
    return (None, *(UlpPerturbation(i) for i in range(count)))


def perturbed_cases(count: int, seeds: tuple[int | None, ...] = (None,)
                    ) -> Iterator[tuple[int | None, UlpPerturbation | None]]:
    """(collision seed, edit_params) pairs: every seed (None: the spec's) with this machine's parameters and
    with ``count`` perturbations."""
    yield from itertools.product(seeds, perturbations(count))


@cache
def shipped_run(method: str = "proposed", duration: float = 6.0, precision: str = "double",
                edit: UlpPerturbation | None = None, ablations: tuple[str, ...] = (),
                baseline_gains: tuple[float, ...] | None = None, seed: int | None = None):
    """One run of the shipped reference spec through the Python API, logged at 1 kHz, cached for the session
    (the CLI, report and figure tests check their bounds on the same perturbed runs; do not modify the log).
    ``seed`` replaces the spec's collision seed."""
    from mrm_codegen.simulate import run_closed_loop

    return run_closed_loop(reference(), method, duration, ablations, seed=seed, log_every=4, precision=precision,
                           edit_params=edit, baseline_gains=baseline_gains)


def case_id(case: tuple[int | None, UlpPerturbation | None]) -> str:
    seed, p = case
    return f"seed{'spec' if seed is None else seed}-{p or 'nominal'}"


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
