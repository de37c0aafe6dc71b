"""The trajectory record of one closed-loop run."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np


@dataclass
class SimulationLog:
    """Samples at the controller instants t_k (every ``settings["log_every"]``-th sample).

    ``u``, ``diag`` and ``state`` are the controller's command, diagnostics and state *used* at t_k
    (state before the update). Plant truth ``q, qd`` is the state at t_k; ``qdd, tau_J, d_c, tau_ext``
    are evaluated at t_k with the command held over the preceding interval (what the torque sensor reads
    at the sample). ``collisions`` lists (t0, duration, joint (0-based), amplitude [Nm]).
    ``reference_amplitude`` is the reference's A_i of E23 (the spec's ``reference.amplitude``, signed), None
    for a log built by hand: the motion the run follows, however little of it a short run covers.
    """

    t: np.ndarray
    u: np.ndarray
    diag: np.ndarray
    diag_names: list[str]
    state: np.ndarray
    state_names: list[str]
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    tau_J: np.ndarray
    d_c: np.ndarray
    tau_ext: np.ndarray
    q_d: np.ndarray
    qd_d: np.ndarray
    collisions: list[tuple[float, float, int, float]]
    settings: dict[str, Any] = field(default_factory=dict)
    reference_amplitude: np.ndarray | None = None

    def diag_of(self, name: str, joint: int) -> np.ndarray:
        """Diagnostic ``name`` of joint ``joint`` (0-based), e.g. ``diag_of("e_iv", 0)``."""
        return self.diag[:, self.diag_names.index(f"j{joint + 1}_{name}")]

    def state_of(self, name: str, joint: int) -> np.ndarray:
        return self.state[:, self.state_names.index(f"j{joint + 1}_{name}")]

    @property
    def e(self) -> np.ndarray:
        """True position error q − q_d."""
        return self.q - self.q_d

    @property
    def edot(self) -> np.ndarray:
        """True velocity error q̇ − q̇_d."""
        return self.qd - self.qd_d
