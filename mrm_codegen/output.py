"""Atomic replacement of an output folder, shared by ``generate``, ``verify`` and ``simulate``.

The new content is written into a temporary folder next to the target, then swapped in with two
renames; on any failure the previous output is left (or put back) intact and nothing half-written
remains. A folder is only replaced when it is empty or recognisably this tool's own output, so a
mistyped ``--out`` cannot delete a user's folder.
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from collections.abc import Callable
from pathlib import Path

from mrm_codegen.errors import UserError
from mrm_codegen.spec.loader import DEFAULT_SPEC


def shown_path(p: Path) -> str:
    """A path as a report should record it: relative to the working folder when inside it (reports
    stay the same on every machine), else as given."""
    try:
        return str(Path(p).resolve().relative_to(Path.cwd().resolve()))
    except ValueError:
        return str(p)


def shown_spec(spec_path: str | Path | None) -> str:
    """The spec file as a report records it: a user's spec by :func:`shown_path`; the shipped default
    (``spec_path`` None) by a fixed name, because its real path is wherever the package is installed
    (site-packages or a checkout) and the committed reports must not depend on that."""
    if spec_path is None:
        return f"specs/{DEFAULT_SPEC} (shipped default)"
    return shown_path(Path(spec_path))


def is_tool_output(folder: Path, marker: str, key: tuple[str, ...], value: str) -> bool:
    """True when ``folder/marker`` is JSON whose nested ``key`` path holds ``value``."""
    try:
        doc = json.loads((folder / marker).read_text(encoding="utf-8"))
        for k in key:
            doc = doc[k]
    except (OSError, ValueError, KeyError, TypeError):
        return False
    return doc == value


def check_out(out: Path, shown: str, is_ours: Callable[[Path], bool], what: str) -> None:
    """Refuse an ``--out`` that is a file, the current folder or one of its parents, or a non-empty
    folder that is not ``what`` (one line, exit 2)."""
    if out.exists() and not out.is_dir():
        raise UserError(f"--out {shown}: exists and is not a folder")
    cwd = Path.cwd().resolve()
    if out.exists() and (out.resolve() == cwd or out.resolve() in cwd.parents):
        raise UserError(f"--out {shown}: must not be the current folder or one of its parents")
    if out.is_dir() and any(out.iterdir()) and not is_ours(out):
        raise UserError(f"--out {shown}: folder exists and is not {what}; refusing to replace it")


def replace_folder(out: Path, shown: str, fill: Callable[[Path], None],
                   keep: Callable[[Path], bool] | None = None) -> None:
    """Write a new ``out`` atomically: ``fill(stage)`` writes the content into a temporary folder,
    subfolders of the old output for which ``keep`` is true are carried over, then the stage is swapped
    in. Folders get the permissions of the user's umask (``mkdtemp`` would leave 0o700)."""
    out = Path(os.path.abspath(out))
    parent = out.parent
    try:
        parent.mkdir(parents=True, exist_ok=True)
        stage = Path(tempfile.mkdtemp(prefix=f".{out.name}.tmp-", dir=parent))
    except OSError as exc:
        raise UserError(f"--out {shown}: cannot write there ({exc.strerror or exc})") from None
    old: Path | None = None
    try:
        fill(stage)
        umask = os.umask(0)
        os.umask(umask)
        for d in [stage, *(p for p in stage.rglob("*") if p.is_dir())]:
            os.chmod(d, 0o777 & ~umask)
        if out.exists():
            if keep is not None:
                for sub in sorted(out.iterdir()):
                    if sub.is_dir() and keep(sub) and not (stage / sub.name).exists():
                        shutil.move(str(sub), str(stage / sub.name))
            old = parent / f".{out.name}.old-{os.getpid()}"
            os.replace(out, old)
        os.replace(stage, out)
    except BaseException as exc:
        if old is not None and old.exists() and not out.exists():
            os.replace(old, out)
        shutil.rmtree(stage, ignore_errors=True)
        if isinstance(exc, OSError):
            raise UserError(f"--out {shown}: cannot write there ({exc.strerror or exc})") from None
        raise
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)
