"""The outputs of ``tune`` when the ranking metric is missing (mrm_codegen/tune/front.py): a certified candidate
is never discarded for want of a steady max |e| (issue 22), and the Pareto figure draws no empty legend."""

from __future__ import annotations

import json
import warnings

import optuna
import pytest

from mrm_codegen.spec.loader import load_spec
from mrm_codegen.tune import front, space
from mrm_codegen.validation import load_valid_spec

#: two gains of the CERTIFIABLE box of tests/tune/test_tune_cli.py
TABLE = {"W_bar": [0.3, 0.6]}


def _cand(number: int, certified: bool, margin: float | None, e: float | None) -> dict:
    return {"number": number, "certified": certified, "margin": margin, "steady_max_abs_e": e,
            "mean_abs_u_mNm": None if e is None else 80.0, "mean_abs_e": None}


def test_without_a_steady_metric_the_certified_candidate_with_the_largest_margin_is_chosen():
    cands = [_cand(0, False, -1.0, 2e-4), _cand(1, True, 1e-4, None), _cand(2, True, 3e-4, None),
             _cand(3, True, None, None), _cand(4, True, 3e-4, None)]
    assert front.pareto(cands) == []  # no certified candidate has the metrics the front ranks by
    best, how = front.choose_best(cands, [])
    assert best["number"] == 2 and how == front.BY_MARGIN  # the tie with #4 goes to the earlier candidate
    assert front.choose_best([_cand(0, False, -1.0, None)], []) == (None, "")
    ranked = [_cand(5, True, 1e-4, 3e-4), _cand(6, True, 1e-4, 2e-4)]
    assert front.choose_best(ranked, front.pareto(ranked))[0]["number"] == 6  # lowest steady max |e|


class _Confirmed:
    """Stands for the Dask client of write_outputs: its one task, the confirmation of the best candidate at
    verify's tolerance, answers certified (that evaluation is verify's own and tested in test_tune_cli)."""

    def submit(self, *args, **kwargs):
        return self

    def result(self):
        return {"verdicts": {"certified": True, "binding": None}}


def test_a_certified_candidate_without_steady_metrics_still_writes_best_toml(tmp_path):
    """The report of a study whose runs all lack a steady max |e| (as --duration 5 gave before it was refused):
    best.toml is written for the certified candidate, the summary says how it was chosen, and no warning."""
    spec = load_valid_spec(None)
    doc = space.document(spec)
    params = space.gain_space(TABLE, spec.n, "test")
    dists = {p.key: optuna.distributions.FloatDistribution(p.low, p.high, log=p.log) for p in params}
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    study = optuna.create_study(directions=["minimize", "minimize", "maximize"])
    rows = [{"id": "T1a[j1]", "verdict": "PROVED", "margin": 0.2, "remedy": None, "details": {}}]
    for certified, w in [(False, 0.6), (True, 0.4)]:
        result = {"verdicts": {"certified": certified, "margin": 0.2 if certified else -1.0,
                               "binding": "T1a[j1]", "not_proved": [] if certified else ["T1b[j1]"]},
                  "metrics": {"diverged": 0, "mean_abs_e": 4e-5, "steady_max_abs_e": None, "mean_abs_u_mNm": 80.0},
                  "conditions": rows if certified else []}
        study.add_trial(optuna.trial.create_trial(params={p.key: w for p in params}, distributions=dists,
                                                  values=[1.0, 1e4, -1e3], user_attrs={"result": result}))
    assert study.trials[1].number == 1
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # matplotlib's "No artists with labels" among them
        result = front.write_outputs(tmp_path, str(tmp_path), study, spec, doc, params, {"seeds": 1,
                                     "duration_s": 5.0, "space": [[p.key, p.low, p.high] for p in params]},
                                     "specs/reference.toml", _Confirmed(), {"duration": 5.0})
    best = result["best"]
    assert best["number"] == 1 and best["spec"] == "best.toml" and best["ranked_by"] == front.BY_MARGIN
    assert list(load_spec(tmp_path / "best.toml").gains.W_bar) == [0.4] * spec.n
    line = front.summary_line("reference", result, tmp_path)
    assert "no certified gain set found" not in line and "by certified margin" in line, line
    assert json.loads((tmp_path / "report.json").read_text())["best"]["spec"] == "best.toml"
    assert "Chosen by largest certified margin" in (tmp_path / "report.md").read_text()


@pytest.mark.parametrize("cands", [[], [_cand(0, True, None, None)]], ids=["none", "no metrics"])
def test_pareto_figure_without_points_draws_no_legend_and_warns_nothing(tmp_path, cands):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        front._figure(cands, [], cands[0] if cands else None, tmp_path / "pareto.png")
    assert (tmp_path / "pareto.png").stat().st_size > 0
