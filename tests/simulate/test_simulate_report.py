"""table2.md: diverged and lost runs marked instead of meaningless percentages, pass/fail against the
paper's steady bounds, the by-construction note on mean |u|, metrics from the plant truth and from the
sensors, labelled; and the sensor metrics themselves."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest
from closed_loop_cases import case_id, perturbed_cases, shipped_run

from mrm_codegen.simulate import metrics as mx
from mrm_codegen.simulate import run_closed_loop
from mrm_codegen.simulate.report import table2_markdown

# its closed loops run through the compiled loop (run_closed_loop's default): not in the quick tier
pytestmark = pytest.mark.compile


def _joint(e: float, edot: float = 1e-3, u: float = 80.0, se: float = 1e-4, sed: float = 5e-4) -> dict:
    return {"mean_abs_e": e, "mean_abs_edot": edot, "mean_abs_u_mNm": u, "steady_max_abs_e": se,
            "steady_max_abs_edot": sed, "collision_recovery_s": 0.05, "torque_estimate_rms_Nm": 0.2}


def _methods(**over) -> dict:
    m = {"proposed": {"joint1": _joint(4.36e-5), "joint2": _joint(3.65e-5)},
         "baseline": {"joint1": _joint(1.07e-2, u=100.0), "joint2": _joint(3.38e-3, u=87.0)},
         "proposed_u2_off": {"joint1": _joint(1.77), "joint2": _joint(6.2)}}
    m.update(over)
    return m


def _checks(lost_u2: bool = True) -> dict:
    ok = {"tracking_lost": [False, False], "max_abs_e": [1e-3, 1e-3], "reference_amplitude": [0.52, 0.79]}
    return {"proposed": ok, "baseline": ok,
            "proposed_u2_off": {"tracking_lost": [lost_u2, lost_u2], "max_abs_e": [4.61, 11.4],
                                "reference_amplitude": [0.52, 0.79]}}


def _section(text: str, title: str) -> str:
    return text.split(title, 1)[1].split("\n## ", 1)[0]


def _cells(line: str) -> list[str]:
    """Cells of a Markdown row (the headers escape their own bars as \\|)."""
    return line.strip()[2:-2].split(" | ")


def _percentages(text: str) -> list[float]:
    return [float(x) for x in re.findall(r"([+-]\d+(?:\.\d+)?) %", text)]


def test_lost_tracking_is_marked_not_a_huge_percentage():
    text = table2_markdown(_methods(), checks=_checks())
    abl = _section(text, "## Ablations")
    assert all(abs(p) < 1e4 for p in _percentages(text))  # the issue saw "+16972464.9 %" here
    rows = [ln for ln in abl.splitlines() if ln.startswith("| proposed_u2_off")]
    assert len(rows) == 2 and all("tracking lost" in r and "11.4 rad" in text for r in rows)


def test_without_the_check_the_change_would_be_printed():
    """The marking comes from the tracking_lost check (a control for the test above)."""
    text = table2_markdown(_methods(), checks=_checks(lost_u2=False))
    assert any(p > 1e6 for p in _percentages(text)) and "tracking lost" not in text


@pytest.mark.parametrize("bad", [
    {"diverged": {"t_s": 16.5}, "joint1": _joint(float("nan")), "joint2": _joint(float("inf"))},
    {"diverged": {"t_s": 16.5}},                                   # metrics missing altogether
    {"joint1": _joint(float("nan")), "joint2": _joint(None)},       # no record, non-finite / missing values
])
def test_a_diverged_baseline_is_marked_everywhere(bad):
    text = table2_markdown(_methods(baseline=bad), checks=_checks())
    main = text.split("## Relative change", 1)[0]
    base_rows = [ln for ln in main.splitlines() if ln.startswith("| existing method")]
    assert len(base_rows) == 2 and all("diverged" in r for r in base_rows)
    assert not re.search(r"\b(nan|inf)\b", text.lower())
    rel = _section(text, "## Relative change, proposed vs baseline")
    rows = [_cells(ln) for ln in rel.splitlines() if re.match(r"\| \d \|", ln)]
    # columns: joint, then (paper, ours) per metric: the paper's changes stay, ours say why they are missing
    assert len(rows) == 2
    for r in rows:
        assert all(c.endswith("%") for c in r[1::2])
        assert all("baseline: diverged" in c for c in r[2::2])
    if "diverged" in bad:
        assert "diverged** at t = 16.5 s" in text


def test_steady_state_pass_fail_uses_each_methods_bound():
    m = _methods(proposed={"joint1": _joint(1e-4, se=1.9e-3, sed=0.9e-3), "joint2": _joint(1e-4, se=2.1e-3)},
                 baseline={"joint1": _joint(1e-3, se=3.9e-3, sed=1.9e-3), "joint2": _joint(1e-3, se=4.1e-3)})
    steady = _section(table2_markdown(m, checks=_checks()), "## Steady state")
    rows = {tuple(_cells(ln)[:2]): _cells(ln)[2:]
            for ln in steady.splitlines() if ln.startswith("| proposed |") or ln.startswith("| baseline |")}
    # columns: max|e|, bound, pass?, max|ė|, bound, pass?, recovery, RMS (plant truth only here)
    assert rows[("proposed", "1")][:6] == ["0.0019", "< 2e-03", "pass", "0.0009", "< 1e-03", "pass"]
    assert rows[("proposed", "2")][2] == "**FAIL**" and rows[("proposed", "2")][5] == "pass"
    assert rows[("baseline", "1")][:6] == ["0.0039", "< 4e-03", "pass", "0.0019", "< 2e-03", "pass"]
    assert rows[("baseline", "2")][2] == "**FAIL**"


def test_truth_and_sensor_columns_are_labelled_and_carry_their_values():
    measured = {name: {j: {"mean_abs_e": 7.77e-5, "mean_abs_edot": 5.55e-3, "steady_max_abs_e": 3.33e-4,
                           "steady_max_abs_edot": 0.0888} for j in ("joint1", "joint2")}
                for name in ("proposed", "baseline", "proposed_u2_off")}
    text = table2_markdown(_methods(), measured, _checks())
    head = next(ln for ln in text.splitlines() if ln.startswith("| method | joint | mean"))
    row = next(ln for ln in text.splitlines() if ln.startswith("| proposed method | 1"))
    cells = dict(zip(_cells(head), _cells(row), strict=True))
    assert cells["mean \\|e\\| [rad] ours, plant truth"] == "4.36e-05"
    assert cells["mean \\|e\\| [rad] ours, sensors"] == "7.77e-05"
    assert cells["mean \\|ė\\| [rad/s] ours, sensors"] == "0.00555"
    assert "0.0888" in _section(text, "## Steady state") and "sensors: pass?" in text


def test_mean_u_change_is_flagged_as_by_construction():
    rel = _section(table2_markdown(_methods(), checks=_checks()), "## Relative change, proposed vs baseline")
    rows = [ln for ln in rel.splitlines() if re.match(r"\| \d \|", ln)]
    assert rows and all(ln.rstrip(" |").endswith("¹") for ln in rows)
    assert "¹ By construction" in rel and "tuned" in rel


@pytest.fixture(scope="module")
def short_run(reference_spec):
    return run_closed_loop(reference_spec, "proposed", 6.0, log_every=4)


def test_sensor_metrics_are_the_encoder_and_velocity_estimate(short_run, reference_spec):
    log = short_run
    meas = mx.measured_metrics(log)
    truth, _ = mx.joint_metrics(log)
    lsb = 2 * math.pi / 2 ** reference_spec.plant.sensors.link_bits  # floor quantisation: 0 <= q - q_L < lsb
    for j in range(2):
        e_meas = log.diag_of("e", j)
        assert np.all((log.e[:, j] - e_meas >= -1e-12) & (log.e[:, j] - e_meas < lsb + 1e-12))
        m = meas[f"joint{j + 1}"]
        assert abs(m["mean_abs_e"] - truth[f"joint{j + 1}"]["mean_abs_e"]) <= lsb
        edot_meas = log.diag_of("x2", j) - log.qd_d[:, j]
        assert m["mean_abs_edot"] == pytest.approx(np.mean(np.abs(edot_meas)), rel=1e-12)
        steady = mx.steady_mask(log)
        assert m["steady_max_abs_edot"] == pytest.approx(np.abs(edot_meas[steady]).max(), rel=1e-12)


def test_tracking_lost_check(short_run, reference_spec):
    """The threshold is the reference's amplitude |A_i| (the spec's, -30° and 45°), not half the range the 6-s run
    covers (0.41 of it: sin(2π 6/40) = 0.81 of A from q_d(0) = offset)."""
    _, checks = mx.joint_metrics(short_run)
    assert checks["tracking_lost"] == [False, False]
    amp = np.abs(reference_spec.reference.amplitude)
    assert checks["reference_amplitude"] == pytest.approx(list(amp), rel=1e-15)
    covered = (short_run.q_d.max(axis=0) - short_run.q_d.min(axis=0)) / 2
    assert np.all(covered < 0.45 * amp)
    bad = short_run
    saved = bad.q.copy()
    try:
        bad.q[-1, 1] = bad.q_d[-1, 1] + 2 * amp[1]  # one sample off by twice the motion
        assert mx.joint_metrics(bad)[1]["tracking_lost"] == [False, True]
    finally:
        bad.q[:] = saved


@pytest.mark.parametrize("case", list(perturbed_cases(3, seeds=(None, 2, 3)))[1:], ids=case_id)
def test_tracking_not_lost_over_perturbations(case):
    """The check's "not lost" above is a closed-loop claim: it holds on the same run with the parameters a few ulp
    off, and with two other collision seeds (tests/closed_loop_cases.py). Measured over these 12 cases: max |e|
    at most 0.33 % of the reference amplitude (the start-up transient)."""
    seed, edit = case
    assert mx.joint_metrics(shipped_run(edit=edit, seed=seed))[1]["tracking_lost"] == [False, False]
