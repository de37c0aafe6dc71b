"""The tool's cache folder: what is in it (``mrm-codegen cache info``) and removing what the tool wrote there
(``mrm-codegen cache clear``).

The folder is ``$MRM_CODEGEN_CACHE``, else ``$XDG_CACHE_HOME/mrm-codegen``, else ``~/.cache/mrm-codegen``
(:func:`mrm_codegen.backends.toolchain.cache_root`). The tool writes two kinds of entry there, each named by a
content hash, each written atomically (a temporary file renamed into place) and checked when read:

- compiled shared libraries ``<name>-<20 hex>.so`` (:func:`~mrm_codegen.backends.toolchain.compile_shared`);
- texts ``text/<kind>-<32 hex>.txt`` (:func:`~mrm_codegen.backends.toolchain.cached_text`: the simulation's plant
  C, Theorem 1's enclosure), whose first line is the sha256 of the rest;

and, beside them, the lock files ``locks/<entry>.lock`` that make a second process wait for the first one's
build of the same entry instead of repeating it. Anything else in the folder (a temporary file of a write in
flight, the test suite's fuzz drivers, a user's file) is listed and never removed.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path

from mrm_codegen.backends.toolchain import cache_root

LIBRARY = re.compile(r"^[A-Za-z0-9_-]+-[0-9a-f]{20}\.so$")
TEXT = re.compile(r"^(?P<kind>[a-z0-9][a-z0-9-]*)-[0-9a-f]{32}\.txt$")
LOCK = re.compile(r"^[A-Za-z0-9_.-]+\.lock$")


@dataclass
class Contents:
    """The entries of a cache folder by what wrote them (paths), and the bytes of each group."""

    folder: Path
    libraries: list[Path] = field(default_factory=list)
    texts: dict[str, list[Path]] = field(default_factory=dict)
    locks: list[Path] = field(default_factory=list)
    other: list[Path] = field(default_factory=list)

    def own(self) -> list[Path]:
        """The entries the tool wrote (what ``clear`` removes)."""
        return [*self.libraries, *(p for ps in self.texts.values() for p in ps), *self.locks]


def _size(paths: list[Path]) -> int:
    total = 0
    for p in paths:
        try:
            total += p.lstat().st_size
        except OSError:
            pass
    return total


def contents(folder: Path | None = None) -> Contents:
    """What ``folder`` (default: the cache folder) holds; an absent folder holds nothing."""
    root = folder or cache_root()
    out = Contents(root)
    if not root.is_dir():
        return out
    for p in sorted(root.iterdir()):
        if p.is_file() and not p.is_symlink() and LIBRARY.match(p.name):
            out.libraries.append(p)
        elif p.name == "text" and p.is_dir() and not p.is_symlink():
            for q in sorted(p.iterdir()):
                m = TEXT.match(q.name)
                if m and q.is_file() and not q.is_symlink():
                    out.texts.setdefault(m["kind"], []).append(q)
                else:
                    out.other.append(q)
        elif p.name == "locks" and p.is_dir() and not p.is_symlink():
            for q in sorted(p.iterdir()):
                (out.locks if LOCK.match(q.name) and q.is_file() and not q.is_symlink() else out.other).append(q)
        else:
            out.other.append(p)
    return out


def _mb(n: int) -> str:
    return f"{n / 1e6:.1f} MB"


def info_lines(c: Contents) -> list[str]:
    """What ``mrm-codegen cache info`` prints."""
    if not c.folder.is_dir():
        return [f"mrm-codegen cache: {c.folder} (no folder yet: nothing cached)"]
    lines = [f"mrm-codegen cache: {c.folder}",
             f"  compiled libraries: {len(c.libraries)} ({_mb(_size(c.libraries))})"]
    for kind, paths in sorted(c.texts.items()):
        lines.append(f"  texts {kind}: {len(paths)} ({_mb(_size(paths))})")
    lines.append(f"  lock files: {len(c.locks)}")
    lines.append(f"  other files (not the tool's cache entries; clear keeps them): {len(c.other)} "
                 f"({_mb(_size(c.other))})")
    return lines


def clear(c: Contents) -> tuple[int, int]:
    """Remove the tool's entries of ``c`` (:meth:`Contents.own`); (files removed, bytes). A file another process
    removed first is not an error; the folder and everything else in it stay."""
    removed = freed = 0
    for p in c.own():
        try:
            size = p.lstat().st_size
            p.unlink()
        except FileNotFoundError:
            continue
        removed, freed = removed + 1, freed + size
    return removed, freed
