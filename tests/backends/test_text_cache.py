"""``backends.toolchain.cached_text``: the on-disk cache of emitted text (the simulation's plant C) is reused
only for the same kind, key and package sources, and never trusted when its recorded digest does not match."""

from __future__ import annotations

import shutil
from importlib import resources
from pathlib import Path

import pytest

from mrm_codegen.backends import toolchain


@pytest.fixture
def cache(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    monkeypatch.setenv("MRM_CODEGEN_CACHE", str(tmp_path))
    return tmp_path


def _counting(text: str) -> tuple[list[int], object]:
    calls: list[int] = []

    def build() -> str:
        calls.append(1)
        return text

    return calls, build


def test_second_call_reads_the_entry_and_another_key_builds(cache: Path) -> None:
    calls, build = _counting("int f(void) { return 1; }\n")
    assert toolchain.cached_text("t", "a", build) == "int f(void) { return 1; }\n"
    assert toolchain.cached_text("t", "a", build) == "int f(void) { return 1; }\n" and len(calls) == 1
    toolchain.cached_text("t", "b", build)
    toolchain.cached_text("u", "a", build)
    assert len(calls) == 3 and len(list((cache / "text").glob("*.txt"))) == 3


def test_a_damaged_or_foreign_entry_is_rebuilt(cache: Path) -> None:
    calls, build = _counting("line one\nline two\n")
    toolchain.cached_text("t", "a", build)
    (entry,) = (cache / "text").glob("*.txt")
    entry.write_text(entry.read_text()[:-4])  # truncated
    assert toolchain.cached_text("t", "a", build) == "line one\nline two\n" and len(calls) == 2
    entry.write_text("sha256:0\nsomething else\n")  # not what the digest says
    assert toolchain.cached_text("t", "a", build) == "line one\nline two\n" and len(calls) == 3
    entry.write_bytes(b"\xff\xfe")  # not text
    assert toolchain.cached_text("t", "a", build) == "line one\nline two\n" and len(calls) == 4


def test_the_package_sources_are_part_of_the_key(cache: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    calls, build = _counting("x\n")
    toolchain.cached_text("t", "a", build)
    monkeypatch.setattr(toolchain, "package_digest", lambda: "another version of the package")
    toolchain.cached_text("t", "a", build)
    assert len(calls) == 2


def test_an_unwritable_cache_only_costs_the_rebuild(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    blocker = tmp_path / "a-file"
    blocker.write_text("not a folder")  # no folder can be made under it, whoever runs the test
    monkeypatch.setenv("MRM_CODEGEN_CACHE", str(blocker))
    calls, build = _counting("y\n")
    assert toolchain.cached_text("t", "a", build) == "y\n" and toolchain.cached_text("t", "a", build) == "y\n"
    assert len(calls) == 2 and blocker.read_text() == "not a folder"


def test_the_digest_changes_with_any_source_file(tmp_path: Path) -> None:
    """A copy of the package has the package's digest; one changed byte, or a renamed file, changes it."""
    root = Path(str(resources.files("mrm_codegen")))
    copy = tmp_path / "mrm_codegen"
    shutil.copytree(root, copy, ignore=shutil.ignore_patterns("__pycache__"))
    ours = toolchain.sources_digest(root)
    assert toolchain.sources_digest(copy) == ours
    f = copy / "simulate" / "c_loop.py"
    f.write_text(f.read_text() + " ")
    changed = toolchain.sources_digest(copy)
    assert changed != ours
    f.rename(copy / "simulate" / "c_loop2.py")
    assert toolchain.sources_digest(copy) not in (changed, ours)


def test_the_digest_changes_with_the_libraries_that_compute_the_texts(monkeypatch: pytest.MonkeyPatch) -> None:
    """Another SymPy (it prints the plant's C and differentiates σ'_iv) or python-flint (the enclosure's ball
    arithmetic) must not read this one's entries; the digest is taken once, when the module is imported."""
    assert toolchain.package_digest() == toolchain._digest_now()
    real = toolchain.metadata.version
    for dist in ("sympy", "python-flint"):
        monkeypatch.setattr(toolchain.metadata, "version", lambda d, dist=dist: "0.0" if d == dist else real(d))
        assert toolchain._digest_now() != toolchain.package_digest()
