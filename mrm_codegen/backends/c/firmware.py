"""The test firmware the project writes to run a generated library on an emulated Cortex-M: a startup
file (vector table, FPU enable, .data/.bss), a linker script for the QEMU board and a semihosting
``main`` that streams a recorded input sequence from the host through init and step and streams the
outputs back (``mrm_codegen.backends.cross`` builds and runs it)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from mrm_codegen.backends.c.targets import Target
from mrm_codegen.backends.c.text import render
from mrm_codegen.symbolic.ir import Function

#: file names of the semihosting streams, relative to QEMU's working folder
INPUT = "fw_inputs.bin"
OUTPUT = "fw_outputs.bin"
#: "MRMI" little endian: the first word of the input stream
MAGIC = 0x494D524D


def stream_dtype(real: str) -> str:
    """NumPy type of the streams for the library's C type (``float`` or ``double``), little endian."""
    return {"float": "<f4", "double": "<f8"}[real]


def firmware_files(t: Target, basename: str, prefix: str, real: str) -> dict[str, str]:
    """``fw_startup.c``, ``fw_main.c`` and ``fw.ld`` for library ``basename`` (C prefix ``prefix``, C type
    ``real``)."""
    return {
        "fw_startup.c": render("firmware_startup.c.in", {"DESCRIPTION": t.description, "MACHINE": t.qemu_machine}),
        "fw.ld": render("firmware.ld.in", {"DESCRIPTION": t.description, "MACHINE": t.qemu_machine}),
        "fw_main.c": render("firmware_main.c.in", {"BASENAME": basename, "P": prefix, "PU": prefix.upper(),
                                                   "INPUT": INPUT, "OUTPUT": OUTPUT, "CT": real}),
    }


@dataclass(frozen=True)
class FirmwareRun:
    """What the firmware wrote: ``state0`` (init), per step the free-running ``status`` and ``u``, with
    replay ``u_replay``, ``state_next``, ``diag`` (the step from the given state), ``state_final`` and
    ``stack_used`` (bytes of stack the whole run reached, measured by the painted RAM)."""

    state0: np.ndarray
    status: np.ndarray
    u: np.ndarray
    state_final: np.ndarray
    stack_used: int
    u_replay: np.ndarray | None = None
    state_next: np.ndarray | None = None
    diag: np.ndarray | None = None


def encode_inputs(meas: np.ndarray, ref: np.ndarray, state: np.ndarray | None = None, real: str = "float"
                  ) -> bytes:
    """The input stream of ``fw_main.c`` (rounded to the library's type ``real``)."""
    cols = [meas, ref] + ([state] if state is not None else [])
    k = meas.shape[0]
    if any(c.ndim != 2 or c.shape[0] != k for c in cols):
        raise ValueError("meas, ref and state must be (steps, size) arrays of the same length")
    header = np.array([MAGIC, k, int(state is not None)], dtype="<u4").tobytes()
    return header + np.concatenate(cols, axis=1).astype(stream_dtype(real)).tobytes()


def decode_outputs(raw: bytes, steps: int, sizes: dict[str, int], replay: bool, real: str = "float"
                   ) -> FirmwareRun:
    """Split the output stream; ``sizes``: the port sizes of ``state``, ``u`` and ``diag``."""
    ns, nu, nd = sizes["state"], sizes["u"], sizes["diag"]
    per = 1 + nu + ((nu + ns + nd) if replay else 0)
    words = np.frombuffer(raw, dtype=stream_dtype(real))
    if words.size != ns + steps * per + ns + 1:
        raise ValueError(f"firmware output: {words.size} words, expected {ns + steps * per + ns + 1}")
    rec = words[ns:ns + steps * per].reshape(steps, per)
    run = FirmwareRun(state0=words[:ns].copy(), status=rec[:, :1].copy().view("<u4")[:, 0], u=rec[:, 1:1 + nu].copy(),
                      state_final=words[-ns - 1:-1].copy(), stack_used=int(words[-1:].copy().view("<u4")[0]))
    if not replay:
        return run
    o = 1 + nu
    return FirmwareRun(run.state0, run.status, run.u, run.state_final, run.stack_used, u_replay=rec[:, o:o + nu].copy(),
                       state_next=rec[:, o + nu:o + nu + ns].copy(), diag=rec[:, o + nu + ns:].copy())


def ideal_tracking_inputs(step: Function, amplitude: Sequence[float], offset: Sequence[float], period: float,
                          gear: Sequence[float], sample_period: float, steps: int) -> tuple[np.ndarray, np.ndarray]:
    """(meas, ref) of ``steps`` samples of the spec's reference with ideal tracking, as ``main.c`` runs it
    (the link at q_d, the motor at the geared link) but with zero measured torque: inputs that need no
    simulation, for the instruction count of ``generate --target``."""
    t = np.arange(steps) * sample_period
    w = 2.0 * np.pi / period
    values: dict[str, np.ndarray] = {}
    for i in range(len(amplitude)):
        j = f"j{i + 1}_"
        q = offset[i] + amplitude[i] * np.sin(w * t)
        values.update({f"{j}q_d": q, f"{j}qd_d": amplitude[i] * w * np.cos(w * t),
                       f"{j}qdd_d": -amplitude[i] * w * w * np.sin(w * t), f"{j}q_link": q,
                       f"{j}theta_motor": gear[i] * q, f"{j}tau_motor": np.zeros(steps)})
    meas, ref = (np.stack([values[s.name] for s in step.port(name).signals], axis=1) for name in ("meas", "ref"))
    return meas, ref
