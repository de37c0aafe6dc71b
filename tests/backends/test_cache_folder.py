"""The cache folder (mrm_codegen/backends/cache_folder.py, ``mrm-codegen cache info|clear``) and its lock
(toolchain.entry_lock): clear removes exactly the tool's entries, never another file, and concurrent builders of
one entry build it once."""

from __future__ import annotations

import threading
import time

import pytest

from mrm_codegen.backends import cache_folder, toolchain
from mrm_codegen.cli import main

C_SOURCE = {"f.c": "double f(double x) { return 2.0 * x; }\n"}


@pytest.fixture
def cache(tmp_path, monkeypatch):
    """A cache folder with one entry of each kind the tool writes and files it did not write."""
    root = tmp_path / "cache"
    monkeypatch.setenv("MRM_CODEGEN_CACHE", str(root))
    lib = toolchain.compile_shared(C_SOURCE, "tiny")
    assert toolchain.cached_text("probe", "key", lambda: "some text") == "some text"
    outside = tmp_path / "outside.txt"
    outside.write_text("the user's")
    foreign = [root / "notes.txt", root / "text" / "README.md", root / "fuzz-driver-0123456789abcdef0123",
               root / "mine.so", root / "text" / "probe-zz.txt"]
    for p in foreign:
        p.write_text("not the tool's")
    (root / "link-0123456789abcdef0123.so").symlink_to(outside)
    return root, lib, outside, foreign


def test_contents_sorts_the_tools_entries_from_everything_else(cache):
    root, lib, _, foreign = cache
    c = cache_folder.contents()
    assert c.folder == root and c.libraries == [lib]
    assert list(c.texts) == ["probe"] and len(c.texts["probe"]) == 1
    assert [p.name for p in c.locks] == sorted([lib.name + ".lock", c.texts["probe"][0].name + ".lock"])
    assert sorted(c.other) == sorted([*foreign, root / "link-0123456789abcdef0123.so"])


def test_clear_removes_only_the_tools_entries(cache):
    root, lib, outside, foreign = cache
    before = cache_folder.contents()
    removed, freed = cache_folder.clear(before)
    assert removed == 4 and freed > 0  # the library, the text, their two locks
    assert not any(p.exists() for p in before.own())
    assert all(p.read_text() == "not the tool's" for p in foreign)
    assert outside.read_text() == "the user's" and (root / "link-0123456789abcdef0123.so").is_symlink()
    # and the cache still works after it
    assert toolchain.compile_shared(C_SOURCE, "tiny").exists()


def test_the_cli_prints_what_it_holds_and_what_it_removed(cache, capsys):
    assert main(["cache", "info"]) == 0
    out = capsys.readouterr().out
    assert "compiled libraries: 1 " in out and "texts probe: 1 " in out and "other files" in out and ": 6 " in out
    assert main(["cache", "clear"]) == 0
    out = capsys.readouterr().out
    assert "removed 4 cache entries" in out and "kept 6 other files" in out
    assert main(["cache", "info"]) == 0
    assert "compiled libraries: 0 " in capsys.readouterr().out


def test_an_absent_folder_holds_nothing(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("MRM_CODEGEN_CACHE", str(tmp_path / "none"))
    assert main(["cache", "clear"]) == 0 and not (tmp_path / "none").exists()
    assert "removed 0 cache entries" in capsys.readouterr().out


def test_concurrent_builders_of_one_entry_build_it_once(tmp_path, monkeypatch):
    """flock excludes separate opens of the lock file, within a process too: four threads, one build."""
    monkeypatch.setenv("MRM_CODEGEN_CACHE", str(tmp_path / "cache"))
    builds = []

    def build() -> str:
        builds.append(threading.get_ident())
        time.sleep(0.3)  # long enough that every other thread arrives while this one builds
        return "built once"

    results: list[str] = []
    threads = [threading.Thread(target=lambda: results.append(toolchain.cached_text("race", "k", build)))
               for _ in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert results == ["built once"] * 4 and len(builds) == 1
