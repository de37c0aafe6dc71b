"""The ``verify`` command end to end: exit codes, report contents, atomic output, bad input."""

from __future__ import annotations

import hashlib
import json

import pytest
from verify_cases import write_spec

from mrm_codegen.cli import main
from mrm_codegen.verify import run_verify
from mrm_codegen.verify.verdict import Verdict

pytestmark = [pytest.mark.cli]

FIELDS = {"id", "equations", "statement", "verdict", "method", "margin", "assumptions", "required"}


def _report(folder):
    return json.loads((folder / "report.json").read_text())


@pytest.fixture(scope="module")
def short_reference(tmp_path_factory):
    """The reference spec with a 2 s experiment (the simulated run of the sampled checks is 2 s)."""
    d = tmp_path_factory.mktemp("spec")
    return write_spec(d, reference__duration='"2 s"')


@pytest.fixture(scope="module")
def reference_run(short_reference, tmp_path_factory):
    out = tmp_path_factory.mktemp("run") / "verify"
    code = main(["verify", "--spec", str(short_reference), "--out", str(out)])
    return code, out


def test_command_exits_1_when_a_required_condition_is_not_proved(reference_run):
    code, out = reference_run
    doc = _report(out)
    assert code == 1
    assert doc["summary"]["pass"] is False
    assert "T1b[j1]" in doc["summary"]["required_not_proved"]


def test_report_json_contents(reference_run, short_reference):
    _, out = reference_run
    doc = _report(out)
    assert doc["spec"]["sha256"] == hashlib.sha256(short_reference.read_bytes()).hexdigest()
    assert "generated" in doc and "files" in doc["generated"]
    ids = [c["id"] for c in doc["conditions"]]
    assert len(ids) == len(set(ids))
    for c in doc["conditions"]:
        assert FIELDS <= set(c), c["id"]
        assert c["verdict"] in {v.value for v in Verdict}
        assert c["equations"] and c["statement"] and c["method"]
        assert c["margin"] is None or isinstance(c["margin"], float)
        if c["required"] and c["verdict"] != "PROVED":
            assert c["id"] in doc["summary"]["required_not_proved"]
        if c["verdict"] == "SAMPLED":
            assert not c["required"]
    counts = doc["summary"]["counts"]
    assert sum(counts.values()) == len(ids)
    for prefix in ("T1a[", "T1b[", "rho[", "game[", "C4-printed[", "C4-corrected[", "48-eta1[", "B4-printed[",
                   "B5-printed[", "PE[", "P1[", "P2-axes", "P2-IDC[", "P3-dic[", "P3-die["):
        assert any(i.startswith(prefix) for i in ids), prefix
    # every condition that is not PROVED says what would make it hold, except the undecided sampled ones
    for c in doc["conditions"]:
        if c["verdict"] == "DISPROVED":
            assert c["remedy"], c["id"]


def test_report_md_has_a_row_per_condition_and_the_figures(reference_run):
    _, out = reference_run
    md = (out / "report.md").read_text()
    doc = _report(out)
    for c in doc["conditions"]:
        assert f"| `{c['id']}` |" in md
    assert "## Summary: NOT PASSED" in md and "PASS\n" not in md.split("## Summary")[1][:12]
    for f in ("b4_b5_bounds.png", "pe_level.png", "loop_eigenvalues.png"):
        assert (out / "figures" / f).stat().st_size > 1000
        assert f"figures/{f}" in md


def test_command_exits_0_when_every_required_condition_is_proved(tmp_path):
    spec = write_spec(tmp_path, reference__duration='"1 s"', gains__W_bar="1e-6")
    out = tmp_path / "out"
    assert main(["verify", "--spec", str(spec), "--out", str(out)]) == 0
    doc = _report(out)
    assert doc["summary"]["pass"] is True
    assert all(c["verdict"] == "PROVED" for c in doc["conditions"] if c["required"])
    assert "## Summary: PASS" in (out / "report.md").read_text()


def test_bad_input_exits_2_with_one_line(tmp_path, capsys):
    bad = write_spec(tmp_path, gains__alpha_iv="nan")
    assert main(["verify", "--spec", str(bad), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "gains.alpha_iv" in err
    f = tmp_path / "file"
    f.write_text("x")
    assert main(["verify", "--out", str(f)]) == 2
    foreign = tmp_path / "foreign"
    foreign.mkdir()
    (foreign / "keep.txt").write_text("mine")
    assert main(["verify", "--out", str(foreign)]) == 2
    assert (foreign / "keep.txt").read_text() == "mine"
    assert not (tmp_path / "o").exists()


def test_output_is_replaced_atomically_and_nested_reports_survive(tmp_path):
    out = tmp_path / "verify"
    assert run_verify(None, str(out), checks=("constants",), quiet=True) == 0
    assert run_verify(str(write_spec(tmp_path, base="paper")), str(out / "paper"), checks=("constants",),
                      quiet=True) == 0
    paper = {p: p.read_bytes() for p in (out / "paper").rglob("*") if p.is_file()}
    (out / "report.md").unlink()  # a file of the tool's may go missing; an edited one would be refused
    assert run_verify(None, str(out), checks=("constants",), quiet=True) == 0
    assert (out / "report.md").is_file()
    assert {p: p.read_bytes() for p in (out / "paper").rglob("*") if p.is_file()} == paper
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no temp folders left


#: how reports name the shipped default spec: the same text wherever the package is installed
SHIPPED_DEFAULT = "specs/reference.toml (shipped default)"


def test_report_names_the_spec_file_the_same_on_every_machine(tmp_path, monkeypatch):
    """The shipped default by a fixed name, not by its location (site-packages or a checkout); a user's spec
    relative to the working folder, so a report rewritten from another clone or venv is byte-identical."""
    monkeypatch.chdir(tmp_path)
    assert run_verify(None, "default", checks=("constants",), quiet=True) == 0
    assert _report(tmp_path / "default")["spec"]["file"] == SHIPPED_DEFAULT
    assert f"- spec file `{SHIPPED_DEFAULT}`, sha256" in (tmp_path / "default" / "report.md").read_text()
    (tmp_path / "mine").mkdir()
    mine = write_spec(tmp_path / "mine", base="paper")
    assert run_verify(str(mine), "user", checks=("constants",), quiet=True) == 0  # given as an absolute path
    assert _report(tmp_path / "user")["spec"]["file"] == "mine/case.toml"


def test_committed_reports_record_the_spec_path_independently_of_the_install():
    """`mrm-codegen verify` run from any clone, with the package installed anywhere, rewrites the committed
    reports byte for byte only if they name the spec like this."""
    from tests_paths import ROOT

    for folder, shown in (("verify", SHIPPED_DEFAULT), ("verify/paper", "specs/paper.toml")):
        assert _report(ROOT / folder)["spec"]["file"] == shown, folder
        assert f"- spec file `{shown}`, sha256" in (ROOT / folder / "report.md").read_text(), folder


def test_game_infeasible_spec_exits_1(tmp_path):
    """gamma_p <= sqrt(R)/B with the paper's zero critic init (the loader rejects it for the 'game' init)."""
    spec = write_spec(tmp_path, cost__R="1e7", interpretation__critic_init='"zero"')
    out = tmp_path / "out"
    assert run_verify(str(spec), str(out), checks=("constants",), quiet=True) == 1
    doc = _report(out)
    game = [c for c in doc["conditions"] if c["id"].startswith("game[")]
    assert [c["verdict"] for c in game] == ["DISPROVED", "DISPROVED"]
    assert "gamma_ip >" in game[0]["remedy"]


def test_unknown_check_is_a_user_error(tmp_path):
    from mrm_codegen.errors import UserError

    with pytest.raises(UserError, match="unknown checks"):
        run_verify(None, str(tmp_path / "o"), checks=("nope",))


def test_committed_reports_speak_for_the_committed_specs_and_generated_code():
    """verify/ must be regenerated (`mrm-codegen verify`) when a shipped spec or generated/ changes."""
    from tests_paths import ROOT

    for folder, spec in (("verify", "reference.toml"), ("verify/paper", "paper.toml")):
        doc = _report(ROOT / folder)
        assert doc["spec"]["sha256"] == hashlib.sha256((ROOT / "specs" / spec).read_bytes()).hexdigest(), folder
    manifest = ROOT / "generated" / "manifest.json"
    if manifest.exists():
        gen = _report(ROOT / "verify")["generated"]
        assert gen["manifest_sha256"] == hashlib.sha256(manifest.read_bytes()).hexdigest(), \
            "verify/report.json speaks for an older generated/: run `mrm-codegen verify` and commit verify/"
