"""The test firmware the project writes to run a generated library on an emulated Cortex-M: a startup
file (vector table, FPU enable, .data/.bss), a linker script for the QEMU board and a semihosting
``main`` that streams a recorded input sequence from the host through init and step and streams the
outputs back (``mrm_codegen.backends.cross`` builds and runs it)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mrm_codegen.backends.c.targets import Target
from mrm_codegen.backends.c.text import render

#: file names of the semihosting streams, relative to QEMU's working folder
INPUT = "fw_inputs.bin"
OUTPUT = "fw_outputs.bin"
#: "MRMI" little endian: the first word of the input stream
MAGIC = 0x494D524D


def firmware_files(t: Target, basename: str, prefix: str) -> dict[str, str]:
    """``fw_startup.c``, ``fw_main.c`` and ``fw.ld`` for library ``basename`` (C prefix ``prefix``)."""
    return {
        "fw_startup.c": render("firmware_startup.c.in", {"DESCRIPTION": t.description, "MACHINE": t.qemu_machine}),
        "fw.ld": render("firmware.ld.in", {"DESCRIPTION": t.description, "MACHINE": t.qemu_machine}),
        "fw_main.c": render("firmware_main.c.in", {"BASENAME": basename, "P": prefix, "PU": prefix.upper(),
                                                   "INPUT": INPUT, "OUTPUT": OUTPUT}),
    }


@dataclass(frozen=True)
class FirmwareRun:
    """What the firmware wrote: ``state0`` (init), per step the free-running ``status`` and ``u``, with
    replay ``u_replay``, ``state_next``, ``diag`` (the step from the given state), and ``state_final``."""

    state0: np.ndarray
    status: np.ndarray
    u: np.ndarray
    state_final: np.ndarray
    u_replay: np.ndarray | None = None
    state_next: np.ndarray | None = None
    diag: np.ndarray | None = None


def encode_inputs(meas: np.ndarray, ref: np.ndarray, state: np.ndarray | None = None) -> bytes:
    """The input stream of ``fw_main.c`` (rounded to float32, little endian)."""
    cols = [meas, ref] + ([state] if state is not None else [])
    k = meas.shape[0]
    if any(c.ndim != 2 or c.shape[0] != k for c in cols):
        raise ValueError("meas, ref and state must be (steps, size) arrays of the same length")
    header = np.array([MAGIC, k, int(state is not None)], dtype="<u4").tobytes()
    return header + np.concatenate(cols, axis=1).astype("<f4").tobytes()


def decode_outputs(raw: bytes, steps: int, sizes: dict[str, int], replay: bool) -> FirmwareRun:
    """Split the output stream; ``sizes``: the port sizes of ``state``, ``u`` and ``diag``."""
    ns, nu, nd = sizes["state"], sizes["u"], sizes["diag"]
    per = 1 + nu + ((nu + ns + nd) if replay else 0)
    words = np.frombuffer(raw, dtype="<f4")
    if words.size != ns + steps * per + ns:
        raise ValueError(f"firmware output: {words.size} words, expected {ns + steps * per + ns}")
    rec = words[ns:ns + steps * per].reshape(steps, per)
    run = FirmwareRun(state0=words[:ns].copy(), status=rec[:, 0].copy().view("<u4"), u=rec[:, 1:1 + nu].copy(),
                      state_final=words[-ns:].copy())
    if not replay:
        return run
    o = 1 + nu
    return FirmwareRun(run.state0, run.status, run.u, run.state_final, u_replay=rec[:, o:o + nu].copy(),
                       state_next=rec[:, o + nu:o + nu + ns].copy(), diag=rec[:, o + nu + ns:].copy())
