"""The faults file of ``simulate --faults FILE``: what to inject into the closed loop, validated.

A TOML file (docs/faults.md)::

    seed = 1                      # draws of the intermittent faults (rate < 1); default 0
    [[fault]]
    kind = "jump"                 # see KINDS
    signal = "q_link"             # a measurement field (sensor kinds only): q_link, theta_motor, tau_motor
    joint = 1                     # 1-based (sensor kinds only)
    start = 6.0                   # [s] or a string with a unit, "6 s"
    duration = "20 ms"            # [s]
    counts = 1000                 # jump only: encoder counts added
    value = 50.0                  # out_of_range only: the reading [SI]
    rate = 1.0                    # fraction of the window's samples hit (seeded), default 1
    name = "link encoder jump"    # optional label

Every fault is simulated in its own run (one figure and one line of the report each). A malformed file
is a :class:`~mrm_codegen.errors.UserError` of one line naming the entry (``fault[2].kind``), raised before
anything runs or is written.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from mrm_codegen.errors import UserError
from mrm_codegen.spec import units

#: fault kind → what the loop does on a hit sample (the C ops of :mod:`.fault_loop`)
KINDS: dict[str, str] = {
    "jump": "an encoder reading jumps by `counts` counts (a glitch: the step accepts it)",
    "stuck": "the reading stays at its value of the first hit sample (the step cannot tell)",
    "dropout": "the reading is missing, marked NaN by the driver (the step returns ERR_INPUT)",
    "nan": "the reading is NaN (a bus error; ERR_INPUT)",
    "out_of_range": "the reading is the finite `value`, outside the input contract (no range check)",
    "missed_period": "the controller does not run: the last command stays on the motor, the state does not advance",
    "step_errors": "the step returns an error status (a corrupted parameter: ERR_PARAMS)",
}
SENSOR_KINDS = ("jump", "stuck", "dropout", "nan", "out_of_range")
SIGNALS = ("q_link", "theta_motor", "tau_motor")
ENCODERS = ("q_link", "theta_motor")
_KEYS = ("name", "kind", "signal", "joint", "start", "duration", "counts", "value", "rate")
MAX_BYTES = 1 << 20


@dataclass(frozen=True)
class Fault:
    name: str
    kind: str
    signal: str | None
    joint: int | None  # 0-based
    start: float
    duration: float
    counts: int | None = None
    value: float | None = None
    rate: float = 1.0

    @property
    def end(self) -> float:
        return self.start + self.duration

    def mask(self, T: float, K: int, seed: int, index: int) -> np.ndarray:
        """(K,) int64, 1 on the hit samples t_k in [start, end): all of them, or each with probability
        ``rate`` (drawn from ``seed`` and the fault's index, so a file gives the same samples every run)."""
        t = np.arange(K) * T
        m = (t >= self.start - 1e-12) & (t < self.end - 1e-12)
        if self.rate < 1.0:
            m &= np.random.default_rng([seed, index, 14]).random(K) < self.rate
        return m.astype(np.int64)


@dataclass(frozen=True)
class FaultPlan:
    seed: int
    faults: tuple[Fault, ...]
    source: str

    def check_fits(self, duration: float, margin: float, settled: float) -> None:
        """Every fault starts once the loop has settled (``settled`` s, the steady window's start) and ends
        ``margin`` seconds (the recovery window) before the run does."""
        for k, f in enumerate(self.faults):
            if f.start < settled:
                raise UserError(f"{self.source}: fault[{k + 1}].start = {f.start:g}: expected a time >= {settled:g} s "
                                "(the steady window: the fault hits a settled loop)")
            if f.end + margin > duration + 1e-9:
                raise UserError(f"{self.source}: fault[{k + 1}].start = {f.start:g}: expected start + duration + "
                                f"{margin:g} s (the recovery window) <= the run's {duration:g} s")


def _err(source: str, where: str, value: object, expected: str) -> UserError:
    shown = repr(value)
    shown = shown if len(shown) <= 60 else shown[:57] + "..."
    return UserError(f"{source}: {where} = {shown}: expected {expected}")


def _seconds(source: str, where: str, raw: Any, positive: bool) -> float:
    try:
        v = units.to_si(raw, "time")
    except (ValueError, TypeError) as exc:
        raise _err(source, where, raw, f"a time in s ({exc})") from None
    if not math.isfinite(v) or not (v > 0 if positive else v >= 0):
        raise _err(source, where, raw, "a finite time > 0 s" if positive else "a finite time >= 0 s")
    return v


def _fault(source: str, k: int, entry: Any, n_joints: int) -> Fault:
    at = f"fault[{k + 1}]"
    if not isinstance(entry, dict):
        raise _err(source, at, entry, "a table [[fault]]")
    for key in entry:
        if key not in _KEYS:
            raise _err(source, f"{at}.{key}", entry[key], "a key of [[fault]]: " + ", ".join(_KEYS))
    kind = entry.get("kind")
    if kind not in KINDS:
        raise _err(source, f"{at}.kind", kind, "one of " + ", ".join(KINDS))
    signal = joint = None
    if kind in SENSOR_KINDS:
        signal = entry.get("signal")
        allowed = ENCODERS if kind == "jump" else SIGNALS
        if signal not in allowed:
            raise _err(source, f"{at}.signal", signal, f"one of {', '.join(allowed)} for kind {kind!r}")
        raw_joint = entry.get("joint")
        if isinstance(raw_joint, bool) or not isinstance(raw_joint, int) or not 1 <= raw_joint <= n_joints:
            raise _err(source, f"{at}.joint", raw_joint, f"an integer in [1, {n_joints}] (n_joints)")
        joint = raw_joint - 1
    else:
        for key in ("signal", "joint"):
            if key in entry:
                raise _err(source, f"{at}.{key}", entry[key], f"no {key} for kind {kind!r} (it hits the whole step)")
    for key, only in (("counts", "jump"), ("value", "out_of_range")):
        if key in entry and kind != only:
            raise _err(source, f"{at}.{key}", entry[key], f"no {key} for kind {kind!r} (only for {only})")
    counts = value = None
    if kind == "jump":
        counts = entry.get("counts")
        if isinstance(counts, bool) or not isinstance(counts, int) or counts == 0 or abs(counts) > 2**31:
            raise _err(source, f"{at}.counts", counts, "a non-zero integer number of encoder counts, |counts| <= 2^31")
    if kind == "out_of_range":
        value = entry.get("value")
        if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
            raise _err(source, f"{at}.value", value, "a finite number (the reading, SI)")
        value = float(value)
    for key in ("start", "duration"):
        if key not in entry:
            raise _err(source, f"{at}.{key}", "<missing>", "a time in s (the key is missing)")
    start = _seconds(source, f"{at}.start", entry["start"], positive=True)  # t = 0 is the init sample
    duration = _seconds(source, f"{at}.duration", entry["duration"], positive=True)
    rate = entry.get("rate", 1.0)
    if isinstance(rate, bool) or not isinstance(rate, int | float) or not 0 < rate <= 1:
        raise _err(source, f"{at}.rate", rate, "a fraction in (0, 1]")
    name = entry.get("name", f"{kind} {signal} joint {joint + 1}" if signal else kind.replace("_", " "))
    if not isinstance(name, str) or not name or len(name) > 80 or not name.isprintable():
        raise _err(source, f"{at}.name", name, "a printable label of 1-80 characters")
    return Fault(name=name, kind=kind, signal=signal, joint=joint, start=start, duration=duration, counts=counts,
                 value=value, rate=float(rate))


def load_faults(path: str, n_joints: int) -> FaultPlan:
    """The validated faults file (one-line :class:`UserError` on anything malformed)."""
    source = path if path.isprintable() else repr(path)
    p = Path(path)
    try:
        if not p.is_file():
            raise UserError(f"{source}: --faults: expected an existing faults file (TOML)")
        if p.stat().st_size > MAX_BYTES:
            raise UserError(f"{source}: --faults: expected a faults file of at most {MAX_BYTES} bytes")
        data = tomllib.loads(p.read_bytes().decode("utf-8"))
    except UnicodeDecodeError:
        raise UserError(f"{source}: --faults: expected UTF-8 text") from None
    except tomllib.TOMLDecodeError as exc:
        raise UserError(f"{source}: --faults: expected valid TOML: {exc}") from None
    except OSError as exc:
        raise UserError(f"{source}: --faults: expected a readable file ({exc.strerror or exc})") from None
    for key in data:
        if key not in ("seed", "fault"):
            raise _err(source, key, data[key], "a top-level key seed or fault")
    seed = data.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed < 2**63:
        raise _err(source, "seed", seed, "an integer in [0, 2^63)")
    entries = data.get("fault")
    if not isinstance(entries, list) or not entries:
        raise _err(source, "fault", entries if entries is not None else "<missing>",
                   "at least one [[fault]] table")
    if len(entries) > 100:
        raise _err(source, "fault", f"{len(entries)} entries", "at most 100 faults (one run each)")
    faults = tuple(_fault(source, k, e, n_joints) for k, e in enumerate(entries))
    return FaultPlan(seed=seed, faults=faults, source=source)
