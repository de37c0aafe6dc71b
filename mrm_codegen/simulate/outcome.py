"""What ``simulate``'s runs measured: Table 2's metrics of the first seed per run (true and as the controller
measures them), their decomposition against the paper's steady bound, each run's record over the collision
seeds (the further seeds run here, metrics only) and the statistics over them."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from mrm_codegen.simulate import metrics as mx
from mrm_codegen.simulate import seeds as sd
from mrm_codegen.simulate.decompose import decomposition
from mrm_codegen.simulate.experiment import LOG_EVERY, Experiment, FirstSeed, paper_bound


@dataclass
class Outcome:
    """metrics.json's ``methods``, ``measured``, ``checks`` and ``decomposition`` of every run, its record on
    each seed of ``seed_ids`` and, with more than one seed, the ``statistics`` over them."""

    results: dict[str, Any]
    checks: dict[str, Any]
    measured: dict[str, Any]
    decomposed: dict[str, Any]
    seed_ids: list[int]
    records: dict[str, list[dict[str, Any]]]
    stats: dict[str, Any] | None = None

    def problems(self, names: list[str]) -> list[str]:
        """One line per run that diverged or lost tracking on some seed (each makes the exit code 1)."""
        return sd.problem_lines(names, self.seed_ids, self.records)


def _first_seed_metrics(exp: Experiment, got: FirstSeed) -> tuple[dict, dict, dict, dict]:
    results, checks, measured, decomposed = {}, {}, {}, {}
    for name, m, _ in exp.runs:
        if name in exp.diverged:
            results[name], checks[name] = {"diverged": exp.diverged[name].as_json()}, {}
            decomposed[name] = None
        else:
            results[name], checks[name] = mx.joint_metrics(got.logs[name])
            measured[name] = mx.measured_metrics(got.logs[name])
            decomposed[name] = decomposition(got.logs[name], exp.spec.gains.alpha_e, *paper_bound(m))
            if name in got.clean_diverged:
                checks[name]["collision_free_diverged"] = got.clean_diverged[name].as_json()
    return results, checks, measured, decomposed


def measure(exp: Experiment, got: FirstSeed, seeds: int, quiet: bool) -> Outcome:
    """The first seed's metrics; with ``seeds`` > 1 the same scenarios on the further seeds (a run that did not
    run on the first seed has no record on the others) and the statistics over all of them."""
    spec = exp.spec
    results, checks, measured, decomposed = _first_seed_metrics(exp, got)
    seed_ids = sd.seed_list(spec.plant.collisions.seed, seeds)
    records = {name: [sd.seed_record(results[name], measured.get(name), checks[name], spec.n)]
               for name in exp.names}
    out = Outcome(results, checks, measured, decomposed, seed_ids, records)
    if seeds > 1:  # the other seeds: the same scenarios, metrics only (the figures are of the first seed)
        more = sd.run_seeds({k: v[0] for k, v in exp.scen.items()}, exp.prec, seed_ids[1:], LOG_EVERY, quiet)
        for name in records:
            records[name] += [more[name][s] for s in seed_ids[1:]] if name in more else [
                sd.not_run(spec.n) for _ in seed_ids[1:]]
        # the baseline was tuned on the spec's seed only: the statistics say which seed that was
        out.stats = sd.statistics(exp.names, seed_ids, records, spec.n,
                                  spec.plant.collisions.seed if exp.tuning else None)
    return out
