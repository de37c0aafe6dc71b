"""What is varied: the gain space of ``tune`` (a ``[tune]`` table of the spec), the ``--vary`` ranges of
``sweep`` and the plant draws within Table 1's uncertainty bounds ρ.

A spec is changed only through its TOML document (``dump_spec`` → edit → the loader and
:func:`~mrm_codegen.validation.check_parameters`), so a changed spec is validated exactly like a file given to
any command, and the TOML written for a result round-trips ``mrm-codegen spec``.
"""

from __future__ import annotations

import copy
import math
import tomllib
from dataclasses import dataclass
from typing import Any

import numpy as np

from mrm_codegen.errors import UserError
from mrm_codegen.spec import loader, schema
from mrm_codegen.spec.dump import dump_spec
from mrm_codegen.symbolic.layout import joint_params_from
from mrm_codegen.symbolic.parameters import p_player_relative_change
from mrm_codegen.validation import check_parameters


def gain_names() -> tuple[str, ...]:
    """The gains ``tune`` may search, each per joint: the parameters of the ``params`` port whose declaration
    (:data:`~mrm_codegen.symbolic.layout.JOINT_PARAM_FIELDS`) reads them from ``[gains]`` — read when called, so a
    gain declared once reaches the search too."""
    return joint_params_from("gains")

#: the default search space when the spec has no ``[tune]`` table: the gains Theorem 1 and the sampled-data
#: loop depend on (T1a: α_iv > 2 W̄ S', T1b: γ_iv > β_iv 2 W̄ S', rho: the loop of (24), (36)-(38)); bounds
#: span the shipped values by one to two decades each way, log-uniform. SI units, as the spec dump writes them.
DEFAULT_SPACE: dict[str, tuple[float, float]] = {
    "alpha_iv": (50.0, 5000.0),
    "beta_iv": (5.0, 1000.0),
    "gamma_iv": (1.0, 1.0e6),
    "W_bar": (1.0e-3, 100.0),
}

#: the true-friction fields a plant draw perturbs, with the model value and the bound ρ of Table 1 (Property 1)
FRICTION_DRAW: tuple[tuple[str, str, str], ...] = (("fb", "fb", "rho_fb"), ("fc", "fc", "rho_fc"),
                                                   ("fs", "fs", "rho_fs"), ("ftau", "ftau", "rho_ftau"))


@dataclass(frozen=True)
class Param:
    """One searched value: gain ``name`` of joint ``joint`` (1-based) in [low, high]."""

    name: str
    joint: int
    low: float
    high: float

    @property
    def key(self) -> str:
        return f"{self.name}[j{self.joint}]"

    @property
    def log(self) -> bool:  # log-uniform when the range is positive: gains span decades
        return self.low > 0


def _range(where: str, raw: Any) -> tuple[float, float]:
    ok = (isinstance(raw, (list, tuple)) and len(raw) == 2
          and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in raw))
    if not ok:
        raise UserError(f"{where} = {raw!r}: expected a range [low, high] of two numbers (SI units)")
    low, high = float(raw[0]), float(raw[1])
    if not (math.isfinite(low) and math.isfinite(high) and low < high):
        raise UserError(f"{where} = {raw!r}: expected a non-empty finite range, low < high")
    if low < 0:
        raise UserError(f"{where} = {raw!r}: expected low >= 0 (the gains are non-negative)")
    return low, high


def gain_space(table: dict[str, Any] | None, n: int, source: str) -> list[Param]:
    """The searched parameters: ``[tune]`` (``gain = [low, high]``, each gain searched per joint) or
    :data:`DEFAULT_SPACE`. An unknown gain or an empty range: :class:`UserError`."""
    ranges: dict[str, tuple[float, float]] = {}
    if table is None:
        ranges = dict(DEFAULT_SPACE)
    else:
        for name, raw in table.items():
            if name not in gain_names():
                raise UserError(f"{source}: [tune] {name} = {raw!r}: expected a gain of [gains] "
                                f"({', '.join(gain_names())})")
            ranges[name] = _range(f"{source}: [tune] {name}", raw)
        if not ranges:
            raise UserError(f"{source}: [tune] is empty: expected at least one gain = [low, high]")
    return [Param(name, j + 1, lo, hi) for name, (lo, hi) in ranges.items() for j in range(n)]


@dataclass(frozen=True)
class Vary:
    """One ``--vary NAME=LOW:HIGH[:log]``: a numeric spec field drawn uniformly, or log-uniformly with ``:log``
    (per joint for per-joint fields)."""

    path: str
    low: float
    high: float
    log: bool = False

    def draw(self, rng: np.random.Generator) -> float:
        if self.log:
            return float(math.exp(rng.uniform(math.log(self.low), math.log(self.high))))
        return float(rng.uniform(self.low, self.high))


def parse_vary(text: str) -> Vary:
    """``NAME=LOW:HIGH`` or ``NAME=LOW:HIGH:log`` with NAME a dotted spec field (``plant.links.mass``,
    ``cost.R``), values in SI; ``:log`` draws log-uniformly (for a field that spans decades, LOW > 0)."""
    name, sep, rng = text.partition("=")
    lo, sep2, hi = rng.partition(":")
    hi, sep3, scale = hi.partition(":")
    if not (sep and sep2 and name) or (sep3 and scale != "log"):
        raise UserError(f"--vary {text!r}: expected NAME=LOW:HIGH or NAME=LOW:HIGH:log (a spec field such as "
                        "plant.links.mass=1.2:1.8 or cost.R=0.01:100:log)")
    f = schema.field_at(name)
    if f is None or "dim" not in f.metadata or name.split(".")[0] in ("meta", "robot"):
        raise UserError(f"--vary {text!r}: {name!r} is not a numeric spec field; expected a dotted path such as "
                        "plant.links.mass or gains.alpha_iv")
    try:
        low, high = float(lo), float(hi)
    except ValueError:
        raise UserError(f"--vary {text!r}: expected numbers LOW:HIGH") from None
    if not (math.isfinite(low) and math.isfinite(high) and low < high):
        raise UserError(f"--vary {text!r}: expected a non-empty finite range, LOW < HIGH")
    if sep3 and not low > 0:
        raise UserError(f"--vary {text!r}: a log-uniform range needs LOW > 0")
    return Vary(name, low, high, bool(sep3))


def set_field(doc: dict[str, Any], path: str, value: Any) -> None:
    *tables, key = path.split(".")
    d = doc
    for t in tables:
        d = d[t]
    d[key] = value


def get_field(doc: dict[str, Any], path: str) -> Any:
    d: Any = doc
    for t in path.split("."):
        d = d[t]
    return d


def document(spec: schema.Spec) -> dict[str, Any]:
    """The spec as its SI TOML document (per-joint values as lists of n values)."""
    return tomllib.loads(dump_spec(spec))


def build(doc: dict[str, Any], source: str) -> schema.Spec:
    """Validate an edited document as every command validates a file."""
    spec = loader.spec_from_dict(doc, source=source)
    check_parameters(spec, source, doc)
    return spec


def with_gains(doc: dict[str, Any], values: dict[str, float]) -> dict[str, Any]:
    """A copy of ``doc`` with the gains ``{"alpha_iv[j1]": 900.0, ...}`` (keys of :class:`Param`)."""
    out = copy.deepcopy(doc)
    for key, v in values.items():
        name, _, j = key.partition("[j")
        out["gains"][name][int(j.rstrip("]")) - 1] = float(v)
    return out


def plant_draw(doc: dict[str, Any], draw: int, seed: int, vary: tuple[Vary, ...] = ()) -> dict[str, Any]:
    """A copy of ``doc`` with collision seed ``seed`` and plant draw ``draw``: draw 0 is the spec's own plant;
    draw k > 0 puts the true friction of each joint uniformly within [model − ρ, model + ρ] (Table 1,
    Property 1: the uncertainty the controller is designed for) and draws every ``--vary`` field."""
    out = copy.deepcopy(doc)
    out["plant"]["collisions"]["seed"] = int(seed)
    if draw == 0:
        return out
    rng = np.random.default_rng([int(seed), int(draw), 13])
    fr, model, bounds = out["plant"]["friction"], out["model"], out["bounds"]
    for true_key, model_key, rho_key in FRICTION_DRAW:
        fr[true_key] = [float(max(0.0, m + r * rng.uniform(-1.0, 1.0)))
                        for m, r in zip(model[model_key], bounds[rho_key], strict=True)]
    for v in vary:
        old = get_field(out, v.path)
        if isinstance(old, list):
            set_field(out, v.path, [v.draw(rng) for _ in old])
        else:
            set_field(out, v.path, v.draw(rng))
    return out


def drawn(doc: dict[str, Any], draw: int, seed: int, vary: tuple[Vary, ...]) -> dict[str, Any]:
    """What run (seed, draw) used: each ``--vary`` field's value, and the p-player's relative change of the
    scalar game's value P/P₀ − 1 per joint (docs/conditions.md §4: whether the game part matters at this cost;
    None where the game has no solution), from the document :func:`plant_draw` gives."""
    d = plant_draw(doc, draw, seed, vary)
    m, R, g = d["model"], d["cost"]["R"], d["gains"]["gamma_p"]
    change: list[float | None] = []
    for i in range(len(R)):
        try:
            change.append(p_player_relative_change(R[i], 1.0 / (m["motor_inertia"][i] * m["gear"][i]), g[i]))
        except ValueError:
            change.append(None)
    return {"vary": {v.path: get_field(d, v.path) for v in vary}, "p_player_relative_change": change}
