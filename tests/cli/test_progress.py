"""Progress bars of the long stages: shown on a terminal, silent with ``--quiet`` and when stderr is not a
terminal (a log file, a pipe, pytest's capture)."""

from __future__ import annotations

import sys

import pytest

from mrm_codegen import progress
from mrm_codegen.cli import main
from mrm_codegen.simulate.baseline_tuning import tune_baseline
from mrm_codegen.spec import load_spec, shipped_spec_path
from mrm_codegen.verify import groups, runner

pytestmark = [pytest.mark.cli]


@pytest.fixture
def terminal(monkeypatch):
    """Make the captured stderr claim to be a terminal. Call it in the test body: capsys installs its
    stream for the call phase, after the fixtures' setup."""
    return lambda: monkeypatch.setattr(sys.stderr, "isatty", lambda: True)


def _bar_shown(err: str, desc: str) -> bool:
    return desc in err and "\r" in err  # tqdm redraws in place


def test_stage_is_silent_unless_stderr_is_a_terminal(capsys):
    with progress.stage("stage-x", 10, quiet=False) as bar:
        bar.update(10)
    assert capsys.readouterr().err == ""


def test_stage_shows_on_a_terminal_and_quiet_silences_it(capsys, terminal):
    terminal()
    with progress.stage("stage-x", 10, quiet=False) as bar:
        bar.update(10)
    assert _bar_shown(capsys.readouterr().err, "stage-x")
    with progress.stage("stage-y", 10, quiet=True) as bar:
        bar.update(10)
    assert capsys.readouterr().err == ""


def test_simulate_prints_nothing_to_a_non_terminal(tmp_path, capsys):
    """Without --quiet, but stderr is not a terminal: no bar (the summary line goes to stdout)."""
    assert main(["simulate", "--out", str(tmp_path / "o"), "--method", "proposed", "--duration", "0.3"]) == 0
    cap = capsys.readouterr()
    assert cap.err == "" and "simulate: proposed" in cap.out


def test_simulate_shows_runs_tuning_and_figures_on_a_terminal(tmp_path, capsys, terminal):
    terminal()
    assert main(["simulate", "--out", str(tmp_path / "o"), "--method", "baseline", "--duration", "0.3"]) == 0
    err = capsys.readouterr().err
    for desc in ("baseline tuning", "simulate", "figures"):
        assert _bar_shown(err, desc), desc
    assert main(["simulate", "--out", str(tmp_path / "o"), "--method", "proposed", "--duration", "0.3",
                 "--quiet"]) == 0
    cap = capsys.readouterr()
    assert cap.err == "" and cap.out == ""


def test_baseline_tuning_bar(reference_spec, capsys, terminal):
    terminal()
    tune_baseline(reference_spec, 0.05, None, True)
    assert capsys.readouterr().err == ""
    tune_baseline(reference_spec, 0.05, None, False)
    assert _bar_shown(capsys.readouterr().err, "baseline tuning")


def test_verify_stages_show_on_a_terminal(capsys, terminal):
    terminal()
    spec = load_spec(None)
    runner.verify_spec(spec, shipped_spec_path(), checks=("theorem1",), rel_tol=1e-3, quiet=False)
    assert _bar_shown(capsys.readouterr().err, "verify: branch and bound")
    groups.simulated_run(spec, 0.05, quiet=False)
    assert _bar_shown(capsys.readouterr().err, "verify: simulation")
    groups.simulated_run(spec, 0.05, quiet=True)
    assert capsys.readouterr().err == ""
