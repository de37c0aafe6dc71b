"""What the output-folder tests of several commands share (tests/cli/test_output_folders.py,
tests/tune/test_output_tune.py): a folder's whole tree, the one visible stderr line, the pre-flight's time."""

from __future__ import annotations

import os
from pathlib import Path

#: the pre-flight runs before the spec is loaded: its cost is a few stats, a mkdir and hashing the old
#: output (< 2 MB), milliseconds; the cheapest computation it must precede (generate) takes ~2.5 s
PREFLIGHT_S = 1.0


def _tree(folder: Path) -> dict[str, object]:
    """Every entry under ``folder`` without following links: file bytes, link targets, folders."""
    out: dict[str, object] = {}
    for dirpath, dirnames, filenames in os.walk(folder):
        for name in dirnames + filenames:
            p = Path(dirpath) / name
            rel = str(p.relative_to(folder))
            if p.is_symlink():
                out[rel] = ("link", os.readlink(p))
            elif p.is_dir() or not p.is_file():  # a FIFO must not be read (it would block)
                out[rel] = ("dir" if p.is_dir() else "special",)
            else:
                out[rel] = p.read_bytes()
    return out


def _one_line(err: str) -> str:
    """The single visible stderr line (a progress bar's carriage-return frames are not lines)."""
    lines = [ln.split("\r")[-1].strip() for ln in err.split("\n")]
    lines = [ln for ln in lines if ln]
    assert len(lines) == 1, err
    assert "Traceback" not in err
    return lines[0]
