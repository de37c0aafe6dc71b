"""The C backend's file shapes: every template under backends/c/templates is rendered by an emitter with
exactly its keys, line-block keys vanish when empty, and the templates ship as package data."""

from __future__ import annotations

import fnmatch
import tomllib
from importlib import resources

import pytest
from tests_paths import ROOT

from mrm_codegen.backends.c import text
from mrm_codegen.backends.c.text import render

TEMPLATES = resources.files("mrm_codegen.backends.c").joinpath("templates")
MAKE = {"NAME": "x", "OBJS": "a.o", "PIC_OBJS": "a.pic.o", "OBJECT_RULES": ""}


def test_every_template_is_rendered_by_the_backend():
    """A template no emitter names is dead text that a reader would edit in vain."""
    sources = "".join(p.read_text() for p in (ROOT / "mrm_codegen" / "backends" / "c").glob("*.py"))
    names = sorted(t.name for t in TEMPLATES.iterdir() if t.name.endswith(".in"))
    assert len(names) >= 6
    for name in names:
        assert f'"{name}"' in sources, f"{name} is not rendered by backends/c"


def test_render_needs_every_key_and_only_keys():
    render("Makefile.in", MAKE)
    with pytest.raises(ValueError, match="no value for"):
        render("Makefile.in", {k: v for k, v in MAKE.items() if k != "OBJS"})
    with pytest.raises(ValueError, match="no @EXTRA@"):
        render("Makefile.in", {**MAKE, "EXTRA": "1"})


def test_line_blocks_replace_their_line_and_values_are_not_rescanned(monkeypatch, tmp_path):
    (tmp_path / "templates").mkdir()
    (tmp_path / "templates" / "t.in").write_text("a @X@ b\n@LINES@\nend $@\n")

    class Files:
        def joinpath(self, *parts):
            return tmp_path.joinpath(*parts)
    monkeypatch.setattr(text.resources, "files", lambda _pkg: Files())
    assert render("t.in", {"X": "@LINES@", "LINES": ["1", "2"]}) == "a @LINES@ b\n1\n2\nend $@\n"
    assert render("t.in", {"X": "x", "LINES": []}) == "a x b\nend $@\n"
    with pytest.raises(ValueError, match="alone on its line"):
        render("t.in", {"X": ["no"], "LINES": []})


def test_templates_are_package_data():
    cfg = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    assert "mrm_codegen.backends.c" in cfg["packages"]
    patterns = cfg["package-data"]["mrm_codegen.backends.c"]
    for t in TEMPLATES.iterdir():
        assert any(fnmatch.fnmatch(f"templates/{t.name}", p) for p in patterns), t.name
