"""What ``--help`` tells a user: every option with a help text that states its default, the exit codes,
no reStructuredText markup; a bare ``mrm-codegen`` prints the usage and a hint, exit 2."""

from __future__ import annotations

import re
import subprocess
import sys

import pytest

pytestmark = [pytest.mark.cli]

COMMANDS = ("generate", "verify", "simulate", "fmu", "sweep", "tune", "spec")
#: commands that run long enough to need --quiet
LONG = ("verify", "simulate", "sweep", "tune")
#: commands with an exit code 1 (a verdict: not PROVED, diverged, no certified gain set)
VERDICT = ("verify", "simulate", "tune")


def _help(*args: str) -> str:
    r = subprocess.run([sys.executable, "-m", "mrm_codegen", *args, "--help"], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    return r.stdout


def _options(text: str) -> dict[str, str]:
    """Option -> its help text, parsed from the 'options:' section of the help output."""
    section = text.split("options:\n", 1)[1].split("\n\n", 1)[0]
    entries: dict[str, str] = {}
    current = None
    for line in section.splitlines():
        m = re.match(r"^  (-[\w-]+)[^ ]*(?: [^ ]+)*?(?:\s{2,}(.*))?$", line)
        if m and not line.startswith("   "):
            current = m.group(1)
            entries[current] = m.group(2) or ""
        elif current is not None:
            entries[current] += " " + line.strip()
    return entries


@pytest.mark.parametrize("command", COMMANDS)
def test_every_option_has_help_with_its_default(command):
    text = _help(command)
    options = _options(text)
    assert "--spec" in options
    for opt, doc in options.items():
        if opt in ("-h", "--version"):
            continue
        assert doc.strip(), f"{command} {opt} has no help text"
        assert "(default:" in doc, f"{command} {opt}: no default stated in {doc!r}"
    assert ("--quiet" in options) == (command in LONG)


@pytest.mark.parametrize("args", [(), *((c,) for c in COMMANDS)])
def test_epilog_lists_the_exit_codes_and_no_rst_markup(args):
    text = _help(*args)
    codes = text.split("exit codes:\n", 1)[1]
    found = {int(m) for m in re.findall(r"^  (\d+)\s", codes, re.M)}
    expected = {0, 2, 130} | ({1} if not args or args[0] in VERDICT else set())
    assert found == expected
    assert "``" not in text and ":func:" not in text and ":data:" not in text


def test_bare_command_prints_usage_and_a_hint():
    """On one line, like every user error (the malformed-input contract of docs/reliability.md)."""
    r = subprocess.run([sys.executable, "-m", "mrm_codegen"], capture_output=True, text=True)
    assert r.returncode == 2 and r.stdout == ""
    lines = r.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("mrm-codegen: error: no command given")
    assert "usage: mrm-codegen [-h] [--version] {generate,verify,simulate,fmu,sweep,tune,spec,cache}" in lines[0]
    assert "try 'mrm-codegen --help'" in lines[0] and "Traceback" not in r.stderr
