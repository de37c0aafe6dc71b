"""A simulation that diverges on a valid spec is a result, not a crash: when, at which joint, and why.

The compiled loop stops at the first sample where the controller reports a non-OK status or the plant or
controller state stops being finite, and returns what it saw (:data:`KIND_*`, the status code, the
failing sample's measurement and reference). :func:`locate` turns that into a :class:`Divergence`: the
joint is the first one whose values are not finite — in the plant or controller state, or, for a
controller status, in the outputs of the generated NumPy step re-run on the same inputs (the C flat API
zeroes its outputs on error, so they cannot tell).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

#: what stopped the loop (the first element of the loop's ``fail`` buffer)
KIND_INIT, KIND_STEP, KIND_STATE = 1, 2, 3


@dataclass(frozen=True)
class Divergence:
    method: str
    t_s: float  # the sample time at which the run stopped
    joint: int | None  # 1-based; None when no single value could be blamed
    reason: str

    def as_json(self) -> dict[str, object]:
        """The ``diverged`` entry of metrics.json (``joint`` 1-based or null)."""
        return {"t_s": self.t_s, "joint": self.joint, "reason": self.reason}

    def line(self) -> str:
        where = f"joint {self.joint}" if self.joint is not None else "joint not located"
        return f"{self.method} diverged at t = {self.t_s:.6g} s ({where}, {self.reason})"


class SimulationDiverged(RuntimeError):
    """Raised by the compiled loop; carries the :class:`Divergence`."""

    def __init__(self, divergence: Divergence) -> None:
        self.divergence = divergence
        super().__init__(divergence.line())


def first_joint(names: Sequence[str], values: np.ndarray) -> int | None:
    """1-based joint of the first non-finite value (names ``j<i>_...``; None if all are finite)."""
    bad = np.flatnonzero(~np.isfinite(np.asarray(values, dtype=float).ravel()))
    for k in bad:
        head = names[k].split("_", 1)[0]
        if head.startswith("j") and head[1:].isdigit():
            return int(head[1:])
    return None


def status_reason(status: int, codes: Sequence[tuple[int, str, str]], where: str) -> str:
    name = next((f"{s}: {m}" for v, s, m in codes if v == status), f"status {status}")
    return f"controller {where} returned {name}"


def locate_status(rerun: Callable[[], Sequence[np.ndarray]], out_names: Sequence[Sequence[str]],
                  inputs: Sequence[tuple[Sequence[str], np.ndarray]]) -> int | None:
    """Joint of a controller error: a non-finite input, else the first non-finite output of ``rerun``."""
    for names, values in inputs:
        j = first_joint(names, values)
        if j is not None:
            return j
    with np.errstate(all="ignore"):
        outs = rerun()
    for names, values in zip(out_names, outs, strict=True):
        j = first_joint(names, values)
        if j is not None:
            return j
    return None
