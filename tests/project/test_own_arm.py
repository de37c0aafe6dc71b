"""docs/own-arm.md, run as written: its ```sh blocks in order, in an empty folder, each with the exit code its
``# exits N`` comment states, and its ```toml block written to the file its first line names (issue 22: a
new user reaches a tuned, verified, tracking, firmware-built controller with the documented commands only).

The blocks are taken verbatim from the page and run by bash, with this checkout first on PYTHONPATH (so
``mrm-codegen`` and ``python`` run this tree's code) and this interpreter's folder first on PATH. Nothing is
added to a command. Beyond the exit codes the test checks what the page says each step gives: the load
script prints the scale factors the spec's header states, ``tune`` writes a certified best.toml, its
``verify`` report has every required condition PROVED, ``simulate`` tracked, and the firmware library and the
host example exist.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest
from tests_paths import ROOT

DOC = ROOT / "docs" / "own-arm.md"
FENCE = re.compile(r"^```(sh|toml)\n(.*?)^```$", re.S | re.M)
EXITS = re.compile(r"#\s*exits\s+(\d+)\s*$", re.M)
FILE_LINE = re.compile(r"^# (\S+\.toml):")
K_LINE = re.compile(r"k = \[?([0-9., e+-]+)\]?")


def blocks() -> list[tuple[str, str]]:
    """(kind, text) of every ```sh and ```toml block of the page, in order."""
    return [(m.group(1), m.group(2)) for m in FENCE.finditer(DOC.read_text(encoding="utf-8"))]


def expected_exit(text: str) -> int:
    found = EXITS.findall(text.splitlines()[0]) or EXITS.findall(text)
    assert len(found) == 1, f"a ```sh block of {DOC.name} without one '# exits N' comment:\n{text}"
    return int(found[0])


def test_the_page_states_an_exit_code_for_every_command_and_a_file_for_its_spec() -> None:
    """Cheap: the structure the slow test relies on (a block without an exit code would be run unchecked)."""
    found = blocks()
    sh = [t for k, t in found if k == "sh"]
    toml = [t for k, t in found if k == "toml"]
    assert len(sh) >= 9 and len(toml) == 1
    for text in sh:
        expected_exit(text)
    assert FILE_LINE.match(toml[0]), toml[0].splitlines()[0]
    assert any(expected_exit(t) == 1 and "mrm-codegen verify --spec so100.toml" in t for t in sh)
    assert any(expected_exit(t) == 0 and "mrm-codegen verify --spec tune/best.toml" in t for t in sh)


def _k(text: str) -> list[float]:
    m = K_LINE.search(text)
    assert m, text
    return [float(x) for x in m.group(1).replace(",", " ").split()]


@pytest.mark.slow
def test_the_own_arm_page_runs_as_written(tmp_path: Path) -> None:
    if shutil.which("arm-none-eabi-gcc") is None and not os.environ.get("CI"):
        pytest.skip("arm-none-eabi-gcc is not installed (docs/embedded.md); CI installs it")
    bin_dir = str(Path(sys.executable).parent)
    env = {**os.environ, "PYTHONPATH": str(ROOT), "PATH": bin_dir + os.pathsep + os.environ.get("PATH", "")}
    assert shutil.which("mrm-codegen", path=env["PATH"]), "mrm-codegen is not installed next to this python"
    outputs: list[tuple[str, str]] = []
    spec_text = ""
    t0 = time.monotonic()
    for kind, text in blocks():
        if kind == "toml":
            name = FILE_LINE.match(text).group(1)
            (tmp_path / name).write_text(text, encoding="utf-8")
            spec_text = text
            continue
        res = subprocess.run(["bash", "-c", text], cwd=tmp_path, env=env, capture_output=True, text=True)
        assert res.returncode == expected_exit(text), (text, res.returncode, res.stdout[-2000:], res.stderr[-2000:])
        outputs.append((text, res.stdout))
    print(f"own-arm page: {time.monotonic() - t0:.0f} s")

    # section 2: the load script's scale factors are the ones the spec was written with
    printed = next(out for text, out in outputs if "pinocchio" in text)
    ours, header = _k(printed.splitlines()[-1]), _k(next(li for li in spec_text.splitlines() if "k = " in li))
    assert len(ours) == len(header) == 5
    for a, b in zip(ours, header, strict=True):
        assert abs(a - b) <= 5e-3 * abs(b), (ours, header)  # the header is written to 3 significant digits

    # section 4: the first verify fails on Theorem 1's T1b only, as the page says
    first = json.loads((tmp_path / "verify" / "report.json").read_text(encoding="utf-8"))["summary"]
    assert not first["pass"] and first["required_not_proved"] == [f"T1b[j{j}]" for j in range(1, 6)]

    # section 5: a certified best.toml that verify certifies (every required condition PROVED)
    tune = json.loads((tmp_path / "tune" / "report.json").read_text(encoding="utf-8"))
    assert (tmp_path / "tune" / "best.toml").is_file() and tune["certified"] >= 1
    tuned = json.loads((tmp_path / "verify-tuned" / "report.json").read_text(encoding="utf-8"))["summary"]
    assert tuned["pass"] and tuned["required_proved"] == tuned["required"] and not tuned["required_not_proved"]

    # section 6: the proposed controller tracked on every joint
    metrics = json.loads((tmp_path / "sim" / "metrics.json").read_text(encoding="utf-8"))
    lost = metrics["checks"]["proposed"]["tracking_lost"]
    assert not any(lost.values() if isinstance(lost, dict) else lost), lost

    # section 7: the Cortex-M4F library and the host example
    assert (tmp_path / "fw" / "c" / "libmrm_aci_f32-cortex-m4f.a").stat().st_size > 0
    assert (tmp_path / "main.out").stat().st_size > 0
