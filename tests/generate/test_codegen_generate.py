"""``mrm-codegen generate``: committed output not stale, byte-reproducible, atomic, and bad input rejected
with one line and exit 2, leaving nothing behind."""

from __future__ import annotations

import hashlib
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from tests_paths import ROOT

from mrm_codegen import generate, validation
from mrm_codegen.cli import main
from mrm_codegen.errors import UserError
from mrm_codegen.options import Options
from mrm_codegen.spec import shipped_spec_path, spec_sha256

pytestmark = [pytest.mark.compile, pytest.mark.cli]

GEN = ROOT / "generated"


def _tree(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


@pytest.fixture(scope="module")
def fresh(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("fresh") / "generated"
    assert main(["generate", "--out", str(out)]) == 0
    return out


def test_committed_output_is_not_stale(fresh):
    """Regenerating the default spec gives exactly the committed bytes (run `mrm-codegen generate`)."""
    committed, new = _tree(GEN), _tree(fresh)
    assert sorted(committed) == sorted(new)
    stale = [name for name in new if committed[name] != new[name]]
    assert not stale, f"generated/ is stale: {stale}; run `mrm-codegen generate` and commit"


def test_reproducible_across_processes_and_hash_seeds(tmp_path, fresh):
    outs = []
    for seed in ("0", "4242"):
        out = tmp_path / f"g{seed}"
        env = {**os.environ, "PYTHONHASHSEED": seed}
        res = subprocess.run([sys.executable, "-m", "mrm_codegen", "generate", "--out", str(out)], env=env,
                             capture_output=True, text=True, cwd=tmp_path)
        assert res.returncode == 0, res.stderr
        outs.append(_tree(out))
    assert outs[0] == outs[1] == _tree(fresh)


def test_manifest_describes_every_file_and_function(fresh):
    m = json.loads((fresh / "manifest.json").read_text())
    files = _tree(fresh)
    assert set(m["files"]) == set(files) - {"manifest.json"}
    for name, digest in m["files"].items():
        assert hashlib.sha256(files[name]).hexdigest() == digest
    assert m["spec"] == {"name": "reference", "file": "reference.toml", "shipped_default": True,
                         "sha256": spec_sha256(shipped_spec_path())}
    assert m["generator"]["name"] == "mrm-codegen"
    names = [f["name"] for f in m["functions"]]
    assert names[:2] == ["init", "step"] and {"torque_estimate", "u1", "u2", "u3", "p_hat", "grad_sigma_c",
                                              "w_iv_update", "w_c_update", "w_a_update", "w_p_update"} <= set(names)
    header = files["c/mrm_aci.h"].decode()
    np_text = files["numpy/mrm_aci.py"].decode()
    for f in m["functions"]:
        assert f["equations"] and all(e.startswith("(") or e == "I2" for e in f["equations"])
        assert f"int {f['c_symbol']['double']}(const double** arg" in header
        assert f"def {f['numpy_name']}(" in np_text
        for port in f["inputs"] + f["outputs"]:
            assert port["size"] == len(port["signals"]) > 0
            for s in port["signals"]:
                assert s["name"].isidentifier() and s["unit"] and s["meaning"]
        for port in f["outputs"]:
            for s in port["signals"]:
                b = s["error_budget"]
                kind = "bound" if "single_bound" in b else "sampled"  # a bound over the contract, or not
                assert set(b) == {f"double_{kind}", f"single_{kind}", "single_measured"}
                assert 0 <= b[f"double_{kind}"] <= b[f"single_{kind}"]
                # measured against the float64 NumPy, itself within the double budget, at points the
                # budget covers (the samples; for a bound also the contract's worst points)
                assert b["single_measured"] <= b[f"single_{kind}"] + b[f"double_{kind}"]
    assert not any(str(ROOT) in files[n].decode("utf-8", "replace") for n in files)  # no absolute paths


def test_precision_variants(tmp_path):
    for prec, present, absent in (("double", "c/mrm_aci.c", "c/mrm_aci_f32.c"),
                                  ("single", "c/mrm_aci_f32.c", "c/mrm_aci.c")):
        out = tmp_path / prec
        assert main(["generate", "--out", str(out), "--precision", prec]) == 0
        assert (out / present).exists() and not (out / absent).exists()
        m = json.loads((out / "manifest.json").read_text())
        assert m["precisions"] == [prec]


def test_other_joint_counts_generate_and_compile(tmp_path):
    spec = tmp_path / "three.toml"
    spec.write_text(validation.spec_with_joints(3))
    out = tmp_path / "g3"
    assert main(["generate", "--spec", str(spec), "--out", str(out), "--precision", "double"]) == 0
    res = subprocess.run(["gcc", "-std=c99", "-Wall", "-Wextra", "-Wpedantic", "-Werror", "-O1", "-c",
                          str(out / "c" / "mrm_aci.c"), "-o", str(tmp_path / "g3.o")], capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    assert "#define MRM_N_JOINTS 3" in (out / "c" / "mrm_aci.h").read_text()
    m = json.loads((out / "manifest.json").read_text())
    assert m["spec"]["file"] == "three.toml" and m["spec"]["shipped_default"] is False


# ---------------------------------------------------------------------------------------------
# bad input


def _run_cli(args: list[str], cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "mrm_codegen", *args], capture_output=True, text=True, cwd=cwd)


def _one_line_error(res: subprocess.CompletedProcess) -> None:
    assert res.returncode == 2
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("mrm-codegen: error:"), res.stderr
    assert "Traceback" not in res.stderr


def test_malformed_spec_exits_2_and_writes_nothing(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text((ROOT / "specs" / "reference.toml").read_text().replace("alpha_e = 0.5", "alpha_e = -0.5"))
    res = _run_cli(["generate", "--spec", str(bad), "--out", str(tmp_path / "out")], tmp_path)
    _one_line_error(res)
    assert "alpha_e" in res.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.toml"]


def test_missing_spec_exits_2(tmp_path):
    res = _run_cli(["generate", "--spec", str(tmp_path / "nope.toml"), "--out", str(tmp_path / "out")], tmp_path)
    _one_line_error(res)
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("case", ["parent_is_file", "out_is_file", "foreign_folder", "empty", "cwd"])
def test_unwritable_or_unsafe_out_exits_2_and_leaves_nothing(tmp_path, case):
    (tmp_path / "a_file").write_text("x")
    foreign = tmp_path / "mine"
    foreign.mkdir()
    (foreign / "notes.txt").write_text("keep me")
    out = {"parent_is_file": str(tmp_path / "a_file" / "gen"), "out_is_file": str(tmp_path / "a_file"),
           "foreign_folder": str(foreign), "empty": "", "cwd": "."}[case]
    before = _tree(tmp_path)
    res = _run_cli(["generate", "--out", out, "--precision", "double"], tmp_path)
    _one_line_error(res)
    assert "--out" in res.stderr
    assert _tree(tmp_path) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a_file", "mine"]


def test_failure_while_writing_keeps_previous_output(tmp_path, monkeypatch, fail_on_call):
    out = tmp_path / "gen"
    assert main(["generate", "--out", str(out), "--precision", "double"]) == 0
    before = _tree(out)
    fail_on_call(Path, "write_bytes", 3, OSError(28, "No space left on device"))
    with pytest.raises(UserError, match="No space left"):
        generate.run_generate(None, str(out), Options.parse("double", both=True))
    monkeypatch.undo()
    assert _tree(out) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["gen"]  # no temporary folders left


def test_interrupt_while_writing_keeps_previous_output(tmp_path, monkeypatch, fail_on_call):
    out = tmp_path / "gen"
    assert main(["generate", "--out", str(out), "--precision", "double"]) == 0
    before = _tree(out)
    fail_on_call(os, "replace", 2, KeyboardInterrupt())  # the second rename (new output into place)
    with pytest.raises(KeyboardInterrupt):
        generate.run_generate(None, str(out), Options.parse("double", both=True))
    monkeypatch.undo()
    assert _tree(out) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["gen"]


def test_regenerating_replaces_previous_output(tmp_path):
    """The earlier output is the tool's own: it is replaced as a whole (its float32 files go). A file the
    tool did not write is refused instead (tests/cli/test_output_folders.py)."""
    out = tmp_path / "gen"
    assert main(["generate", "--out", str(out), "--precision", "both"]) == 0
    assert main(["generate", "--out", str(out), "--precision", "double"]) == 0
    assert not (out / "c" / "mrm_aci_f32.c").exists() and (out / "c" / "mrm_aci.c").exists()
