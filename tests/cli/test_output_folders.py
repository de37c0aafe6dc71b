"""Output folders of ``generate``, ``verify`` and ``simulate`` (mrm_codegen/output.py): nothing the tool did
not write is ever deleted, ``--out`` is checked before any work, and Ctrl-C / SIGTERM stop cleanly with one
line, no temporary folder and the previous output intact."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import pytest
from folder_cases import PREFLIGHT_S, _one_line, _tree
from tests_paths import ROOT, SPECS

from mrm_codegen import generate, output
from mrm_codegen.cli import main
from mrm_codegen.simulate import cli as simulate_cli
from mrm_codegen.verify import report, run_verify

pytestmark = [pytest.mark.cli]

RECORDS = {"generate": generate.RECORD, "verify": report.RECORD, "simulate": simulate_cli.RECORD}
#: the cheapest real run of each command (the pre-flight must refuse before any of it starts)
ARGS = {"generate": ["--precision", "double"], "verify": [],
        "simulate": ["--method", "proposed", "--duration", "0.2", "--quiet"]}
#: a file each command lists in its record, and a folder where a user's build tree would go
LISTED = {"generate": "c/main.c", "verify": "report.md", "simulate": "table2.md"}
BUILD = {"generate": "c/build", "verify": "build", "simulate": "build"}
@pytest.fixture(scope="module")
def previous(tmp_path_factory) -> dict[str, Path]:
    """A real earlier output of each command (the cheapest run)."""
    base = tmp_path_factory.mktemp("previous")
    assert main(["generate", "--out", str(base / "generate"), *ARGS["generate"]]) == 0
    assert run_verify(None, str(base / "verify"), checks=("constants",), quiet=True) == 0
    assert main(["simulate", "--out", str(base / "simulate"), *ARGS["simulate"]]) == 0
    return {cmd: base / cmd for cmd in RECORDS}


def _copy(previous: dict[str, Path], cmd: str, dest: Path) -> Path:
    shutil.copytree(previous[cmd], dest, symlinks=True)
    return dest


def _run_main(cmd: str, out: Path, capsys) -> tuple[int, str, float]:
    capsys.readouterr()
    t = time.perf_counter()
    code = main([cmd, "--out", str(out), *ARGS[cmd]])
    elapsed = time.perf_counter() - t
    return code, capsys.readouterr().err, elapsed


# ---------------------------------------------------------------------------------------------
# nothing the tool did not write is deleted


def _foreign_file(out: Path, cmd: str) -> str:
    (out / "NOTES.txt").write_text("mine")
    return "NOTES.txt was not written by mrm-codegen"


def _cmake_build(out: Path, cmd: str) -> str:
    build = out / BUILD[cmd]
    (build / "CMakeFiles").mkdir(parents=True)
    (build / "CMakeCache.txt").write_text("CMAKE_BUILD_TYPE:STRING=Release\n")
    (build / "CMakeFiles" / "mrm_aci.c.o").write_bytes(b"\x7fELF")
    return f"{BUILD[cmd]}/ was not written by mrm-codegen"


def _symlink_inside(out: Path, cmd: str) -> str:
    (out / "latest").symlink_to(LISTED[cmd])  # points at one of the tool's own files
    return "latest is a symbolic link"


def _edited(out: Path, cmd: str) -> str:
    with open(out / LISTED[cmd], "a") as f:
        f.write("\nmy note\n")
    return f"{LISTED[cmd]} was changed since mrm-codegen wrote it"


def _legacy_record(out: Path, cmd: str) -> str:
    rec = out / RECORDS[cmd].file
    doc = json.loads(rec.read_text())
    del doc["files"]
    rec.write_text(json.dumps(doc))
    return f"{RECORDS[cmd].file} does not list the files the tool wrote"


def _fifo(out: Path, cmd: str) -> str:
    os.mkfifo(out / "pipe")
    return "pipe is not a regular file"


CASES: dict[str, Callable[[Path, str], str]] = {
    "foreign_file": _foreign_file, "cmake_build": _cmake_build, "symlink_inside": _symlink_inside,
    "edited": _edited, "legacy_record": _legacy_record, "fifo": _fifo}


@pytest.mark.parametrize("case", CASES)
@pytest.mark.parametrize("cmd", RECORDS)
def test_refuses_an_output_holding_what_it_did_not_write(previous, tmp_path, capsys, cmd, case):
    """One line naming the first foreign path, exit 2, before any work, the folder untouched."""
    out = _copy(previous, cmd, tmp_path / "out")
    needle = CASES[case](out, cmd)
    before = _tree(out)
    code, err, elapsed = _run_main(cmd, out, capsys)
    assert code == 2
    line = _one_line(err)
    assert line.startswith(f"mrm-codegen: error: --out {out}: ") and needle in line, line
    assert elapsed < PREFLIGHT_S, f"refused after {elapsed:.2f} s: the check did not come first"
    assert _tree(out) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]


@pytest.mark.parametrize("cmd", RECORDS)
def test_replaces_its_own_output(previous, tmp_path, cmd):
    """A clean earlier output, minus a file the user removed, is replaced: the removed file is back, and
    the new record describes exactly the new folder."""
    out = _copy(previous, cmd, tmp_path / "out")
    (out / LISTED[cmd]).unlink()
    if cmd == "verify":  # the cheapest report: the exact parameter conditions only
        assert run_verify(None, str(out), checks=("constants",), quiet=True) == 0
    else:
        assert main([cmd, "--out", str(out), *ARGS[cmd]]) == 0
    assert (out / LISTED[cmd]).is_file()
    assert output.foreign_entry(out, RECORDS[cmd]) is None
    doc = json.loads((out / RECORDS[cmd].file).read_text())
    files = {str(p.relative_to(out)) for p in out.rglob("*") if p.is_file()} - {RECORDS[cmd].file}
    assert sorted(doc["files"]) == sorted(files)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]


def test_symlink_as_out_is_refused(previous, tmp_path, capsys):
    out = _copy(previous, "generate", tmp_path / "real")
    (tmp_path / "link").symlink_to("real")
    before = _tree(tmp_path)
    code, err, _ = _run_main("generate", tmp_path / "link", capsys)
    assert code == 2 and "is a symbolic link" in _one_line(err)
    assert _tree(tmp_path) == before and output.foreign_entry(out, generate.RECORD) is None


def test_committed_outputs_are_replaceable_by_the_readme_commands():
    """generated/, verify/ and verify/paper/ hold only what their records list (regenerate them with the
    README's maintenance commands if this fails)."""
    for folder, record in (("generated", generate.RECORD), ("verify", report.RECORD),
                           ("verify/paper", report.RECORD)):
        assert output.foreign_entry(ROOT / folder, record) is None, folder


@pytest.fixture
def nested(previous, tmp_path) -> Path:
    """verify/ with verify/paper/ inside, like the committed reports."""
    out = _copy(previous, "verify", tmp_path / "verify")
    run_verify(str(SPECS / "paper.toml"), str(out / "paper"), checks=("constants",), quiet=True)
    return out


def test_foreign_file_in_a_nested_report_is_refused(nested, capsys):
    (nested / "paper" / "NOTES.txt").write_text("mine")
    before = _tree(nested)
    assert main(["verify", "--out", str(nested)]) == 2
    assert f"{nested}/paper/NOTES.txt was not written by mrm-codegen" in _one_line(capsys.readouterr().err)
    assert _tree(nested) == before


@pytest.mark.parametrize("step", [1, 2, 3])
def test_interrupt_at_any_rename_keeps_the_previous_output(nested, tmp_path, monkeypatch, step, fail_on_call):
    """Ctrl-C at each rename of the swap (old away, nested report across, new in): the previous output,
    nested report included, is back and no temporary folder is left."""
    before = _tree(nested)
    fail_on_call(os, "replace", step, KeyboardInterrupt())
    with pytest.raises(KeyboardInterrupt):
        run_verify(None, str(nested), checks=("constants",), quiet=True)
    monkeypatch.undo()
    assert _tree(nested) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["verify"]


def test_failed_write_removes_the_parents_it_created(tmp_path, monkeypatch):
    real = Path.write_bytes

    def full(self, data):
        if self.name == "main.c":
            raise OSError(28, "No space left on device")
        return real(self, data)

    monkeypatch.setattr(Path, "write_bytes", full)
    assert main(["generate", "--out", str(tmp_path / "new" / "deeper" / "gen"), "--precision", "double"]) == 2
    assert list(tmp_path.iterdir()) == []


# ---------------------------------------------------------------------------------------------
# --out checked before the work


@pytest.fixture
def mount(tmp_path):
    """mount(path, ro) mounts a small tmpfs (root only); unmounted afterwards."""
    if os.geteuid() != 0 or shutil.which("mount") is None:
        pytest.skip("needs root and mount(8): chmod cannot make a folder read-only for root")
    mounted: list[Path] = []

    def do(path: Path, ro: bool = False) -> Path:
        path.mkdir(parents=True, exist_ok=True)
        res = subprocess.run(["mount", "-t", "tmpfs", "-o", f"{'ro' if ro else 'rw'},size=16m", "tmpfs", str(path)],
                             capture_output=True, text=True)
        if res.returncode != 0:
            pytest.skip(f"cannot mount a tmpfs here: {res.stderr.strip()}")
        mounted.append(path)
        return path

    yield do
    for p in reversed(mounted):
        subprocess.run(["umount", "-l", str(p)], capture_output=True)


def _remount_ro(path: Path) -> None:
    subprocess.run(["mount", "-o", "remount,ro", str(path)], check=True, capture_output=True)


@pytest.mark.parametrize("cmd", RECORDS)
def test_read_only_file_system_is_refused_before_computing(previous, tmp_path, mount, capsys, cmd):
    """An earlier output on a file system that became read-only: refused in under a second, untouched
    (formerly verify and simulate computed for 10+ s and then failed)."""
    ro = mount(tmp_path / "ro")
    out = _copy(previous, cmd, ro / "out")
    _remount_ro(ro)
    before = _tree(ro)
    code, err, elapsed = _run_main(cmd, out, capsys)
    assert code == 2
    line = _one_line(err)
    assert f"--out {out}: cannot write in {ro} (Read-only file system)" in line, line
    assert elapsed < PREFLIGHT_S, f"refused after {elapsed:.2f} s"
    assert _tree(ro) == before


@pytest.mark.parametrize("cmd", RECORDS)
def test_mount_point_as_out_is_refused_before_computing(tmp_path, mount, capsys, cmd):
    """An (empty) mount point cannot be replaced by a rename: say so, not "Device or resource busy"."""
    out = mount(tmp_path / "mnt")
    code, err, elapsed = _run_main(cmd, out, capsys)
    assert code == 2
    line = _one_line(err)
    assert f"--out {out}: is a mount point" in line and "busy" not in line, line
    assert elapsed < PREFLIGHT_S, f"refused after {elapsed:.2f} s"
    assert list(out.iterdir()) == [] and sorted(p.name for p in tmp_path.iterdir()) == ["mnt"]


# ---------------------------------------------------------------------------------------------
# Ctrl-C and SIGTERM, for real, in a subprocess


def _signalled(cmd: str, out: Path, wait: Callable[[subprocess.Popen], None], sig: int = signal.SIGINT,
               extra: list[str] | None = None, cache: Path | None = None) -> tuple[int, str]:
    """Run ``mrm-codegen cmd --out out`` in its own process group, ``wait``, then send ``sig`` to the group
    (as a terminal's Ctrl-C does, the compiler child included). The group is signalled only while the command
    has not been waited for (``poll()`` is None), so its id is still the command's, never another's."""
    env = {**os.environ, **({"MRM_CODEGEN_CACHE": str(cache)} if cache else {})}
    proc = subprocess.Popen([sys.executable, "-m", "mrm_codegen", cmd, "--out", str(out), *(extra or [])],
                            cwd=out.parent, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)
    try:
        wait(proc)
        assert proc.poll() is None, "the command finished before the signal: nothing was interrupted"
        os.killpg(proc.pid, sig)
        _, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:  # the command and whatever it started (a compiler) go
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    return proc.returncode, err


def _after(seconds: float) -> Callable[[subprocess.Popen], None]:
    return lambda proc: time.sleep(seconds)


def _when_staging(parent: Path, name: str) -> Callable[[subprocess.Popen], None]:
    """Wait until the new output is being written (its temporary folder exists)."""
    def wait(proc: subprocess.Popen) -> None:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and proc.poll() is None:
            if any(p.name.startswith(f".{name}.tmp-") for p in parent.iterdir()):
                return
            time.sleep(0.005)
    return wait


@pytest.mark.parametrize("cmd,extra,seconds", [
    ("generate", [], 1.0),  # ~2.5 s in all: in the symbolic build
    ("verify", [], 2.0),  # ~12 s: in the conditions or the compiled simulation
    ("simulate", ["--duration", "5", "--quiet"], 2.0),  # ~17 s: in the simulation
])
def test_ctrl_c_during_the_work(previous, tmp_path, cmd, extra, seconds):
    out = _copy(previous, cmd, tmp_path / "work" / "out")
    cache = tmp_path / "cache"
    before = _tree(out)
    code, err = _signalled(cmd, out, _after(seconds), extra=extra, cache=cache)
    assert code == 130, err
    assert _one_line(err) == "mrm-codegen: interrupted"
    assert _tree(out) == before
    assert sorted(p.name for p in out.parent.iterdir()) == ["out"]
    leftovers = [p.name for p in cache.rglob("*") if p.name.startswith(".")] if cache.exists() else []
    assert not leftovers  # an interrupted compilation leaves no half-written library in the cache


def test_ctrl_c_while_writing_the_output(previous, tmp_path):
    """SIGINT as soon as the temporary folder appears (the figures are being written into it)."""
    out = _copy(previous, "simulate", tmp_path / "out")
    before = _tree(out)
    code, err = _signalled("simulate", out, _when_staging(tmp_path, "out"),
                           extra=["--method", "proposed", "--duration", "1", "--quiet"])
    assert code == 130, err
    assert _one_line(err) == "mrm-codegen: interrupted"
    assert _tree(out) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]


def test_sigterm_cleans_up_like_ctrl_c(previous, tmp_path):
    out = _copy(previous, "simulate", tmp_path / "out")
    before = _tree(out)
    code, err = _signalled("simulate", out, _when_staging(tmp_path, "out"), sig=signal.SIGTERM,
                           extra=["--method", "proposed", "--duration", "1", "--quiet"])
    assert code == 143, err
    assert _one_line(err) == "mrm-codegen: terminated"
    assert _tree(out) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]
