"""Shared helpers of the plant tests: specs with switched-off effects and compiled plant functions."""

from __future__ import annotations

import dataclasses
from functools import cache

import numpy as np
from tests_paths import SPECS

from mrm_codegen.backends.casadi import batched
from mrm_codegen.plant import PlantStructure, build_energy, build_gravity, build_outputs, build_rk4, build_sensors
from mrm_codegen.plant.parameters import plant_param_values
from mrm_codegen.spec import load_spec

N = 2


@cache
def reference():
    return load_spec(SPECS / "reference.toml")


def frictionless(spec, damping: float = 0.0):
    """No friction, no ripple, no torsional damping: the plant is conservative."""
    f = spec.plant.friction
    z = (0.0,) * spec.n
    fr = dataclasses.replace(f, fb=z, fc=z, fs=z, position_amplitude=z)
    comp = dataclasses.replace(spec.plant.compliance, damping_ratio=damping)
    return dataclasses.replace(spec, plant=dataclasses.replace(spec.plant, friction=fr, compliance=comp))


@cache
def functions(level: str, quantised: bool = True):
    ps = PlantStructure(N, level, quantised)
    # evaluated by CasADi's VM, as the Python simulation's plant (mrm_codegen.backends.casadi.batched)
    return (batched(build_rk4(ps)), batched(build_outputs(ps)), batched(build_sensors(ps)),
            batched(build_energy(ps)), batched(build_gravity(ps)), ps)


def params(spec) -> np.ndarray:
    return np.array(plant_param_values(spec))


NO_PULSE = np.array([0.0, 1.0, 0.0, 0.0, 0.0, 0.0])


def integrate(level: str, spec, x0: np.ndarray, u: np.ndarray, t_end: float, h: float,
              pulse: np.ndarray = NO_PULSE) -> np.ndarray:
    rk4 = functions(level)[0]
    p = params(spec)
    x = np.array(x0, dtype=float)
    for k in range(int(round(t_end / h))):
        x = rk4(x, u, [k * h, h], pulse, p)[0]
    return x


def state(level: str, q, qd, omega_m=None, tau_J=None) -> np.ndarray:
    """Plant state vector in the layout of PlantStructure.state_fields (per joint)."""
    out = []
    for i in range(N):
        out += [q[i], qd[i]]
        if level == "P1":
            out += [omega_m[i], tau_J[i]]
    return np.array(out, dtype=float)
