"""Fault injection (``simulate --faults``): the faults file's validation, the fault loop, and the closed-loop
bounds of docs/faults.md with every fault kind, through the generated library's degraded mode.

The closed-loop test runs one fault of each kind on the collision-free reference spec (double, and a
dropout in float32) and asserts what the report states: no non-finite command and |u_i| <= u_max_i at
every sample; for the faults the degraded mode handles, |e| <= E_FAULT_RAD and a return into the paper's
steady band within T_rec. The stuck link encoder is the known exception (docs/faults.md): the step cannot
detect it and the report must say FAIL.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from mrm_codegen.cli import main
from mrm_codegen.simulate import fault_report
from mrm_codegen.simulate.c_loop import run_c
from mrm_codegen.simulate.cli import collision_free
from mrm_codegen.simulate.fault_loop import run_fault
from mrm_codegen.simulate.faults import KINDS, Fault, FaultPlan, load_faults
from mrm_codegen.simulate.scenario import make_scenario
from mrm_codegen.spec import load_spec

ROOT = Path(__file__).resolve().parents[1]
DURATION = 14.0  # a fault at 6 s + its recovery bound (7.44 s at alpha_e = 0.5 1/s) + the dwell

#: one fault of every kind (the shipped example has these and more)
PLAN = FaultPlan(seed=3, source="<test>", faults=(
    Fault("link jump", "jump", "q_link", 0, 6.0, 0.02, counts=1000),
    Fault("motor jump", "jump", "theta_motor", 1, 6.0, 0.02, counts=200),
    Fault("link dropout", "dropout", "q_link", 0, 6.0, 0.05),
    Fault("motor dropouts", "dropout", "theta_motor", 0, 6.0, 0.5, rate=0.3),
    Fault("torque stuck", "stuck", "tau_motor", 0, 6.0, 0.1),
    Fault("torque nan", "nan", "tau_motor", 1, 6.0, 0.05),
    Fault("torque range", "out_of_range", "tau_motor", 0, 6.0, 0.1, value=50.0),
    Fault("missed", "missed_period", None, None, 6.0, 0.01, rate=0.2),
    Fault("errors", "step_errors", None, None, 6.0, 0.2),
    Fault("link stuck", "stuck", "q_link", 1, 6.0, 0.02),
))
UNDETECTED = {"link stuck"}


@pytest.fixture(scope="module")
def doc() -> dict:
    s = make_scenario(collision_free(load_spec()), "proposed", DURATION)
    nominal, logs = fault_report.run_plan(s, PLAN, "double", quiet=True)
    return fault_report.report(s, PLAN, "<test>", "0" * 64, "double", nominal, logs)


def test_every_kind_is_covered():
    assert {f.kind for f in PLAN.faults} == set(KINDS)


def test_no_nonfinite_or_out_of_range_torque_reaches_the_plant(doc):
    for r in doc["faults"]:
        assert r["nonfinite_u_samples"] == 0, r["name"]
        assert all(u <= m for u, m in zip(r["max_abs_u_Nm"], r["u_max_Nm"], strict=True)), r["name"]
        assert r["torque_ok"] and "diverged" not in r, r["name"]
    assert doc["summary"]["torque_ok"]


def test_excursion_and_recovery_within_the_stated_bounds(doc):
    bounds = doc["settings"]["bounds"]
    assert bounds["recovery_s"] == pytest.approx([np.log(25) / 0.5 + 1.0] * 2)
    for r in doc["faults"]:
        if r["name"] in UNDETECTED:
            continue
        assert max(r["max_abs_e_rad"]) <= bounds["excursion_rad"], r
        assert all(t is not None and t <= b for t, b in zip(r["recovery_s"], bounds["recovery_s"], strict=True)), r
        assert r["pass"], r["name"]


def test_degraded_mode_is_what_ran(doc):
    rows = {r["name"]: r for r in doc["faults"]}
    for name in ("link dropout", "torque nan", "errors"):  # rejected samples: each one a non-OK step
        assert rows[name]["non_ok_steps"] == rows[name]["hit_samples"] > 0, name
    for name in ("link jump", "torque range", "torque stuck"):  # finite readings: accepted, guarded by (71)
        assert rows[name]["non_ok_steps"] == 0, name
    assert rows["missed"]["missed_periods"] == rows["missed"]["hit_samples"] > 0
    assert doc["nominal"]["non_ok_steps"] == 0


def test_the_undetected_stuck_link_encoder_is_reported_as_a_failure(doc):
    r = next(r for r in doc["faults"] if r["name"] == "link stuck")
    assert r["non_ok_steps"] == 0 and not r["excursion_ok"] and not r["pass"]


def test_fault_loop_without_a_fault_is_the_normal_loop():
    s = make_scenario(collision_free(load_spec()), "proposed", 1.0)
    ref = run_c(s, log_every=4)
    log = run_fault(s, None, None, 4)
    assert np.array_equal(ref.u, log.u) and np.array_equal(ref.e, log.e) and log.non_ok == 0


def test_float32_dropout_recovers():
    s = make_scenario(collision_free(load_spec()), "proposed", DURATION)
    f = Fault("link dropout", "dropout", "q_link", 0, 6.0, 0.05)
    log = run_fault(s, f, f.mask(s.T, s.K, 0, 0), 4, "single")
    bound = fault_report.recovery_bound(s.spec.gains.alpha_e)
    r = fault_report.fault_measures(f, log, bound, np.array(s.spec.model.u_max), 200)
    assert r["non_ok_steps"] == 200 and r["torque_ok"] and r["pass"], r


def test_intermittent_faults_are_seeded():
    f = Fault("x", "dropout", "q_link", 0, 6.0, 0.5, rate=0.3)
    a, b, c = f.mask(2.5e-4, 40000, 1, 0), f.mask(2.5e-4, 40000, 1, 0), f.mask(2.5e-4, 40000, 2, 0)
    assert np.array_equal(a, b) and not np.array_equal(a, c) and 0.2 * 2000 < a.sum() < 0.4 * 2000


BAD = [
    ("kind", '[[fault]]\nkind = "jmp"\nstart = 6\nduration = 0.1\n', "fault[1].kind = 'jmp': expected one of"),
    ("start", '[[fault]]\nkind = "step_errors"\nduration = 0.1\n', "fault[1].start = '<missing>'"),
    ("signal", '[[fault]]\nkind = "jump"\nsignal = "tau_motor"\njoint = 1\ncounts = 3\nstart = 6\nduration = 1\n',
     "fault[1].signal = 'tau_motor': expected one of q_link, theta_motor"),
    ("joint", '[[fault]]\nkind = "nan"\nsignal = "q_link"\njoint = 3\nstart = 6\nduration = 1\n',
     "fault[1].joint = 3: expected an integer in [1, 2]"),
    ("counts", '[[fault]]\nkind = "stuck"\nsignal = "q_link"\njoint = 1\ncounts = 3\nstart = 6\nduration = 1\n',
     "fault[1].counts = 3: expected no counts"),
    ("rate", '[[fault]]\nkind = "step_errors"\nstart = 6\nduration = 1\nrate = 0\n', "fault[1].rate = 0"),
    ("key", '[[fault]]\nkind = "step_errors"\nstart = 6\nduration = 1\nlenght = 2\n', "fault[1].lenght = 2"),
    ("second", '[[fault]]\nkind = "step_errors"\nstart = 6\nduration = 1\n[[fault]]\nkind = "nan"\n',
     "fault[2].signal = None"),
    ("duration", '[[fault]]\nkind = "step_errors"\nstart = 6\nduration = "1 parsec"\n', "fault[1].duration"),
    ("early", '[[fault]]\nkind = "step_errors"\nstart = 1\nduration = 0.1\n',
     "fault[1].start = 1: expected a time >= 5"),
    ("late", '[[fault]]\nkind = "step_errors"\nstart = 9\nduration = 0.1\n', "fault[1].start = 9: expected start +"),
    ("none", 'seed = 1\n', "fault = '<missing>': expected at least one [[fault]]"),
    ("toml", '[[fault]\n', "expected valid TOML"),
    ("seed", 'seed = -1\n[[fault]]\nkind = "step_errors"\nstart = 6\nduration = 1\n', "seed = -1"),
]


@pytest.mark.parametrize("name,text,needle", BAD, ids=[b[0] for b in BAD])
def test_malformed_faults_file_is_one_line_exit_2_nothing_written(name, text, needle, tmp_path, capsys):
    path = tmp_path / "faults.toml"
    path.write_text(text)
    out = tmp_path / "out"
    assert main(["simulate", "--out", str(out), "--method", "proposed", "--duration", "10", "--quiet",
                 "--faults", str(path)]) == 2
    err = capsys.readouterr().err
    assert needle in err and err.count("\n") == 1, err
    assert not out.exists()


def test_missing_faults_file(tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["simulate", "--out", str(out), "--quiet", "--faults", str(tmp_path / "nope.toml")]) == 2
    assert "expected an existing faults file" in capsys.readouterr().err and not out.exists()


def test_shipped_example_is_valid():
    plan = load_faults(str(ROOT / "examples" / "faults.toml"), 2)
    assert {f.kind for f in plan.faults} == set(KINDS)
    plan.check_fits(80.0, 7.54, 5.0)


def test_cli_writes_the_report_into_the_simulate_folder(tmp_path):
    path = tmp_path / "faults.toml"
    path.write_text('seed = 2\n[[fault]]\nname = "bus error"\nkind = "nan"\nsignal = "tau_motor"\njoint = 2\n'
                    'start = 6\nduration = "50 ms"\n')
    out = tmp_path / "out"
    assert main(["simulate", "--out", str(out), "--method", "proposed", "--duration", str(DURATION), "--quiet",
                 "--faults", str(path)]) == 0
    metrics = json.loads((out / "metrics.json").read_text())
    assert {"faults.md", "faults.json", "fault01_bus_error.png"} <= set(metrics["files"])
    assert metrics["settings"]["faults"]["passed"] == "1 of 1"
    doc = json.loads((out / "faults.json").read_text())
    assert doc["faults"][0]["pass"] and doc["settings"]["seed"] == 2
    assert "| 1 | bus error | nan |" in (out / "faults.md").read_text()
