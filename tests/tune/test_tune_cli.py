"""``mrm-codegen sweep`` and ``mrm-codegen tune`` end to end on a local Dask cluster (short runs, tiny budgets),
and their bad input: one-line errors, exit 2, nothing written."""

from __future__ import annotations

import json
import math
import sqlite3
import warnings
from pathlib import Path

import pytest
from tests_paths import ROOT

from mrm_codegen.cli import main
from mrm_codegen.simulate import run_closed_loop
from mrm_codegen.simulate.metrics import joint_metrics
from mrm_codegen.spec.dump import dump_spec
from mrm_codegen.spec.loader import load_spec
from mrm_codegen.tune import front, task
from mrm_codegen.validation import load_valid_spec

pytestmark = [pytest.mark.cli]

#: a gain box around a point verify proves (W_bar = 0.5, gamma_iv = 8000 with the shipped alpha_iv, beta_iv:
#: T1b needs gamma_iv > beta_iv 2 W_bar S' ~ 350 * 0.6 * 2 * 13.7 = 5.7e3 at the top of the box), so a
#: budget of two finds a certified gain set
CERTIFIABLE = '\n[tune]\nW_bar = [0.3, 0.6]\ngamma_iv = [7000.0, 9000.0]\n'
DURATION = "6"  # > the 5-s start of the steady window, so steady max |e| exists


def tuned_spec(tmp_path: Path, table: str = CERTIFIABLE) -> Path:
    p = tmp_path / "spec.toml"
    p.write_text((ROOT / "specs" / "reference.toml").read_text(encoding="utf-8") + table, encoding="utf-8")
    return p


@pytest.mark.slow
def test_sweep_reports_distributions_and_rerunnable_worst_cases(tmp_path, capsys):
    out = tmp_path / "sw"
    assert main(["sweep", "--seeds", "2", "--draws", "2", "--duration", DURATION, "--out", str(out), "--quiet",
                 "--vary", "plant.links.mass=0.5:1.6"]) == 0
    rep = json.loads((out / "report.json").read_text())
    assert rep["summary"]["runs"] == 4 and {(r["seed"], r["draw"]) for r in rep["runs"]} == {(1, 0), (1, 1), (2, 0),
                                                                                              (2, 1)}
    assert not rep["nominal"]["certified"] and "T1b[j1]" in rep["nominal"]["not_proved"]  # verify's own verdict
    assert (out / "sweep.png").stat().st_size > 0 and "| seed | draw |" in (out / "report.md").read_text()
    w = rep["worst"][0]
    assert w["steady_max_abs_e"] == max(r["steady_max_abs_e"] for r in rep["runs"])
    # the worst case's spec re-runs it: the same closed loop, the same number
    per_joint, _ = joint_metrics(run_closed_loop(load_valid_spec(out / w["spec"]), duration=float(DURATION)))
    again = max(m["steady_max_abs_e"] for m in per_joint.values())
    assert math.isclose(again, w["steady_max_abs_e"], rel_tol=1e-12, abs_tol=1e-15)
    assert rep["files"] and all((out / f).is_file() for f in rep["files"])


@pytest.mark.slow
def test_tune_finds_certified_gains_and_writes_a_spec_that_verify_passes(tmp_path, capfd):
    """(Resuming mid-run is tested with an interrupt below; here the same command again says it resumed, and
    neither run writes a warning to stderr, the Dask workers' included: capfd reads file descriptor 2.)"""
    spec = tuned_spec(tmp_path)
    out = tmp_path / "tu"
    args = ["tune", "--spec", str(spec), "--seeds", "1", "--duration", DURATION, "--out", str(out), "--quiet"]
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        assert main([*args, "--budget", "2"]) == 0
        assert main([a for a in args if a != "--quiet"] + ["--budget", "2"]) == 0  # nothing left to evaluate
    assert not caught, [str(w.message) for w in caught]
    ran = capfd.readouterr()
    assert ran.err == "", ran.err
    assert ran.out.splitlines()[0] == "resumed: 2 of 2 candidates done (study.db in the --out folder)", ran.out
    rep = json.loads((out / "report.json").read_text())
    assert rep["candidates_evaluated"] == 2 and rep["certified"] == 2
    best = rep["best"]
    assert best["certified"] and best["confirmed_at_verify_tolerance"]["certified"] and best["spec"] == "best.toml"
    assert best["ranked_by"] == front.BY_STEADY_E
    assert rep["pareto_front"] and all(c["certified"] for c in rep["pareto_front"])
    assert rep["shipped"]["gains"]["W_bar[j1]"] == 0.6  # the shipped 50 clipped into the box: the first candidate
    # best.toml round-trips `mrm-codegen spec` and every required condition is PROVED (verify exit 0)
    text = (out / "best.toml").read_text()
    assert dump_spec(load_spec(out / "best.toml")) == text
    assert main(["spec", "--spec", str(out / "best.toml")]) == 0 and capfd.readouterr().out == text
    from mrm_codegen.verify.runner import verify_spec

    result = verify_spec(load_valid_spec(out / "best.toml"), out / "best.toml", checks=task.CONDITION_CHECKS)
    assert result.exit_code == 0, result.summary
    assert [k for k in load_spec(out / "best.toml").gains.W_bar] == [best["gains"]["W_bar[j1]"],
                                                                     best["gains"]["W_bar[j2]"]]
    db = sqlite3.connect(out / "study.db")
    assert db.execute("select count(*) from trials where state = 'COMPLETE'").fetchone()[0] == 2


@pytest.mark.parametrize("argv, table, needle", [
    (["tune"], "\n[tune]\nalpha_x = [1.0, 2.0]\n", "[tune] alpha_x"),
    (["tune"], "\n[tune]\nW_bar = [2.0, 1.0]\n", "[tune] W_bar"),
    (["sweep", "--vary", "plant.links.mass=2:1"], "", "--vary"),
    (["sweep", "--vary", "plant.links.masss=1:2"], "", "--vary"),
    (["tune", "--scheduler", "tcp://127.0.0.1:9"], "", "--scheduler tcp://127.0.0.1:9: no Dask scheduler answers"),
    (["sweep", "--scheduler", "tcp://127.0.0.1:9"], "", "--scheduler tcp://127.0.0.1:9: no Dask scheduler answers"),
    # a bare host:port is an address Dask accepts (tcp): parsed, then refused for want of a scheduler
    (["tune", "--scheduler", "127.0.0.1:9"], "", "--scheduler 127.0.0.1:9: no Dask scheduler answers"),
    (["tune", "--scheduler", "http://127.0.0.1:9"], "", "unknown scheme 'http'"),
    (["sweep", "--scheduler", "127.0.0.1:port"], "", "expected a Dask scheduler address"),
    # a run that ends before the steady window: every steady max |e| would be null (issue 22)
    (["tune", "--duration", "5"], "", "--duration 5 s is not longer than the steady window's start (5 s)"),
    (["sweep", "--duration", "4.5"], "", "--duration 4.5 s is not longer than the steady window's start (5 s)"),
])
def test_bad_input_is_one_line_exit_2_and_nothing_written(tmp_path, capsys, argv, table, needle):
    out = tmp_path / "out"
    code = main([*argv, "--spec", str(tuned_spec(tmp_path, table)), "--seeds", "1", "--out", str(out), "--quiet"])
    err = capsys.readouterr().err
    assert code == 2 and needle in err and err.count("\n") == 1, err
    assert not out.exists()


@pytest.mark.slow
def test_ctrl_c_stops_cleanly_and_the_same_command_resumes_with_nothing_lost(tmp_path):
    """SIGINT mid-run: one line, exit 130, the finished candidates stored; the same command then re-evaluates
    the candidates that were in flight (their gains queued again) and completes the budget."""
    import os
    import signal
    import subprocess
    import sys
    import time

    spec = tuned_spec(tmp_path)
    out = tmp_path / "tu"
    cmd = [sys.executable, "-m", "mrm_codegen", "tune", "--spec", str(spec), "--seeds", "1", "--duration", DURATION,
           "--out", str(out), "--quiet", "--budget"]
    # a session of its own: its Dask workers are in its process group, not pytest's, and the clean-up below
    # kills that group only
    run = subprocess.Popen([*cmd, "50"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                           start_new_session=True)
    try:
        deadline = time.monotonic() + 300
        done = 0
        while done < 1 and run.poll() is None and time.monotonic() < deadline:
            time.sleep(0.5)
            if (out / "study.db").exists():
                with sqlite3.connect(out / "study.db", timeout=1) as c:
                    try:  # the file exists a moment before Optuna has created its tables
                        done = c.execute("select count(*) from trials where state = 'COMPLETE'").fetchone()[0]
                    except sqlite3.OperationalError:
                        continue
        run.send_signal(signal.SIGINT)  # the command only (send_signal skips a process already waited for)
        _, err = run.communicate(timeout=120)
    finally:
        if run.poll() is None:  # not waited for: the group is still the command's
            os.killpg(run.pid, signal.SIGKILL)
            run.wait()
    assert run.returncode == 130 and err.strip().splitlines()[-1] == "mrm-codegen: interrupted", err
    with sqlite3.connect(out / "study.db") as c:
        before = dict(c.execute("select state, count(*) from trials group by state").fetchall())
    assert before.get("COMPLETE", 0) >= 1 and before.get("RUNNING", 0) >= 1, before  # stopped mid-run
    budget = before["COMPLETE"] + 1
    r = subprocess.run([*cmd, str(budget)], capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    with sqlite3.connect(out / "study.db") as c:
        after = dict(c.execute("select state, count(*) from trials group by state").fetchall())
    assert after.get("COMPLETE") == budget and after.get("RUNNING", 0) == 0
    assert after.get("FAIL", 0) == before["RUNNING"]  # the interrupted ones, re-evaluated as queued trials
