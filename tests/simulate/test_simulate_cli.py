"""``mrm-codegen simulate`` end to end: outputs (metrics.json with the exact keys, Table 2 in Markdown,
figures), atomic replacement, one-line errors with exit code 2 on bad input, exit code 1 with one stderr line
per method that lost tracking, and the statistics over seeds (``--seeds``)."""

from __future__ import annotations

import contextlib
import hashlib
import io
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from closed_loop_cases import perturbations, shipped_run
from scipy.stats import sem as scipy_sem
from scipy.stats import t as scipy_t
from tests_paths import SPECS

from mrm_codegen.cli import main
from mrm_codegen.simulate import statistics as st
from mrm_codegen.simulate.metrics import joint_metrics, measured_metrics
from mrm_codegen.spec import load_spec

pytestmark = [pytest.mark.cli]

SPEC_AMPLITUDE = load_spec(SPECS / "reference.toml").reference.amplitude

KEYS = {"mean_abs_e", "mean_abs_edot", "mean_abs_u_mNm", "steady_max_abs_e", "steady_max_abs_edot",
        "collision_recovery_s", "torque_estimate_rms_Nm"}
PNG = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def sim_out(tmp_path_factory):
    out = tmp_path_factory.mktemp("sim") / "out"
    out.mkdir()
    (out / "stale.txt").write_text("from an earlier run")  # a file an earlier run wrote and listed
    digest = hashlib.sha256(b"from an earlier run").hexdigest()
    (out / "metrics.json").write_text(json.dumps({"settings": {"mrm_codegen_version": "0.0.0"},
                                                  "files": {"stale.txt": digest}}))
    # 6 s: the spec's first pulse is at 2 s, the steady window starts at 5 s; 3 collision seeds (1, 2, 3)
    err = io.StringIO()
    with contextlib.redirect_stderr(err):
        rc = main(["simulate", "--out", str(out), "--method", "all", "--duration", "6", "--quiet", "--seeds", "3"])
    SIM_RUN.update(rc=rc, stderr=err.getvalue())
    return out


#: the exit code and stderr of the ``sim_out`` run
SIM_RUN: dict = {}


@pytest.mark.slow  # the sim_out fixture: simulate with every method (about a minute)
def test_lost_tracking_is_exit_1_with_one_line_per_method(sim_out):
    """The u2 ablation loses tracking on the shipped spec (docs/simulation.md): exit 1, one stderr line for it
    naming the seeds, the joint, its max |e| and the reference's amplitude (the spec's |A_i|, not half the range
    the 6-s run covers)."""
    doc = json.loads((sim_out / "metrics.json").read_text())
    per_seed = doc["statistics"]["per_seed"]

    def lost_seeds(m: str) -> list[int]:
        status = per_seed[m]["status"]
        return [k for k in range(3) if any(status[j][k] == "tracking lost" for j in status)]

    assert [m for m in doc["methods"] if lost_seeds(m)] == ["proposed_u2_off"]  # measured: joint 2, seeds 1, 3
    lines = SIM_RUN["stderr"].splitlines()
    assert SIM_RUN["rc"] == 1 and len(lines) == 1
    ks = lost_seeds("proposed_u2_off")
    assert lines[0].startswith(f"mrm-codegen: simulate: proposed_u2_off lost tracking on {len(ks)}") or len(ks) == 3
    rec, amp = per_seed["proposed_u2_off"], np.abs(SPEC_AMPLITUDE)
    for j in (1, 2):
        if rec["status"][f"joint{j}"][ks[0]] == "tracking lost":
            max_e = rec["max_abs_e"][f"joint{j}"][ks[0]]
            assert f"joint {j}: max |e| {max_e:.3g} rad > reference amplitude {amp[j - 1]:.3g} rad" in lines[0]
    assert f"(seed {ks[0] + 1}: joint " in lines[0]
    for m, c in doc["checks"].items():
        assert c["reference_amplitude"] == pytest.approx(list(amp), rel=1e-15), m


def test_a_proposed_run_that_loses_tracking_exits_1(tmp_path):
    """A reference of 1e-4 degrees on joint 1 (1.7e-6 rad, below one link-encoder count): the proposed method's
    start-up error exceeds it, so the run asked for lost tracking — outputs written, stdout and one stderr line
    say so, exit 1 (before issue 21: exit 0)."""
    spec = tmp_path / "tiny.toml"
    text = (SPECS / "reference.toml").read_text()
    assert text.count('amplitude = ["-30 deg", "45 deg"]') == 1
    spec.write_text(text.replace('amplitude = ["-30 deg", "45 deg"]', 'amplitude = ["-0.0001 deg", "45 deg"]'))
    r = _cli("--spec", str(spec), "--out", str(tmp_path / "o"), "--method", "proposed", "--duration", "0.5")
    c = json.loads((tmp_path / "o" / "metrics.json").read_text())["checks"]["proposed"]
    assert c["tracking_lost"] == [True, False] and c["reference_amplitude"][0] == pytest.approx(1e-4 * np.pi / 180)
    assert r.returncode == 1 and "tracking lost: proposed" in r.stdout
    assert r.stderr.splitlines() == [f"mrm-codegen: simulate: proposed lost tracking (joint 1: max |e| "
                                     f"{c['max_abs_e'][0]:.3g} rad > reference amplitude "
                                     f"{c['reference_amplitude'][0]:.3g} rad)"]
    assert "**tracking lost**" in (tmp_path / "o" / "table2.md").read_text()


@pytest.mark.slow  # the sim_out fixture: simulate with every method (about a minute)
def test_statistics_over_seeds_end_to_end(sim_out):
    doc = json.loads((sim_out / "metrics.json").read_text())
    stats = doc["statistics"]
    assert stats["seeds"] == [1, 2, 3] and stats["tuning_seed"] == 1 and stats["figures_seed"] == 1
    for m, per in doc["methods"].items():  # the first seed is the run of the tables above
        for j, vals in per.items():
            for key in ("mean_abs_e", "mean_abs_edot", "mean_abs_u_mNm"):
                assert stats["per_seed"][m]["truth"][j][key][0] == vals[key]
            assert stats["per_seed"][m]["sensors"][j]["mean_abs_edot"][0] == doc["measured"][m][j]["mean_abs_edot"]
    x = np.array(stats["per_seed"]["proposed"]["truth"]["joint1"]["mean_abs_e"])
    s = stats["summary"]["proposed"]["joint1"]["truth"]["mean_abs_e"]
    lo, hi = scipy_t.interval(0.95, 2, loc=x.mean(), scale=scipy_sem(x))
    assert s["n"] == 3 and (s["lo"], s["hi"]) == pytest.approx((lo, hi), rel=1e-12)
    comp = {(c["method"], c["versus"], c["joint"], c["source"], c["key"]): c for c in stats["comparisons"]}
    assert {k[:2] for k in comp} == {("proposed", "baseline"), ("proposed", "super_twisting"),
                                     ("proposed_u3_off", "proposed"), ("proposed_u2_off", "proposed"),
                                     ("proposed_tauF_off", "proposed"), ("b3_no_game", "proposed"),
                                     ("b3_no_game_u3_off", "proposed")}
    c = comp[("proposed", "baseline", "joint2", "truth", "mean_abs_e")]
    b = np.array(stats["per_seed"]["baseline"]["truth"]["joint2"]["mean_abs_e"])
    p = np.array(stats["per_seed"]["proposed"]["truth"]["joint2"]["mean_abs_e"])
    assert c["per_seed"] == pytest.approx(list((p - b) / b), rel=1e-12)
    # with 3 pairs the smallest exact two-sided signed-rank p is 2/2^3: nothing can be significant at 0.05
    assert all(x["wilcoxon_p"] >= 0.25 and not x["significant"] for x in stats["comparisons"] if x["n"] == 3)
    assert st.ALPHA == 0.05
    text = (sim_out / "table2.md").read_text()
    assert "## Over 3 collision seeds" in text and "no significant difference (p = " in text
    assert "## Runs not averaged" in text and "## What the disagreements are made of" in text
    assert set(doc["decomposition"]["methods"]) == set(doc["methods"])


@pytest.mark.slow  # the sim_out fixture: simulate with every method (about a minute)
def test_another_seed_is_the_run_of_that_seed(sim_out):
    """Seed 3 of the proposed method and seed 2 of the baseline (with the k_r tuned on seed 1) are the runs the
    Python API gives for those seeds: bit for bit."""
    doc = json.loads((sim_out / "metrics.json").read_text())
    per_seed = doc["statistics"]["per_seed"]
    k_r = tuple(doc["settings"]["baseline"]["k_r_Nm"])
    for m, seed, log in (("proposed", 3, shipped_run(seed=3)),
                         ("baseline", 2, shipped_run("baseline", seed=2, baseline_gains=k_r))):
        truth, meas = joint_metrics(log)[0], measured_metrics(log)
        for j in ("joint1", "joint2"):
            for key, v in truth[j].items():
                if key in per_seed[m]["truth"][j]:
                    assert per_seed[m]["truth"][j][key][seed - 1] == v, (m, j, key)
            assert per_seed[m]["sensors"][j]["mean_abs_e"][seed - 1] == meas[j]["mean_abs_e"]


@pytest.mark.slow  # the sim_out fixture: simulate with every method (about a minute)
def test_metrics_json_keys_and_settings(sim_out):
    doc = json.loads((sim_out / "metrics.json").read_text())
    assert set(doc["methods"]) == {"proposed", "baseline", "proposed_u3_off", "proposed_u2_off",
                                   "proposed_tauF_off", "b3_no_game", "b3_no_game_u3_off", "super_twisting"}
    for m in doc["methods"].values():
        assert set(m) == {"joint1", "joint2"}
        for j in m.values():
            assert set(j) == KEYS
    s = doc["settings"]
    assert len(s["spec_sha256"]) == 64 and s["duration_s"] == 6.0 and s["controller_rate_hz"] == 4000.0
    # the shipped default by a fixed name, not by where the package is installed
    assert s["spec"] == "specs/reference.toml (shipped default)"
    assert abs(s["plant_dt_s"] - 5e-5) < 1e-15 and s["seed"] == 1 and s["n_collisions"] >= 1
    assert s["baseline"]["phi_b_rad_s"] > 0 and len(s["baseline"]["k_r_Nm"]) == 2
    assert s["math"] == "deterministic kernels"  # docs/simulation.md, "Deterministic math"
    assert doc["methods"]["proposed_tauF_off"]["joint1"]["torque_estimate_rms_Nm"] is None
    # the same errors as the sensors saw them, beside the plant's truth
    assert set(doc["measured"]) == set(doc["methods"])
    for m in doc["measured"].values():
        assert set(m) == {"joint1", "joint2"}
        assert all(set(j) == {"mean_abs_e", "mean_abs_edot", "steady_max_abs_e", "steady_max_abs_edot"}
                   for j in m.values())
    assert "velocity estimate" in s["measured"]


@pytest.mark.slow  # the sim_out fixture: simulate with every method (about a minute)
def test_table2_has_paper_numbers_beside_ours(sim_out):
    text = (sim_out / "table2.md").read_text()
    for paper in ("0.00132", "0.00074", "95.65", "85.27", "-43.9 %", "-51.2 %", "-10.9 %"):
        assert paper in text
    assert "Relative change, proposed vs baseline" in text and "proposed_u2_off" in text


@pytest.mark.slow  # the sim_out fixture: simulate with every method (about a minute)
def test_b3_and_b4_runs_and_the_b4_tuning_are_recorded(sim_out):
    """docs/baseline.md B3, B4: the component-matched runs and the strong baseline are in both files; B4's
    tuning (budget, every run, the choice) is in the settings and in table2.md, within its budget."""
    doc = json.loads((sim_out / "metrics.json").read_text())
    b4 = doc["settings"]["super_twisting"]
    assert len(b4["runs"]) + 2 == b4["tuning_runs"] and len(b4["k1"]) == len(b4["k2"]) == 2
    assert b4["target_u_total_variation_Nm_per_s"] == doc["checks"]["proposed"]["u_total_variation_Nm_per_s"]
    achieved = doc["checks"]["super_twisting"]["u_total_variation_Nm_per_s"]
    assert b4["achieved_u_total_variation_Nm_per_s"] == achieved
    assert all(a <= 1.1 * t for a, t in zip(achieved, b4["target_u_total_variation_Nm_per_s"], strict=True))
    text = (sim_out / "table2.md").read_text()
    assert "## Relative change, proposed vs the strong existing method (B4 super-twisting)" in text
    assert "| existing method, strong (B4 super-twisting) | 1 |" in text and "| b3_no_game_u3_off | 2 |" in text
    assert "## Tuning of the baselines" in text and f"k1 = {b4['k1'][0]:.4g}" in text


@pytest.mark.slow  # the sim_out fixture: simulate with every method (about a minute)
def test_figures_written_and_stale_files_gone(sim_out):
    names = sorted(p.name for p in sim_out.glob("*.png"))
    assert len(names) == 11 and names[0].startswith("fig05") and names[-1].startswith("fig15")
    for n in names:
        assert (sim_out / n).read_bytes()[:8] == PNG
    assert not (sim_out / "stale.txt").exists()  # the folder was replaced as a whole
    assert not list(sim_out.parent.glob(".out.*"))  # no temporary folders left behind


def _cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "mrm_codegen", "simulate", *args], capture_output=True, text=True)


@pytest.mark.parametrize("args,needle", [
    (("--method", "best"), "--method"),
    (("--duration", "-1"), "duration"),
    (("--duration", "nan"), "duration"),
    (("--precision", "half"), "--precision"),
    (("--seeds", "0"), "--seeds"),
    (("--seeds", "-1"), "--seeds"),
    (("--seeds", "2.5"), "--seeds"),
    (("--seeds", "many"), "--seeds"),
    (("--spec", str(SPECS / "does-not-exist.toml")), "does-not-exist"),
])
def test_bad_input_is_one_line_exit_2(tmp_path, args, needle):
    r = _cli("--out", str(tmp_path / "o"), "--quiet", *args)
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0] and "Traceback" not in r.stderr
    assert not (tmp_path / "o").exists()


def test_malformed_spec_is_exit_2(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text((SPECS / "reference.toml").read_text().replace('dt = "50 us"', 'dt = "70 us"'))
    r = _cli("--spec", str(bad), "--out", str(tmp_path / "o"), "--quiet", "--duration", "0.1")
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1 and "plant.dt" in r.stderr


def test_unwritable_output_is_exit_2(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    r = _cli("--out", str(blocker / "sub"), "--quiet", "--duration", "0.1", "--method", "proposed")
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1


def test_failed_run_leaves_previous_output(tmp_path):
    out = tmp_path / "keep"
    out.mkdir()
    (out / "metrics.json").write_text("{}")
    r = _cli("--out", str(out), "--quiet", "--duration", "-5")
    assert r.returncode == 2 and (out / "metrics.json").read_text() == "{}"


def test_no_progress_bar_into_a_pipe(tmp_path):
    """stderr is a pipe here: no bar even without --quiet (tests/cli/test_progress.py covers the terminal)."""
    r = _cli("--out", str(tmp_path / "p"), "--duration", "0.5", "--method", "proposed")
    assert r.returncode == 0 and r.stderr == "" and "simulate: proposed" in r.stdout
    assert Path(tmp_path / "p" / "metrics.json").exists()


def test_refuses_to_replace_a_foreign_folder(tmp_path, capsys):
    """--out of a non-empty folder that is not simulation output: one line, exit 2, folder untouched."""
    out = tmp_path / "mine"
    out.mkdir()
    (out / "thesis.tex").write_text("precious")
    assert main(["simulate", "--out", str(out), "--method", "proposed", "--duration", "0.01", "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "is not mrm-codegen simulation output" in err[0]
    assert sorted(p.name for p in out.iterdir()) == ["thesis.tex"] and (out / "thesis.tex").read_text() == "precious"


@pytest.mark.slow  # the sim_out fixture: simulate with every method (about a minute)
def test_single_precision_runs_the_float32_library(tmp_path, sim_out):
    """``--precision single``: the proposed method runs the float32 library, recorded in metrics.json and
    table2.md; the default (double) run records nothing new, so its files are as before the option."""
    out = tmp_path / "f32"
    assert main(["simulate", "--out", str(out), "--method", "proposed", "--duration", "6", "--quiet",
                 "--precision", "single"]) == 0
    doc = json.loads((out / "metrics.json").read_text())
    assert doc["settings"]["controller_precision"]["proposed"].startswith("single")
    assert "float32" in (out / "table2.md").read_text()
    assert "controller_precision" not in json.loads((sim_out / "metrics.json").read_text())["settings"]
    assert "float32" not in (sim_out / "table2.md").read_text()
    # one seed (the default): no statistics section, only the spec's seed
    assert "statistics" not in doc and "collision seeds" not in (out / "table2.md").read_text()
    # a different controller, the same plant and experiment: close, not equal (the loop is chaotic at the
    # count level, docs/simulation.md), and within the paper's steady bound like double
    double = json.loads((sim_out / "metrics.json").read_text())["methods"]["proposed"]
    for j, m in doc["methods"]["proposed"].items():
        assert m["steady_max_abs_e"] < 2e-3
        assert m["mean_abs_u_mNm"] == pytest.approx(double[j]["mean_abs_u_mNm"], rel=0.05)


@pytest.mark.parametrize("edit", perturbations(4)[1:], ids=str)
def test_the_cli_bounds_hold_over_perturbations(edit):
    """The 6-s experiment of the tests above (the same scenarios: the API builds them as the CLI does) with the
    parameters a few ulp off (tests/closed_loop_cases.py), so that what the CLI runs assert is not one lucky
    draw of the chaotic loop: no method diverges (the CLI's exit 0; the baseline at the 80-s tuned k_r of
    docs/simulation.md, its tuning over perturbations is in test_closed_loop_baseline.py), float32 and double
    within the steady bound, mean |u| within 5 %. Measured over 9 cases: steady max |e| at most 2.8e-5 rad
    (1.4 % of 2e-3), float32 vs double mean |u| within 0.4 %, u2 off max |e| 6.6 rad (lost, finite)."""
    metrics = {p: joint_metrics(shipped_run(precision=p, edit=edit))[0] for p in ("double", "single")}
    for j, m in metrics["single"].items():
        for p in ("double", "single"):
            assert metrics[p][j]["steady_max_abs_e"] < 2e-3
        assert m["mean_abs_u_mNm"] == pytest.approx(metrics["double"][j]["mean_abs_u_mNm"], rel=0.05)
    for abl in ("u3", "u2", "tauF"):  # finite (not diverged) for the 6 s; u2 off loses tracking, does not diverge
        assert np.isfinite(shipped_run(edit=edit, ablations=(abl,)).q).all()
    assert np.isfinite(shipped_run("baseline", edit=edit, baseline_gains=(0.373, 0.604)).q).all()
