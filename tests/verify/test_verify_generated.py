"""``verify --generated DIR`` (issue 22): the report speaks for the output of ``generate --out DIR``, not
only for ``./generated``; a folder that is not a generate output is a one-line error naming the option,
and a covered folder must hold every file its manifest lists, unchanged."""

from __future__ import annotations

import hashlib
import json
import shutil
from pathlib import Path

import pytest
from tests_paths import SPECS

from mrm_codegen import cli
from mrm_codegen.verify import run_verify

pytestmark = pytest.mark.cli  # it runs `generate` and `verify` through their entry points

#: the exact conditions only: the coverage header does not depend on which conditions ran
FAST = ("constants",)


@pytest.fixture(scope="module")
def generated(tmp_path_factory) -> Path:
    """``generate --out <tmp>/gen --precision double`` from the shipped spec."""
    out = tmp_path_factory.mktemp("generate") / "gen"
    assert cli.main(["generate", "--out", str(out), "--precision", "double"]) == 0
    return out


def _header(out: Path) -> dict:
    return json.loads((out / "report.json").read_text())["generated"]


def _report_line(out: Path) -> str:
    return next(line for line in (out / "report.md").read_text().splitlines() if line.startswith("- generated code"))


def test_a_generate_out_folder_is_covered(tmp_path, monkeypatch, generated):
    """From another working folder, where ./generated does not exist: the report names DIR's manifest,
    its sha256 (computed here from the file) and its file list."""
    work = tmp_path / "work"
    work.mkdir()
    monkeypatch.chdir(work)
    gen = work / "gen"
    shutil.copytree(generated, gen)
    assert run_verify(None, "v", checks=FAST, quiet=True, generated="gen") == 0
    h = _header(work / "v")
    manifest = json.loads((gen / "manifest.json").read_text())
    assert h["manifest"] == "gen/manifest.json"
    assert h["manifest_sha256"] == hashlib.sha256((gen / "manifest.json").read_bytes()).hexdigest()
    assert h["files"] == manifest["files"] and len(h["files"]) == len(list(gen.rglob("*"))) - 3  # 2 dirs, manifest
    assert f"{len(manifest['files'])} files, for this spec" in _report_line(work / "v")


def test_without_the_option_a_missing_generated_is_not_covered(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert run_verify(None, "v", checks=FAST, quiet=True) == 0
    assert _header(tmp_path / "v")["files"] is None
    assert _report_line(tmp_path / "v") == "- generated code: not covered (no generated/manifest.json)"


def test_an_edited_file_is_not_covered(tmp_path, monkeypatch, generated):
    """One byte of the C changed after generation: the manifest no longer speaks for the folder."""
    monkeypatch.chdir(tmp_path)
    shutil.copytree(generated, tmp_path / "gen")
    src = tmp_path / "gen" / "c" / "mrm_aci.c"
    src.write_bytes(src.read_bytes() + b"\n")
    assert run_verify(None, "v", checks=FAST, quiet=True, generated="gen") == 0
    assert _header(tmp_path / "v")["files"] is None
    assert _report_line(tmp_path / "v") == "- generated code: not covered (gen/c/mrm_aci.c differs from its manifest)"
    (tmp_path / "gen" / "numpy" / "mrm_aci.py").unlink()
    shutil.rmtree(tmp_path / "v")
    assert run_verify(None, "v", checks=FAST, quiet=True, generated="gen") == 0
    assert "not covered (gen/c/mrm_aci.c differs" in _report_line(tmp_path / "v")  # the first listed, sorted


def test_another_specs_output_is_not_covered(tmp_path, monkeypatch, generated):
    monkeypatch.chdir(tmp_path)
    shutil.copytree(generated, tmp_path / "gen")
    assert run_verify(str(SPECS / "paper.toml"), "v", checks=FAST, quiet=True, generated="gen") in (0, 1)
    line = _report_line(tmp_path / "v")
    assert line.startswith("- generated code: not covered (gen/manifest.json was generated from another spec"), line


def _not_generated(tmp_path: Path) -> dict[str, tuple[Path, str]]:
    """Folders --generated must refuse, and the reason its message gives for each."""
    (tmp_path / "empty").mkdir()
    (tmp_path / "text").mkdir()
    (tmp_path / "text" / "manifest.json").write_text("{not json")
    (tmp_path / "other").mkdir()
    (tmp_path / "other" / "manifest.json").write_text('{"files": {}}')  # a record, but not generate's
    (tmp_path / "file").write_text("")
    return {"missing": (tmp_path / "nope", "no such folder"), "file": (tmp_path / "file", "not a folder"),
            "empty": (tmp_path / "empty", "manifest.json: No such file or directory"),
            "text": (tmp_path / "text", "manifest.json: not JSON"),
            "other": (tmp_path / "other", "not a manifest of `mrm-codegen generate`")}


@pytest.mark.parametrize("case", ["missing", "file", "empty", "text", "other"])
def test_a_folder_that_is_not_a_generate_output_is_refused(tmp_path, capsys, case):
    """One line naming --generated and the folder, exit 2, before any work, no report written."""
    folder, why = _not_generated(tmp_path)[case]
    out = tmp_path / "v"
    assert cli.main(["verify", "--out", str(out), "--generated", str(folder)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    assert err.startswith(f"mrm-codegen: error: --generated = '{folder}': expected a folder written by "
                          "`mrm-codegen generate`"), err
    assert why in err, err
    assert not out.exists()


def test_the_option_reaches_the_report(monkeypatch):
    """The CLI passes --generated through (None without it: the default folder)."""
    import mrm_codegen.verify as verify

    seen = []
    monkeypatch.setattr(verify, "run_verify", lambda *a, **k: seen.append(k.get("generated")) or 0)
    assert cli.main(["verify", "--generated", "somewhere"]) == 0
    assert cli.main(["verify"]) == 0
    assert seen == ["somewhere", None]
