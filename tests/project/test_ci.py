"""CI runs what the README tells a new user to run, word for word, so a red README command is a red CI."""

from __future__ import annotations

import re

from tests_paths import ROOT

CI = ROOT / ".ci" / "run"


def readme_commands() -> list[str]:
    """The command lines of the README's shell code blocks (```sh)."""
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    blocks = re.findall(r"^```sh\n(.*?)^```", text, flags=re.M | re.S)
    return [line.strip() for block in blocks for line in block.splitlines() if line.strip()]


def ci_lines() -> set[str]:
    """The lines .ci/run executes (comments dropped)."""
    return {line.strip() for line in CI.read_text(encoding="utf-8").splitlines()
            if line.strip() and not line.strip().startswith("#")}


def test_ci_runs_every_readme_command_verbatim() -> None:
    commands = readme_commands()
    assert "pip install '.[test]' && pytest" in commands  # the parser found the README's test command
    missing = [c for c in commands if c not in ci_lines()]
    assert missing == [], f".ci/run must run these README commands exactly as printed: {missing}"


def test_ci_installs_into_a_fresh_virtual_environment_and_checks_the_clone_is_clean() -> None:
    """A non-editable install into a new venv (so `pytest` imports the installed copy), and a dirty
    `git status` after the run fails CI."""
    lines = ci_lines()
    assert any(re.match(r'python3 -m venv "?\$', line) for line in lines), "no fresh venv"
    assert any(line.startswith("source ") and "/bin/activate" in line for line in lines), "venv not activated"
    assert not any(re.search(r"pip install (-e|--editable)\b", line) for line in lines)
    assert any("git status --porcelain" in line for line in lines)
