"""A simulation that diverges on a valid spec is a result (issue 9 item 4): one line per diverged run,
exit 1, metrics.json recording when, where and why, never a traceback; verify states the reason.

The diverging specs are valid: joint 2's RISE gain alpha_iv = 1e5 makes forward Euler of (36) unstable
(alpha_iv T = 25 > 2), so the identifier overflows within tens of milliseconds; an elastic (P1) plant whose
joint is 1e8 times stiffer than the reference cannot be integrated by RK4 at plant.dt = 50 us.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from closed_loop_cases import perturbations
from tests_paths import SPECS

from mrm_codegen.cli import main
from mrm_codegen.simulate import run_closed_loop
from mrm_codegen.simulate.cli import RUNS
from mrm_codegen.simulate.divergence import SimulationDiverged
from mrm_codegen.validation import load_valid_spec
from mrm_codegen.verify.runner import verify_spec
from mrm_codegen.verify.verdict import Verdict

pytestmark = [pytest.mark.compile, pytest.mark.cli]

T = 0.25e-3


def _spec(tmp_path: Path, name: str, *edits: tuple[str, str]) -> Path:
    text = (SPECS / "reference.toml").read_text(encoding="utf-8")
    for old, new in edits:
        assert text.count(old) == 1, old
        text = text.replace(old, new)
    path = tmp_path / f"{name}.toml"
    path.write_text(text, encoding="utf-8")
    return path


def identifier_blowup(tmp_path: Path) -> Path:
    return _spec(tmp_path, "identifier_blowup", ("alpha_iv = 800", "alpha_iv = [800, 1e5]"))


def stiff_plant(tmp_path: Path, joint: int) -> Path:
    stiff = ["1.33e4", "1.33e4"]
    stiff[joint - 1] = "1.33e12"
    return _spec(tmp_path, f"stiff{joint}", ('level = "P0"', 'level = "P1"'),
                 ('e_F10 = "1.33e4 Nm/rad"\nc_W = "89 1/mNm"\ne_W10 = "8.3e3 Nm/rad"\ndamping_ratio',
                  f'e_F10 = [{", ".join(stiff)}]\nc_W = "89 1/mNm"\ne_W10 = "8.3e3 Nm/rad"\ndamping_ratio'))


def test_simulate_records_the_divergence_and_exits_1(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    spec = identifier_blowup(tmp_path)
    out = tmp_path / "out"
    rc = main(["simulate", "--spec", str(spec), "--out", str(out), "--duration", "0.05", "--quiet"])
    captured = capsys.readouterr()
    assert rc == 1 and captured.out == ""
    lines = captured.err.splitlines()
    doc = json.loads((out / "metrics.json").read_text())
    assert set(doc["methods"]) == {name for name, _, _ in RUNS}  # every run of --method all is recorded
    d = doc["methods"]["proposed"]["diverged"]
    assert d["joint"] == 2 and "ERR_RESULT" in d["reason"]
    assert 0 < d["t_s"] < 0.05 and abs(d["t_s"] / T - round(d["t_s"] / T)) < 1e-9  # a sample instant
    # one line per diverged run, in the documented form, and no traceback
    diverged = [m for m, r in doc["methods"].items() if "diverged" in r]
    assert len(lines) == len(diverged) and "Traceback" not in captured.err
    assert lines[0] == f"mrm-codegen: simulate: proposed diverged at t = {d['t_s']:.6g} s (joint 2, {d['reason']})"
    # the baseline's k_r tuning runs the proposed method first: recorded, not a crash
    assert "k_r tuning" in doc["methods"]["baseline"]["diverged"]["reason"]
    table = (out / "table2.md").read_text()
    assert "## Diverged runs" in table and f"| proposed | {d['t_s']:.6g} | 2 |" in table


def test_divergence_time_and_joint_agree_with_the_numpy_loop(tmp_path: Path) -> None:
    """Independent check: the generated NumPy controller in the Python loop (no status checks, it runs on
    with inf/NaN) first produces a non-finite output or next state at the sample the compiled loop
    stopped at, and in the joint it blamed."""
    spec = load_valid_spec(identifier_blowup(tmp_path))
    with pytest.raises(SimulationDiverged) as info:
        run_closed_loop(spec, duration=0.05)
    d = info.value.divergence
    with np.errstate(all="ignore"):
        log = run_closed_loop(spec, duration=0.05, controller_impl="numpy")
    out_bad = ~np.isfinite(np.hstack([log.u, log.diag])).all(axis=1)
    state_bad = ~np.isfinite(log.state).all(axis=1)
    k = min(np.flatnonzero(out_bad)[0], np.flatnonzero(state_bad)[0] - 1)  # state logged before the update
    assert d.t_s == pytest.approx(k * T, rel=1e-12)
    row = np.hstack([log.u[k], log.diag[k], log.state[k + 1]])
    names = ([f"j{i + 1}_u" for i in range(2)] + log.diag_names + log.state_names)
    first = names[int(np.flatnonzero(~np.isfinite(row))[0])]
    assert first.startswith(f"j{d.joint}_")


@pytest.mark.parametrize("joint", [1, 2])
def test_plant_divergence_names_the_stiff_joint(tmp_path: Path, joint: int) -> None:
    with pytest.raises(SimulationDiverged) as info:
        run_closed_loop(stiff_plant(tmp_path, joint), duration=0.01)
    d = info.value.divergence
    assert d.joint == joint and d.reason.startswith("plant state not finite") and d.t_s == pytest.approx(T)


def test_verify_states_the_divergence(tmp_path: Path) -> None:
    """The sampled conditions have no run: UNKNOWN, each stating the divergence the simulation reports."""
    spec_file = identifier_blowup(tmp_path)
    spec = load_valid_spec(spec_file)
    with pytest.raises(SimulationDiverged) as info:
        run_closed_loop(spec, duration=0.05)
    d = info.value.divergence
    result = verify_spec(spec, spec_file, checks=("trajectory",))
    assert result.conditions and all(c.verdict is Verdict.UNKNOWN for c in result.conditions)
    for c in result.conditions:
        assert any(d.line() in a for a in c.assumptions), c.assumptions
    assert result.header["simulation"]["diverged"] == d.as_json()


@pytest.mark.parametrize("edit", perturbations(3)[1:], ids=str)
def test_divergences_hold_over_perturbations(tmp_path: Path, edit) -> None:
    """What the tests above assert of a divergence (which joint, within the run, why) is a property of the
    spec, not of one draw: the same with the parameters a few ulp off (tests/closed_loop_cases.py). Measured
    over 7 cases: the identifier blow-up on joint 2 at t = 0.028 s on all, each stiff joint named at t = T."""
    with pytest.raises(SimulationDiverged) as info:
        run_closed_loop(load_valid_spec(identifier_blowup(tmp_path)), duration=0.05, edit_params=edit)
    d = info.value.divergence
    assert d.joint == 2 and "ERR_RESULT" in d.reason and 0 < d.t_s < 0.05
    for joint in (1, 2):
        with pytest.raises(SimulationDiverged) as info:
            run_closed_loop(load_valid_spec(stiff_plant(tmp_path, joint)), duration=0.01, edit_params=edit)
        d = info.value.divergence
        assert d.joint == joint and d.reason.startswith("plant state not finite") and d.t_s == pytest.approx(T)
