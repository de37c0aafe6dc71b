"""The cost weight R as a sweep axis (docs/tuning.md): ``--vary cost.R=LOW:HIGH:log`` parses, draws R
log-uniformly (per joint, draw 0 the spec's own), runs through the sweep's own task, and report.json / report.md
carry each run's drawn R with the p-player's relative change of the game value at it (docs/conditions.md §4)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mrm_codegen.errors import UserError
from mrm_codegen.symbolic.parameters import p_player_relative_change
from mrm_codegen.tune import report, space, sweep, task
from mrm_codegen.validation import load_valid_spec


@pytest.fixture(scope="module")
def doc():
    return space.document(load_valid_spec(None))


def test_parse_log_axis_and_refuse_bad_ones():
    v = space.parse_vary("cost.R=0.01:1e5:log")
    assert (v.path, v.low, v.high, v.log) == ("cost.R", 0.01, 1e5, True)
    assert space.parse_vary("cost.R=0.5:2") == space.Vary("cost.R", 0.5, 2.0, False)
    for text, needle in (("cost.R=0:2:log", "LOW > 0"), ("cost.R=1:2:lin", "NAME=LOW:HIGH:log")):
        with pytest.raises(UserError) as exc:
            space.parse_vary(text)
        assert needle in str(exc.value) and "\n" not in str(exc.value)


def test_log_uniform_draws_span_the_decades_and_draw_0_is_the_spec(doc):
    v = space.parse_vary("cost.R=0.01:1e5:log")
    assert space.plant_draw(doc, 0, 1, (v,))["cost"]["R"] == doc["cost"]["R"]
    Rs = np.array([space.plant_draw(doc, d, s, (v,))["cost"]["R"] for s in range(1, 21) for d in (1, 2)]).ravel()
    assert Rs.min() >= 0.01 and Rs.max() <= 1e5
    logs = np.log10(Rs)  # uniform in log10 R over [-2, 5]: each decade gets its share
    assert (logs < 0).sum() >= 5 and (logs > 3).sum() >= 5
    lin = space.Vary("cost.R", 0.5, 2.0)  # a plain range draws as before (rng.uniform, same stream)
    rng = np.random.default_rng([1, 1, 13])  # plant_draw's stream: the friction draws, then the --vary fields
    n = len(doc["cost"]["R"])
    for _ in range(len(space.FRICTION_DRAW) * n):
        rng.uniform(-1.0, 1.0)
    assert space.plant_draw(doc, 1, 1, (lin,))["cost"]["R"] == [float(rng.uniform(0.5, 2.0)) for _ in range(n)]


def test_a_tiny_sweep_over_R_records_each_runs_R_and_the_game_effect(doc):
    v = space.parse_vary("cost.R=1e3:1e5:log")
    run = task.Run(1, 1)
    res = task.evaluate(doc, {}, (run,), duration=0.3, checks=(), vary=(v,))  # what a Dask worker runs
    assert "error" not in res and res["runs"][0].get("diverged") is None
    assert math.isfinite(res["runs"][0]["mean_abs_e"])
    row = sweep._row(res)
    row.update(space.drawn(doc, row["draw"], row["seed"], (v,)))
    R = row["vary"]["cost.R"]
    assert R == space.plant_draw(doc, 1, 1, (v,))["cost"]["R"] and all(1e3 <= r <= 1e5 for r in R)
    B = 1.0 / (doc["model"]["motor_inertia"][0] * doc["model"]["gear"][0])
    assert row["p_player_relative_change"] == [p_player_relative_change(r, B, g)
                                               for r, g in zip(R, doc["gains"]["gamma_p"], strict=True)]
    assert min(row["p_player_relative_change"]) > 1e-4  # at R ≥ 1e3 the game is no longer inert (x/2 ≥ 2e-4)
    nominal = {"verdicts": {"certified": True}, "conditions": []}
    out = report.sweep_json("s.toml", "reference", 0.3, 1, 2, (v,), nominal, [row])
    assert out["settings"]["vary"] == [{"path": "cost.R", "low": 1e3, "high": 1e5, "log": True}]
    text = report.sweep_markdown(out, "sweep")
    assert "`cost.R` in [1000, 100000] (log-uniform)" in text
    line = [ln for ln in text.splitlines() if ln.startswith("| 1 | 1 | ")]
    assert len(line) == 1 and f"{report.fmt(R[0])} / {report.fmt(R[1])}" in line[0]
    assert report.fmt(row["p_player_relative_change"][0]) in line[0]
