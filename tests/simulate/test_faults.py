"""Fault injection (``simulate --faults``): the faults file's validation, the fault loop, and the closed-loop
bounds of docs/faults.md with every fault kind, through the generated library's degraded mode.

The closed-loop test runs one fault of each kind on the collision-free reference spec (double, and a
dropout in float32) and asserts what the report states: no non-finite command and |u_i| <= u_max_i at
every sample; for the faults the degraded mode handles, |e| <= E_FAULT_RAD and a return into the paper's
steady band within T_rec. The stuck link encoder is the known exception (docs/faults.md): the step cannot
detect it and the report must say FAIL.

The loop is chaotic at the encoder-count level (docs/simulation.md): one controller parameter a few ulp
different -- another machine's rounding of the critic's initial weights w_c0, say -- is another draw of the
count sequence, and a bound met on one draw can be a lucky one (with the degraded mode before the holding
torque the step-error burst gave 0.0086 rad on joint 1 on one machine and 0.136 rad on one whose w_c0
differed in its last bits). So every bound is asserted on the worst case over the shipped values and the six
draws of :data:`PERTURBATIONS`: controller parameters (w_c0, RISE gains, the friction model) and plant parameters
(friction, a link mass) moved by 1-4 ulp with np.nextafter, with two fault seeds (the draws of the
intermittent faults). Why seven draws suffice (docs/faults.md, "Robustness over rounding"): over 25 such
draws the old degraded mode broke the excursion bound for the step-error burst on 13, so seven draws would
all have missed it with probability (12/25)^7 < 0.006; with the holding torque the worst of 25 draws is
0.031 rad (63 % of the bound, the intermittent motor-encoder dropouts, which the degraded mode does not
change) and 5.5 s of recovery (74 % of T_rec).
"""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
from tests_paths import ROOT

from mrm_codegen.cli import main
from mrm_codegen.plant.layout import plant_param_layout
from mrm_codegen.simulate import fault_report
from mrm_codegen.simulate.c_loop import run_c
from mrm_codegen.simulate.cli import collision_free
from mrm_codegen.simulate.fault_loop import run_fault
from mrm_codegen.simulate.faults import KINDS, Fault, FaultPlan, load_faults
from mrm_codegen.simulate.scenario import _gravity, make_scenario
from mrm_codegen.spec import load_spec
from mrm_codegen.symbolic.layout import param_layout

pytestmark = [pytest.mark.compile, pytest.mark.cli]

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


#: (label, "ctrl" or "plant" parameters, fields (every joint's elements), ulps, fault seed): the draws the
#: closed-loop bounds are also asserted on (module docstring; docs/faults.md "Robustness over rounding")
PERTURBATIONS = (
    ("w_c0 +1 ulp", "ctrl", ("w_c0",), 1, 11),
    ("w_c0 -2 ulp", "ctrl", ("w_c0",), -2, 3),
    ("alpha_iv, beta_iv +3 ulp", "ctrl", ("alpha_iv", "beta_iv"), 3, 11),
    ("model fc, gamma_iv -1 ulp", "ctrl", ("fc", "gamma_iv"), -1, 3),
    ("plant fc, fs -4 ulp", "plant", ("fc", "fs"), -4, 11),
    ("plant link mass +2 ulp", "plant", ("mass",), 2, 3),
)


def nudged(values: np.ndarray, layout, fields: tuple[str, ...], ulps: int, n: int) -> np.ndarray:
    """``values`` with every joint's elements of ``fields`` moved by ``ulps`` ulp (np.nextafter)."""
    out = np.array(values, dtype=float)
    for name in fields:
        for i in range(n):
            for k in range(*layout.slice(name, i).indices(len(out))):
                for _ in range(abs(ulps)):
                    out[k] = np.nextafter(out[k], np.inf if ulps > 0 else -np.inf)
    return out


@pytest.fixture(scope="module")
def scenario():
    return make_scenario(collision_free(load_spec()), "proposed", DURATION)


@pytest.fixture(scope="module")
def doc(scenario) -> dict:
    nominal, logs = fault_report.run_plan(scenario, PLAN, "double", quiet=True)
    return fault_report.report(scenario, PLAN, "<test>", "0" * 64, "double", nominal, logs)


@pytest.fixture(scope="module")
def docs(scenario, doc) -> dict[str, dict]:
    """The report of the plan on the shipped values and on every draw of PERTURBATIONS (same compiled library:
    the parameters are given at run time)."""
    s, n = scenario, scenario.st.n
    out = {"shipped values": doc}
    for label, where, fields, ulps, seed in PERTURBATIONS:
        params, sc = s.ctrl_params, s
        if where == "ctrl":
            params = nudged(s.ctrl_params, param_layout(s.st), fields, ulps, n)
        else:
            sc = dataclasses.replace(s, plant_params=nudged(s.plant_params, plant_param_layout(n), fields, ulps, n))
        plan = dataclasses.replace(PLAN, seed=seed)
        nominal, logs = fault_report.run_plan(sc, plan, "double", quiet=True, params=params)
        out[label] = fault_report.report(sc, plan, "<test>", "0" * 64, "double", nominal, logs)
    return out


def test_every_kind_is_covered():
    assert {f.kind for f in PLAN.faults} == set(KINDS)


def test_no_nonfinite_or_out_of_range_torque_reaches_the_plant(docs):
    for label, doc in docs.items():
        for r in doc["faults"]:
            assert r["nonfinite_u_samples"] == 0, (label, r["name"])
            assert all(u <= m for u, m in zip(r["max_abs_u_Nm"], r["u_max_Nm"], strict=True)), (label, r["name"])
            assert r["torque_ok"] and "diverged" not in r, (label, r["name"])
        assert doc["summary"]["torque_ok"], label


def test_excursion_and_recovery_within_the_stated_bounds(docs):
    """Every bound on every draw: the worst case over the shipped values and PERTURBATIONS."""
    bounds = docs["shipped values"]["settings"]["bounds"]
    assert bounds["recovery_s"] == pytest.approx([np.log(25) / 0.5 + 1.0] * 2)
    assert bounds["excursion_rad"] == 0.05
    worst: dict[str, tuple[float, str]] = {}
    for label, doc in docs.items():
        assert doc["settings"]["bounds"] == bounds, label
        for r in doc["faults"]:
            if r["name"] in UNDETECTED:
                continue
            worst[r["name"]] = max(worst.get(r["name"], (0.0, "")), (max(r["max_abs_e_rad"]), label))
            assert max(r["max_abs_e_rad"]) <= bounds["excursion_rad"], (label, r)
            assert all(t is not None and t <= b for t, b in zip(r["recovery_s"], bounds["recovery_s"],
                                                               strict=True)), (label, r)
            assert r["pass"], (label, r["name"])
    assert set(worst) == {f.name for f in PLAN.faults} - UNDETECTED


def test_the_draws_are_different_runs(docs):
    """The perturbations are draws of the chaotic loop, not copies of one run: the fault-free steady max |e|
    differs between them (the test above would otherwise check one run five times)."""
    steady = {tuple(d["nominal"]["steady_max_abs_e_rad"]) for d in docs.values()}
    assert len(steady) == len(docs), steady
    errors = {max(next(r for r in d["faults"] if r["name"] == "errors")["max_abs_e_rad"]) for d in docs.values()}
    assert len(errors) == len(docs), errors


def test_nudged_moves_exactly_the_named_elements_by_ulps(scenario):
    s = scenario
    layout = param_layout(s.st)
    p = nudged(s.ctrl_params, layout, ("w_c0",), -2, s.st.n)
    changed = np.flatnonzero(p != s.ctrl_params)
    assert [layout.names()[k] for k in changed] == [f"j{j}_w_c0_{k}" for j in (1, 2) for k in range(5)]
    assert np.all(p[changed] == np.nextafter(np.nextafter(s.ctrl_params[changed], -np.inf), -np.inf))


def test_degraded_mode_is_what_ran(doc):
    rows = {r["name"]: r for r in doc["faults"]}
    for name in ("link dropout", "torque nan", "errors"):  # rejected samples: each one a non-OK step
        assert rows[name]["non_ok_steps"] == rows[name]["hit_samples"] > 0, name
    for name in ("link jump", "torque range", "torque stuck"):  # finite readings: accepted, guarded by (71)
        assert rows[name]["non_ok_steps"] == 0, name
    assert rows["missed"]["missed_periods"] == rows["missed"]["hit_samples"] > 0
    assert doc["nominal"]["non_ok_steps"] == 0


def test_the_arm_is_held_by_the_gravity_torque_during_a_burst_of_step_errors(scenario):
    """In the holding phase of the 200-ms burst of step errors the command is constant and is the plant's
    gravity torque G(q)/gear at the fault within one motor-encoder count of torsion (the resolution of
    tau_F_hat: 2 pi/2000 rad at the motor, 0.42 Nm at the link, 4.2 mNm at the motor; measured 1.3 mNm), not
    the tracking command (0.09 Nm from it: the friction compensation of the motion) nor u_safe = 0; and the
    arm is at rest: from 50 ms into the phase the link encoder moves by at most one count (its floor
    quantisation; measured over +-1..7 ulp of w_c0: at most 1 count from 20 ms on)."""
    s = scenario
    k, f = next((k, f) for k, f in enumerate(PLAN.faults) if f.name == "errors")
    log = run_fault(s, f, f.mask(s.T, s.K, PLAN.seed, k), 1)
    d = s.spec.degraded
    t_hold = f.start + (d.hold_periods + d.holding_ramp_periods) * s.T
    hold = (log.t >= t_hold + 1e-9) & (log.t < f.end - 1e-9)
    assert hold.sum() > 0.8 * f.duration / s.T - d.hold_periods - d.holding_ramp_periods
    u = log.u[hold]
    assert np.all(u == u[0])
    names = s.ps.state_names()
    x = s.x0.copy()
    at = np.searchsorted(log.t, f.start)
    for i in range(s.st.n):
        x[names.index(f"j{i + 1}_q")] = log.meas[at, 3 * i]
    holding = _gravity(s.ps)(x, s.plant_params)[0] / np.array(s.spec.model.gear)
    sens, gear = s.spec.plant.sensors, np.array(s.spec.model.gear)
    # one motor count of torsion at the small-torque stiffness e_F10, at the motor: 0.42 Nm / gear = 4.2 mNm
    one_count_nm = np.array(s.spec.model.e_F10) * 2 * np.pi / (sens.motor_lines * sens.quadrature) / gear ** 2
    assert np.all(np.abs(u[0] - holding) <= one_count_nm), (u[0], holding)
    before = log.u[(log.t >= f.start - 0.1) & (log.t < f.start)].mean(axis=0)
    assert np.all(np.abs(before - holding) > 10 * one_count_nm), (before, holding)
    rest = (log.t >= t_hold + 0.05) & (log.t < f.end)
    lsb = 2 * np.pi / 2 ** sens.link_bits
    assert np.all(np.ptp(log.meas[rest][:, 0::3], axis=0) <= lsb * (1 + 1e-9)), np.ptp(log.meas[rest][:, 0::3], axis=0)


def test_the_undetected_stuck_link_encoder_is_reported_as_a_failure(docs):
    for label, doc in docs.items():
        r = next(r for r in doc["faults"] if r["name"] == "link stuck")
        assert r["non_ok_steps"] == 0 and not r["excursion_ok"] and not r["pass"], label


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
