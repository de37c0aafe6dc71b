"""``tune``'s output folder goes through mrm_codegen/output.py like every other command's: recorded in
report.json ``files``, refused when it holds what the tool did not write, replaced atomically; its study
(``study.db``, written in place as candidates arrive so that an interrupted run resumes) is the folder's
working file, carried over into each new folder (output.py, "Working files")."""

from __future__ import annotations

import json
import os
import time
import warnings

import optuna
import pytest
from folder_cases import PREFLIGHT_S, _one_line, _tree
from test_tune_front import TABLE, _Confirmed

from mrm_codegen import output
from mrm_codegen.cli import main
from mrm_codegen.tune import front, space
from mrm_codegen.validation import load_valid_spec

pytestmark = [pytest.mark.cli]

RECORD = output.RECORDS["tune"]
#: stands for Optuna's SQLite file: the tool owns the study by name, whatever its bytes
STUDY = b"SQLite format 3\x00 a study"


def _write(out, certified: bool = True) -> dict:
    """tune's writer on a small study (one certified candidate: best.toml is written), as run_tune calls it."""
    spec = load_valid_spec(None)
    doc = space.document(spec)
    params = space.gain_space(TABLE, spec.n, "test")
    dists = {p.key: optuna.distributions.FloatDistribution(p.low, p.high, log=p.log) for p in params}
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    study = optuna.create_study(directions=["minimize", "minimize", "maximize"])
    result = {"verdicts": {"certified": certified, "margin": 0.2, "binding": "T1a[j1]", "not_proved": []},
              "metrics": {"diverged": 0, "mean_abs_e": 4e-5, "steady_max_abs_e": 1e-4, "mean_abs_u_mNm": 80.0},
              "conditions": [{"id": "T1a[j1]", "verdict": "PROVED", "margin": 0.2, "remedy": None, "details": {}}]}
    study.add_trial(optuna.trial.create_trial(params={p.key: 0.4 for p in params}, distributions=dists,
                                              values=[1e-4, 80.0, 0.2], user_attrs={"result": result}))
    settings = {"seeds": 1, "duration_s": 6.0, "space": [[p.key, p.low, p.high] for p in params]}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the figure of a one-point study; test_tune_front checks its warnings
        return front.write_outputs(out, str(out), study, spec, doc, params, settings, "specs/reference.toml",
                                   _Confirmed(), {"duration": 6.0})


@pytest.fixture
def tune_out(tmp_path):
    """A tune folder as a finished run leaves it: the study and the reports written through output.py."""
    out = tmp_path / "tu"
    out.mkdir()
    (out / "study.db").write_bytes(STUDY)  # the search writes it in place before the reports exist
    _write(out)
    return out


def test_the_record_lists_the_reports_and_the_study_is_carried_over(tune_out):
    doc = json.loads((tune_out / "report.json").read_text())
    assert sorted(doc["files"]) == ["best.toml", "pareto.png", "report.md"]  # not the study: it changes in place
    assert (tune_out / "study.db").read_bytes() == STUDY
    assert output.foreign_entry(tune_out, RECORD) is None
    inode = os.stat(tune_out / "study.db").st_ino
    (tune_out / "study.db").write_bytes(STUDY + b" and one more candidate")  # a resumed search
    assert output.foreign_entry(tune_out, RECORD) is None
    _write(tune_out)  # replaced again: the study moved across (the same file), the reports new
    assert (tune_out / "study.db").read_bytes() == STUDY + b" and one more candidate"
    assert os.stat(tune_out / "study.db").st_ino == inode
    assert sorted(p.name for p in tune_out.parent.iterdir()) == ["tu"]  # no temporary folder left


def test_a_folder_holding_only_the_study_is_tunes(tmp_path):
    """A first run interrupted before its report leaves the study alone: the same command may resume it."""
    out = tmp_path / "tu"
    out.mkdir()
    (out / "study.db").write_bytes(STUDY)
    (out / "study.db-journal").write_bytes(b"hot journal")
    assert output.foreign_entry(out, RECORD) is None
    output.check_out(out, str(out), RECORD)


def _foreign(out) -> str:
    (out / "NOTES.txt").write_text("mine")
    return "NOTES.txt was not written by mrm-codegen"


def _edited(out) -> str:
    with open(out / "report.md", "a") as f:
        f.write("\nmy note\n")
    return "report.md was changed since mrm-codegen wrote it"


def _study_link(out) -> str:
    (out / "study.db").unlink()
    (out / "study.db").symlink_to("best.toml")
    return "study.db is a symbolic link"


@pytest.mark.parametrize("case", [_foreign, _edited, _study_link], ids=["foreign", "edited", "study_link"])
def test_a_tune_out_holding_what_tune_did_not_write_is_refused_and_left_in_place(tune_out, capsys, case):
    """One line naming the path, exit 2, before any work (no Dask cluster is started), the folder untouched."""
    needle = case(tune_out)
    before = _tree(tune_out)
    t = time.perf_counter()
    code = main(["tune", "--out", str(tune_out), "--budget", "1", "--seeds", "1", "--quiet"])
    elapsed = time.perf_counter() - t
    line = _one_line(capsys.readouterr().err)
    assert code == 2 and line.startswith(f"mrm-codegen: error: --out {tune_out}: ") and needle in line, line
    assert elapsed < PREFLIGHT_S, f"refused after {elapsed:.2f} s: the check did not come first"
    assert _tree(tune_out) == before


def test_a_study_beside_a_foreign_file_is_not_tunes(tmp_path, capsys):
    out = tmp_path / "tu"
    out.mkdir()
    (out / "study.db").write_bytes(STUDY)
    (out / "NOTES.txt").write_text("mine")
    before = _tree(out)
    assert main(["tune", "--out", str(out), "--quiet"]) == 2
    assert "is not an mrm-codegen tune report (no report.json of it)" in _one_line(capsys.readouterr().err)
    assert _tree(out) == before


@pytest.mark.parametrize("step", [1, 2, 3])
def test_interrupt_at_any_rename_keeps_the_previous_folder_and_its_study(tune_out, monkeypatch, step, fail_on_call):
    """Ctrl-C at each rename of the swap (old away, study across, new in): the previous folder, study
    included, is back and no temporary folder is left."""
    before = _tree(tune_out)
    fail_on_call(os, "replace", step, KeyboardInterrupt())
    with pytest.raises(KeyboardInterrupt):
        _write(tune_out)
    monkeypatch.undo()
    assert _tree(tune_out) == before
    assert sorted(p.name for p in tune_out.parent.iterdir()) == ["tu"]
