"""Every command accepts a URDF arm (issue 12, item 4) and says which arm it ran: `simulate` and `verify` of a
URDF spec exit as for a planar one and record the URDF (the path as given and the sha256 of the bytes read) in
their reports, as `generate` does in its manifest (tests/spec/test_spec_urdf.py)."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import pytest
from test_spec_validation import run
from test_urdf_errors import arm, urdf_spec


@pytest.fixture
def urdf_spec_file(tmp_path: Path) -> Path:
    (tmp_path / "arm.urdf").write_text(arm(), encoding="utf-8")
    (tmp_path / "spec.toml").write_text(urdf_spec(), encoding="utf-8")
    return tmp_path / "spec.toml"


def _record(spec_file: Path) -> dict[str, str]:
    return {"file": "arm.urdf", "sha256": hashlib.sha256((spec_file.parent / "arm.urdf").read_bytes()).hexdigest()}


def test_simulate_runs_a_urdf_arm_and_records_it(urdf_spec_file: Path, tmp_path: Path,
                                                  capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "sim"
    rc, _, err = run(["simulate", "--spec", str(urdf_spec_file), "--method", "proposed", "--duration", "0.5",
                      "--out", str(out), "--quiet"], capsys)
    assert rc == 0, err
    metrics = json.loads((out / "metrics.json").read_text(encoding="utf-8"))
    assert metrics["settings"]["urdf"] == _record(urdf_spec_file)


def test_verify_runs_a_urdf_arm_and_records_it(urdf_spec_file: Path, tmp_path: Path,
                                                capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "verify"
    rc, _, err = run(["verify", "--spec", str(urdf_spec_file), "--out", str(out), "--quiet"], capsys)
    assert rc in (0, 1), err  # 1: a required condition not proved (as for the shipped specs), not an error
    report = json.loads((out / "report.json").read_text(encoding="utf-8"))
    assert report["spec"]["urdf"] == _record(urdf_spec_file)
