"""Progress bars for the long stages (simulation runs, baseline tuning, figures, branch and bound).

One rule for every stage: a bar on stderr only when the user can see it, i.e. not with ``--quiet`` and not
when stderr is redirected to a file or a pipe (logs and CI stay free of carriage-return noise). The bars
leave nothing behind when they close, so the one summary line of a command is all that remains.
"""

from __future__ import annotations

import sys
from collections.abc import Iterator
from contextlib import contextmanager

from tqdm import tqdm


def visible(quiet: bool) -> bool:
    """Whether progress is shown: not quiet and stderr is a terminal."""
    isatty = getattr(sys.stderr, "isatty", None)
    return not quiet and callable(isatty) and bool(isatty())


@contextmanager
def stage(desc: str, total: float | None, quiet: bool, unit: str = "it") -> Iterator[tqdm]:
    """A progress bar for one stage; ``bar.update(k)`` advances it (a no-op when it is not visible)."""
    # file is looked up now, not at import, so a redirected or captured stderr is the one written to
    with tqdm(total=total, desc=desc, unit=unit, unit_scale=unit == "sample", leave=False, file=sys.stderr,
              disable=not visible(quiet), dynamic_ncols=True) as bar:
        yield bar
