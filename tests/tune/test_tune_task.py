"""The evaluation task of sweep/tune (mrm_codegen/tune/task.py) and what it varies (tune/space.py)."""

from __future__ import annotations

import pickle

import pytest

from mrm_codegen.errors import UserError
from mrm_codegen.tune import space, task
from mrm_codegen.validation import load_valid_spec
from mrm_codegen.verify import constants


@pytest.fixture(scope="module")
def doc():
    return space.document(load_valid_spec(None))


def test_default_space_is_per_joint_and_a_tune_table_replaces_it():
    ps = space.gain_space(None, 2, "s.toml")
    assert {p.key for p in ps} >= {"alpha_iv[j1]", "alpha_iv[j2]", "W_bar[j1]", "gamma_iv[j2]"}
    ps = space.gain_space({"W_bar": [0.01, 1.0]}, 2, "s.toml")
    assert [(p.key, p.low, p.high, p.log) for p in ps] == [("W_bar[j1]", 0.01, 1.0, True),
                                                           ("W_bar[j2]", 0.01, 1.0, True)]


@pytest.mark.parametrize("table, needle", [({"alpha_x": [1, 2]}, "[tune] alpha_x"),
                                           ({"W_bar": [2.0, 1.0]}, "non-empty"),
                                           ({"W_bar": [1.0, 1.0]}, "non-empty"),
                                           ({"W_bar": 3.0}, "range [low, high]"), ({}, "empty")])
def test_bad_tune_table_is_one_line_error(table, needle):
    with pytest.raises(UserError, match=None) as exc:
        space.gain_space(table, 2, "s.toml")
    assert needle in str(exc.value) and "\n" not in str(exc.value)


@pytest.mark.parametrize("text, needle", [("plant.links.mass=2:1", "non-empty"), ("plant.links.masss=1:2", "not a "),
                                          ("meta.name=1:2", "not a "), ("plant.links.mass", "NAME=LOW:HIGH"),
                                          ("plant.links.mass=a:b", "numbers")])
def test_bad_vary_is_one_line_error(text, needle):
    with pytest.raises(UserError) as exc:
        space.parse_vary(text)
    assert needle in str(exc.value)


def test_plant_draws_stay_within_table1_rho(doc):
    """A draw > 0 moves the true friction but keeps Property 1 PROVED (|f - f^| <= rho); draw 0 is the spec's."""
    assert space.plant_draw(doc, 0, 5)["plant"]["friction"] == doc["plant"]["friction"]
    for draw in range(1, 6):
        d = space.plant_draw(doc, draw, 5)
        assert d["plant"]["friction"]["fb"] != doc["plant"]["friction"]["fb"]
        assert d["plant"]["collisions"]["seed"] == 5
        p1 = [c for c in constants.property_conditions(space.build(d, "draw")) if c.id.startswith("P1")]
        assert p1 and all(c.verdict.value == "PROVED" for c in p1)
    assert space.plant_draw(doc, 3, 5) == space.plant_draw(doc, 3, 5)  # re-runnable from (seed, draw)


def test_summary_binds_on_the_smallest_gain_margin_and_on_missing_margins():
    rows = [{"id": "T1a[j1]", "verdict": "PROVED", "margin": 0.3, "remedy": None},
            {"id": "rho[j1]", "verdict": "PROVED", "margin": 0.01, "remedy": None},
            {"id": "P2-axes", "verdict": "PROVED", "margin": 0.0, "remedy": None}]
    s = task.verdict_summary(rows)
    assert (s["certified"], s["margin"], s["binding"]) == (True, 0.01, "rho[j1]")  # P2's 0 is not a gain margin
    rows[0] = {"id": "T1a[j1]", "verdict": "DISPROVED", "margin": -0.4, "remedy": "alpha_iv > 1366"}
    s = task.verdict_summary(rows)
    assert (s["certified"], s["margin"], s["binding"], s["binding_remedy"]) == (False, -0.4, "T1a[j1]",
                                                                                "alpha_iv > 1366")
    rows[1] = {"id": "rho[j1]", "verdict": "UNKNOWN", "margin": None, "remedy": None}
    assert task.verdict_summary(rows)["binding"] == "rho[j1]"


def test_evaluate_is_picklable_and_reports_verdicts_and_metrics(doc):
    """The task pickles (a Dask worker receives it) and returns verify's own verdicts and the run metrics."""
    assert pickle.loads(pickle.dumps(task.evaluate)) is task.evaluate
    r = task.evaluate(doc, {"W_bar[j1]": 0.5}, (task.Run(1, 0), task.Run(1, 1)), duration=0.5,
                      checks=task.PLANT_CHECKS)
    pickle.dumps(r)
    assert r["gains"] == {"W_bar[j1]": 0.5} and len(r["runs"]) == 2
    assert {c["id"] for c in r["conditions"]} >= {"P1[j1]", "game[j2]"}
    assert all(c["verdict"] == "PROVED" for c in r["conditions"])
    assert r["metrics"]["mean_abs_e"] > 0 and r["metrics"]["mean_abs_u_mNm"] > 0
    assert r["runs"][0]["mean_abs_e"] != r["runs"][1]["mean_abs_e"]  # the draw changed the plant
    bad = task.evaluate(doc, {"gamma_p[j1]": 1e-30}, (), duration=0.5, checks=task.PLANT_CHECKS)
    assert bad["verdicts"]["binding"] == "spec validation" and "gamma_p" in bad["error"]


def test_every_command_accepts_a_tune_table_and_refuses_a_tune_that_is_not_one():
    from mrm_codegen.errors import SpecError
    from mrm_codegen.validation import parse_valid_spec

    text = space.dump_spec(load_valid_spec(None))
    assert parse_valid_spec(text + "\n[tune]\nW_bar = [0.1, 1.0]\n") == parse_valid_spec(text)
    with pytest.raises(SpecError, match="tune = 3: expected a table"):
        parse_valid_spec("tune = 3\n" + text)


def test_search_margin_counts_only_conditions_the_searched_gains_act_on():
    rows = [{"id": "T1b[j1]", "verdict": "PROVED", "margin": 0.2, "remedy": None},
            {"id": "rho[j2]", "verdict": "PROVED", "margin": 0.05, "remedy": None},
            {"id": "C4-corrected[j1]", "verdict": "PROVED", "margin": 2e-7, "remedy": None}]
    assert task.search_margin(rows, frozenset({"gamma_iv"})) == (0.05, "rho[j2]")  # C4 does not read gamma_iv
    assert task.search_margin(rows, frozenset({"gamma_p"})) == (2e-7, "C4-corrected[j1]")
    assert task.search_margin(rows, frozenset({"alpha_c"})) == (None, None)
