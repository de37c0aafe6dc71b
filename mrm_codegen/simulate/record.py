"""The controller's inputs per sample, recorded from the reference closed loop: the sequence the
emulated target replays (tests/backends/test_firmware_qemu.py, the resource report of docs/embedded.md)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mrm_codegen.simulate.python_loop import run_python
from mrm_codegen.simulate.scenario import make_scenario
from mrm_codegen.spec.schema import Spec


@dataclass(frozen=True)
class ControllerInputs:
    """Per controller sample k: ``meas``/``ref`` the inputs of step k, ``state`` the state it starts from,
    ``u`` its command (all from the double-precision generated NumPy controller in the closed loop)."""

    meas: np.ndarray  # (K, meas size)
    ref: np.ndarray  # (K, ref size)
    state: np.ndarray  # (K, state size)
    u: np.ndarray  # (K, n)
    t: np.ndarray  # (K,) [s]
    collisions: list[tuple[float, float, int, float]]


def record_controller_inputs(spec: Spec, steps: int, seed: int | None = None) -> ControllerInputs:
    """The first ``steps`` samples of the proposed controller's closed loop on the reference plant (the
    spec's collision schedule, or ``seed``'s)."""
    T = spec.controller.sample_period
    s = make_scenario(spec, "proposed", steps * T, (), seed)
    rec: list[tuple[np.ndarray, np.ndarray]] = []
    log = run_python([s], "numpy", record=rec)[0]
    meas = np.stack([m[0] for m, _ in rec])
    ref = np.stack([r[0] for _, r in rec])
    return ControllerInputs(meas=meas[:steps], ref=ref[:steps], state=log.state[:steps], u=log.u[:steps],
                            t=log.t[:steps], collisions=log.collisions)
