"""Output folders of every command (``generate``, ``verify``, ``simulate``, ``fmu``, ``sweep``, ``tune``):
whose they are, checked before the work, and replaced atomically.

**Ownership.** Every output folder carries a *record* of exactly the files the tool wrote there, with
their sha256 (``generate``: ``manifest.json`` ``files``; ``verify``, ``sweep``, ``tune``: ``report.json``
``files``; ``simulate``: ``metrics.json`` ``files``; ``fmu``: ``fmu.json`` ``files``; the record file itself is
implied). An existing folder is
replaced only when it is empty, or when every entry in it, walked without following symbolic links, is
the record, a listed file with the listed content, or a folder on the way to one. Anything else is
refused with one line naming the first foreign path (sorted walk), exit 2, nothing touched:

- a file or folder not in the record: a user's ``NOTES.txt``, a CMake ``c/build/`` tree, ``make``'s
  objects next to the sources;
- a symbolic link, even one pointing into the folder (it is the user's, not the tool's);
- a listed file whose content changed. Those bytes were written by the user, not the tool, and replacing
  them would silently lose the edit; refusing is the safe choice, and moving or deleting the file is left
  to the user;
- a mount point, a FIFO, a socket or a device node; a folder the tool could not empty again;
- a record without ``files`` (an output of an older mrm-codegen): which of its files are ours cannot be told.

**Working files.** ``tune`` keeps its study (``study.db``, Optuna's SQLite storage, and its rollback journal)
in ``--out`` and writes it in place as each candidate arrives, so that an interrupted run resumes from it;
its content changes by design, so the record does not list it. A command's working files
(:attr:`Record.working`) are its by name at the top of the folder, whatever their content, and a folder that
holds only those (a first run interrupted before its report) is the command's too. On replacement they are
carried over into the new folder, like nested reports.

**Nesting.** A ``verify`` report may hold other verify reports (``verify/paper/`` in this repository).
A direct subfolder that is not in the record but is itself a clean verify report (the same rule,
recursively) is carried over into the new report untouched. ``generate`` and ``simulate`` have none.

**Pre-flight** (:func:`check_out`, the first thing every ``run_*`` does, before the spec is loaded or
anything is computed): ``--out`` is not empty, not a symbolic link, not a file, not the working folder or
one of its parents, and not a mount point (it is replaced by renames, which a mount point refuses with
"Device or resource busy"); its nearest existing ancestor is a folder in which a folder can be created
and removed (a real attempt: ``os.access`` says yes on a read-only mount, and always for root); and an
existing folder passes the ownership rule. Missing parents are created only when the output is written,
and removed again if writing fails.

**Replacement** (:func:`replace_folder`): ``fill(stage)`` writes the new output into a temporary folder next
to ``--out``; the stage must match its own record exactly (a check of the tool, not of the user); the old
folder is checked again (it may have changed during the computation); then, with SIGINT and SIGTERM held
back (:func:`mrm_codegen.interrupts.held`: deferred by the CLI's handlers, since a signal mask alone holds
nothing in a multi-threaded process) so that an interrupt cannot split the swap, old → ``.NAME.old-PID``,
nested reports moved across, stage → ``--out``, old removed. On any failure or interrupt before the last
rename the old folder is put back, the stage and the parents created for it removed. Not closed: a file
created inside the old folder between its last check and its rename (milliseconds) would be removed with it;
a second Ctrl-C that lands while the clean-up of the first one starts can leave the ``.NAME.tmp-*`` folder.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import shutil
import stat
import tempfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from mrm_codegen.errors import UserError
from mrm_codegen.interrupts import held
from mrm_codegen.spec.loader import DEFAULT_SPEC

_REFUSE = "refusing to replace the folder (move or delete it first)"


@dataclass(frozen=True)
class Record:
    """Where one command's output folder says that it is the tool's and which files the tool wrote."""

    file: str  #: the record file at the top of the folder (JSON)
    key: tuple[str, ...]  #: path inside the JSON to the generator's name
    name: str | None  #: that name; None: any text (simulate records only the version)
    what: str  #: for messages: "mrm-codegen output"
    nested: bool = False  #: may hold other outputs of the same command (verify/paper/)
    #: files the command writes in place at the top of the folder and keeps across runs (tune's study):
    #: the command's by name, not listed in the record, carried over on replacement
    working: tuple[str, ...] = ()


#: the commands' records. Here rather than in the commands' modules so that the CLI can check --out
#: before importing those (numpy and SymPy take most of a second).
VERIFY_NAME = "mrm-codegen verify"
RECORDS = {
    "generate": Record("manifest.json", ("generator", "name"), "mrm-codegen", "mrm-codegen output"),
    "verify": Record("report.json", ("tool", "name"), VERIFY_NAME, "an mrm-codegen verify report", nested=True),
    "simulate": Record("metrics.json", ("settings", "mrm_codegen_version"), None, "mrm-codegen simulation output"),
    "fmu": Record("fmu.json", ("generator", "name"), "mrm-codegen", "an mrm-codegen FMU output"),
    "sweep": Record("report.json", ("tool", "name"), "mrm-codegen sweep", "an mrm-codegen sweep report"),
    "tune": Record("report.json", ("tool", "name"), "mrm-codegen tune", "an mrm-codegen tune report",
                   working=("study.db", "study.db-journal")),
}


@dataclass(frozen=True)
class _Foreign:
    path: str  #: relative to the audited folder, "" for the folder itself; folders end with "/"
    reason: str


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


def sha256_file(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def file_record(folder: Path, record: Record) -> dict[str, str]:
    """``{relative path: sha256}`` of every file under ``folder`` except the record file: what a
    command puts in its record once everything else is written."""
    files = {}
    for p in folder.rglob("*"):
        rel = p.relative_to(folder).as_posix()
        if p.is_file() and rel != record.file:
            files[rel] = sha256_file(p)
    return dict(sorted(files.items()))


def _record_doc(folder: Path, record: Record) -> Any:
    """The record's JSON when it identifies ``folder`` as this command's output, else None."""
    p = folder / record.file
    try:
        if not stat.S_ISREG(os.lstat(p).st_mode):
            return None
        doc = json.loads(p.read_text(encoding="utf-8"))
        name = doc
        for k in record.key:
            name = name[k]
    except (OSError, ValueError, KeyError, TypeError):
        return None
    ok = isinstance(name, str) if record.name is None else name == record.name
    return doc if ok else None


def is_tool_output(folder: Path, record: Record) -> bool:
    """True when ``folder`` has the record file of this command (it may still hold foreign files)."""
    return _record_doc(folder, record) is not None


def _working(entry: os.DirEntry[str], record: Record) -> bool:
    """A working file of the command at the top of its folder (a regular file, not a link)."""
    return entry.name in record.working and entry.is_file(follow_symlinks=False)


def _only_working(folder: Path, record: Record) -> bool:
    """The folder holds nothing but the command's working files (a first run interrupted before its record)."""
    if not record.working:
        return False
    with os.scandir(folder) as it:
        return all(_working(e, record) for e in it)


def _audit(folder: Path, record: Record) -> tuple[_Foreign | None, list[str]]:
    """(the first entry that makes ``folder`` not replaceable, or None; nested outputs to carry over)."""
    doc = _record_doc(folder, record)
    if doc is None and _only_working(folder, record):
        return None, []
    if doc is None:
        return _Foreign("", f"folder exists and is not {record.what} (no {record.file} of it)"), []
    files = doc.get("files") if isinstance(doc, dict) else None
    if not (isinstance(files, dict) and all(isinstance(v, str) for v in files.values())):
        return _Foreign(record.file, "does not list the files the tool wrote (an older mrm-codegen?)"), []
    dirs = {"/".join(name.split("/")[:k]) for name in files for k in range(1, name.count("/") + 1)}
    nested: list[str] = []

    def walk(d: str, rel: str) -> _Foreign | None:
        if not os.access(d, os.W_OK | os.X_OK):
            return _Foreign(rel, "cannot be written (the old output could not be removed)")
        with os.scandir(d) as it:
            entries = sorted(it, key=lambda e: e.name)
        for e in entries:
            p = rel + e.name
            if e.is_symlink():
                return _Foreign(p, "is a symbolic link")
            if e.is_dir(follow_symlinks=False):
                if os.path.ismount(e.path):
                    return _Foreign(p + "/", "is a mount point")
                if p in dirs:
                    why = walk(e.path, p + "/")
                    if why is not None:
                        return why
                elif record.nested and not rel and is_tool_output(Path(e.path), record):
                    inner, _ = _audit(Path(e.path), record)
                    if inner is not None:
                        return _Foreign(f"{p}/{inner.path}", inner.reason)
                    nested.append(e.name)
                else:
                    return _Foreign(p + "/", "was not written by mrm-codegen")
            elif e.is_file(follow_symlinks=False):
                if not rel and (e.name == record.file or _working(e, record)):
                    continue
                if p not in files:
                    return _Foreign(p, "was not written by mrm-codegen")
                if sha256_file(Path(e.path)) != files[p]:
                    return _Foreign(p, "was changed since mrm-codegen wrote it")
            else:
                return _Foreign(p, "is not a regular file (a FIFO, socket or device)")
        return None

    return walk(str(folder), ""), nested


def foreign_entry(folder: Path, record: Record) -> str | None:
    """Why the existing folder may not be replaced (the first foreign path, relative, and the reason), or
    None when it is entirely this command's output."""
    why, _ = _audit(folder, record)
    return None if why is None else f"{why.path or '.'} {why.reason}"


def _refusal(shown: str, why: _Foreign) -> UserError:
    if not why.path:
        return UserError(f"--out {shown}: {why.reason}; refusing to replace it")
    return UserError(f"--out {shown}: {shown.rstrip('/')}/{why.path} {why.reason}; {_REFUSE}")


def _existing_ancestor(p: Path, shown: str) -> Path:
    while not os.path.lexists(p):
        p = p.parent
    if not p.is_dir():
        raise UserError(f"--out {shown}: {p} is not a folder")
    return p


def _preflight(out: Path, shown: str, record: Record) -> list[str]:
    """:func:`check_out`; returns the nested outputs of the existing folder."""
    if not shown:
        raise UserError("--out: expected a folder path (got an empty string)")
    out = Path(os.path.abspath(out))
    try:
        if out.is_symlink():
            raise UserError(f"--out {shown}: is a symbolic link (to {os.readlink(out)}); give the folder itself")
        if out.exists() and not out.is_dir():
            raise UserError(f"--out {shown}: exists and is not a folder")
        cwd = Path.cwd().resolve()
        if out.exists() and (out.resolve() == cwd or out.resolve() in cwd.parents):
            raise UserError(f"--out {shown}: must not be the current folder or one of its parents")
        if os.path.ismount(out):
            raise UserError(f"--out {shown}: is a mount point, which cannot be replaced; give a folder inside it")
        where = _existing_ancestor(out.parent, shown)
        try:  # the real test: os.access is True on a read-only mount (and always for root)
            with held():  # an interrupt between the probe's mkdir and rmdir would leave it behind
                os.rmdir(tempfile.mkdtemp(prefix=f".{out.name}.probe-", dir=where))
        except OSError as exc:
            raise UserError(f"--out {shown}: cannot write in {where} ({exc.strerror or exc})") from None
        if not out.is_dir() or not any(out.iterdir()):
            return []
        why, nested = _audit(out, record)
    except OSError as exc:
        raise UserError(f"--out {shown}: cannot be checked ({exc.strerror or exc})") from None
    if why is not None:
        raise _refusal(shown, why)
    return nested


def check_out(out: Path, shown: str, record: Record) -> None:
    """Refuse, before any work, an ``--out`` that cannot be written or is not ours to replace (module
    docstring): one line, :class:`UserError` (exit 2)."""
    _preflight(out, shown, record)


def _open_permissions(stage: Path) -> None:
    """Folders get the permissions of the user's umask (``mkdtemp`` leaves 0o700)."""
    umask = os.umask(0)
    os.umask(umask)
    for d in [stage, *(p for p in stage.rglob("*") if p.is_dir())]:
        os.chmod(d, 0o777 & ~umask)


def replace_folder(out: Path, shown: str, record: Record, fill: Callable[[Path], None]) -> None:
    """Write a new ``out`` atomically: ``fill(stage)`` writes everything, the record included, into a
    temporary folder next to ``out``, which then replaces ``out`` (module docstring)."""
    out = Path(os.path.abspath(out))
    parent = out.parent
    created = []  # the missing parents, deepest first: removed again on failure
    p = parent
    while not os.path.lexists(p):
        created.append(p)
        p = p.parent
    stage: Path | None = None
    old: Path | None = None
    moved: list[str] = []
    swapped = False
    try:
        parent.mkdir(parents=True, exist_ok=True)
        with held():  # an interrupt between mkdtemp's mkdir and this assignment would leak the folder
            stage = Path(tempfile.mkdtemp(prefix=f".{out.name}.tmp-", dir=parent))
        fill(stage)
        own, _ = _audit(stage, record)
        listed = _record_doc(stage, record)["files"] if own is None else {}
        missing = sorted(n for n in listed if not (stage / n).is_file())
        if own is not None or missing:  # a bug of the command, not a user error
            raise RuntimeError(f"{record.file} does not describe the new output: {own or missing}")
        _open_permissions(stage)
        with held():
            nested = _preflight(out, shown, record)  # again: the folder may have changed meanwhile
            clash = [n for n in nested if os.path.lexists(stage / n)]
            if clash:
                raise UserError(f"--out {shown}: {shown.rstrip('/')}/{clash[0]}/ is another report but the new "
                                f"report writes {clash[0]} too; {_REFUSE}")
            if any(os.path.lexists(stage / n) for n in record.working):  # a bug of the command
                raise RuntimeError(f"the new output writes a working file of {record.what} ({record.working})")
            if os.path.lexists(out):
                old = parent / f".{out.name}.old-{os.getpid()}"
                os.replace(out, old)
                carried = nested + [n for n in record.working if os.path.isfile(old / n)]
                for n in carried:
                    os.replace(old / n, stage / n)
                    moved.append(n)
            os.replace(stage, out)
            swapped = True
            if old is not None:
                shutil.rmtree(old, ignore_errors=True)  # only the tool's files (checked just above)
    except BaseException as exc:
        if not swapped:
            with held():
                _roll_back(out, stage, old, moved, created)
        if isinstance(exc, OSError):
            raise UserError(f"--out {shown}: cannot write there ({exc.strerror or exc})") from None
        raise


def _roll_back(out: Path, stage: Path | None, old: Path | None, moved: list[str], created: list[Path]) -> None:
    """Put the old output back (nested reports and working files included) and remove what this run made."""
    for n in reversed(moved):
        with contextlib.suppress(OSError):
            os.replace(stage / n, old / n)  # type: ignore[operator]
    if old is not None and not os.path.lexists(out):
        with contextlib.suppress(OSError):
            os.replace(old, out)
    # a nested report or working file that could not be moved back stays in the stage rather than being deleted
    if stage is not None and not any(os.path.lexists(stage / n) for n in moved):
        shutil.rmtree(stage, ignore_errors=True)
    for p in created:
        try:
            p.rmdir()
        except OSError:
            break
