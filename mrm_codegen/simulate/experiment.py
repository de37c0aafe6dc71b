"""The runs of ``mrm-codegen simulate``: which runs a ``--method`` selects, their scenarios (the baselines'
gains tuned first), and the first collision seed run through the compiled loop.

A run that diverges — in its own run or in the gain tuning that precedes it — is a result, kept in
:attr:`Experiment.diverged` and reported, never an exception: the other runs go on.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

from mrm_codegen.options import Precision
from mrm_codegen.progress import stage
from mrm_codegen.simulate.divergence import Divergence, SimulationDiverged
from mrm_codegen.simulate.runs import run_scenario
from mrm_codegen.simulate.scenario import Scenario, make_scenario
from mrm_codegen.spec.schema import Spec

#: (name, method, ablations) of every run of ``--method all``
RUNS = (("proposed", "proposed", ()), ("baseline", "baseline", ()), ("proposed_u3_off", "proposed", ("u3",)),
        ("proposed_u2_off", "proposed", ("u2",)), ("proposed_tauF_off", "proposed", ("tauF",)),
        # docs/baseline.md B3: no identifier NN, no p-player (no game); and without û3 as well
        ("b3_no_game", "proposed", ("nn", "p_player")), ("b3_no_game_u3_off", "proposed", ("nn", "p_player", "u3")),
        # docs/baseline.md B4: the strong existing method, tuned at the proposed method's torque variation
        ("super_twisting", "super_twisting", ()))
SELECT = {"proposed": ("proposed",), "baseline": ("baseline",), "super_twisting": ("proposed", "super_twisting"),
          "b3": ("proposed", "proposed_u3_off", "b3_no_game", "b3_no_game_u3_off"), "all": tuple(r[0] for r in RUNS)}
LOG_EVERY = 4  # 1 kHz logs at T = 0.25 ms: metrics and figures resolve 20-80 ms pulses


def collision_free(spec: Spec) -> Spec:
    return dataclasses.replace(spec, plant=dataclasses.replace(
        spec.plant, collisions=dataclasses.replace(spec.plant.collisions, mode="none")))


def paper_bound(kind: str) -> tuple[tuple[float, float], str]:
    """The paper's Section IV steady bound that applies to a run of this method kind, and whose it is: the
    proposed method's for the proposed controller and its variants, the existing method's for the others."""
    from mrm_codegen.simulate.report import PAPER_STEADY

    return (PAPER_STEADY["proposed"], "proposed") if kind == "proposed" else (PAPER_STEADY["baseline"], "existing")


@dataclass
class Experiment:
    """The runs of one ``simulate`` call: each run's scenario with, for the proposed run, its collision-free
    twin (the Fig. 5 analogue), each run's controller precision, the baselines' tunings (recorded in
    metrics.json) and the runs that diverged."""

    spec: Spec
    duration: float | None
    runs: list[tuple[str, str, tuple[str, ...]]]
    scen: dict[str, tuple[Scenario, Scenario | None]] = field(default_factory=dict)
    prec: dict[str, Precision] = field(default_factory=dict)
    tuning: Any = None  #: B1's k_r tuning (simulate.baseline_tuning), when the baseline runs
    st_tuning: Any = None  #: B4's (k1, k2) tuning (simulate.super_twisting_tuning), when it runs
    diverged: dict[str, Divergence] = field(default_factory=dict)

    @property
    def names(self) -> list[str]:
        return [r[0] for r in self.runs]

    @property
    def first(self) -> Scenario:
        """The scenario whose timing and collisions metrics.json's settings record (the proposed method's
        when every run diverged in its tuning)."""
        if self.scen:
            return next(iter(self.scen.values()))[0]
        return make_scenario(self.spec, "proposed", self.duration, (), None, None)


def _tuned_gains(exp: Experiment, name: str, method: str, quiet: bool) -> tuple[bool, Any]:
    """(whether the run can go on, the gains of a baseline): B1's k_r and B4's (k1, k2) are tuned against the
    proposed method's runs (docs/baseline.md); a divergence there is that run's result."""
    from mrm_codegen.simulate.baseline_tuning import tune_baseline
    from mrm_codegen.simulate.super_twisting_tuning import tune_super_twisting

    if method not in ("baseline", "super_twisting"):
        return True, None
    try:
        if method == "baseline":
            exp.tuning = tune_baseline(exp.spec, exp.duration, None, quiet)
            return True, exp.tuning.gains
        # docs/baseline.md B4: (k1, k2) at the proposed method's torque total variation
        exp.st_tuning = tune_super_twisting(exp.spec, exp.duration, None, quiet)
        return True, exp.st_tuning.gains
    except SimulationDiverged as exc:  # the gain search runs the proposed method and baselines
        d = exc.divergence
        what = "k_r" if method == "baseline" else "(k1, k2)"
        exp.diverged[name] = dataclasses.replace(d, method=name, reason=f"{d.method} run of the {what} tuning: "
                                                 f"{d.reason}")
        return False, None


def plan_runs(spec: Spec, method: str, duration: float | None, precision: Precision, quiet: bool) -> Experiment:
    """The runs ``--method`` selects, in :data:`RUNS` order, with their scenarios: only the proposed method
    and its ablations run at ``precision`` (the baselines are not generated products, so they stay double)."""
    exp = Experiment(spec, duration, [r for r in RUNS if r[0] in SELECT[method]])
    for name, m, abl in exp.runs:
        ok, gains = _tuned_gains(exp, name, m, quiet)
        if not ok:
            continue
        exp.prec[name] = precision if m == "proposed" else Precision.DOUBLE
        exp.scen[name] = (make_scenario(spec, m, duration, abl, None, gains),
                          make_scenario(collision_free(spec), m, duration, abl, None, gains) if name == "proposed"
                          else None)
    return exp


@dataclass
class FirstSeed:
    """The logs of the first collision seed (the figures are of it) and of the proposed run's collision-free
    twin; a twin that diverged is noted in that run's checks, not as a divergence of the run."""

    logs: dict[str, Any] = field(default_factory=dict)
    clean: dict[str, Any] = field(default_factory=dict)
    clean_diverged: dict[str, Divergence] = field(default_factory=dict)


def run_first_seed(exp: Experiment, quiet: bool) -> FirstSeed:
    """Every planned scenario through the compiled loop, one progress bar over all their samples."""
    got = FirstSeed()
    total = sum(a.K + (b.K if b is not None else 0) for a, b in exp.scen.values())
    with stage("simulate", total, quiet, unit="sample") as bar:
        for name, (s, s_free) in exp.scen.items():
            bar.set_postfix_str(name)
            try:
                got.logs[name] = run_scenario(s, "c", LOG_EVERY, bar.update, exp.prec[name])
            except SimulationDiverged as exc:
                exp.diverged[name] = dataclasses.replace(exc.divergence, method=name)
                continue
            if s_free is not None:
                try:
                    got.clean[name] = run_scenario(s_free, "c", LOG_EVERY, bar.update, exp.prec[name])
                except SimulationDiverged as exc:
                    got.clean_diverged[name] = exc.divergence
    return got
