"""SIGINT and SIGTERM while a command runs: raised as exceptions, held back where an interrupt must not land,
and the process left as it was found.

:func:`as_exceptions` (``cli.main``) installs handlers that raise ``KeyboardInterrupt`` (SIGINT) and
:class:`Terminated` (SIGTERM) in the main thread, and records each signal in the caller's list (see
``cli.main``: an exception raised inside a C extension's initialisation comes out as
``ImportError("initialization failed")``). On the way out it puts back exactly what it found: both handlers
and the main thread's signal mask, and it keeps no record of its own, so an in-process caller (a test suite)
is not changed by a command it ran. Handlers are installed and removed with both signals blocked in the main
thread, and while they are removed a signal is only recorded, so no signal can land between two steps and
leave a handler of ours behind.

:func:`held` (``output.py``) defers the exception of a signal to the end of the block. A signal mask alone
does not: CPython runs the handlers in the main thread, but the kernel hands a process-directed signal to
any thread that does not block it (numpy's OpenBLAS threads, Dask's, a thread pool), and ``pthread_sigmask``
blocks it in the calling thread only, so in a multi-threaded process the handler ran inside the "held" block
anyway. The handlers therefore look whether a hold is in force and, if so, only record the signal; the end
of the hold raises it. Without handlers of ours (a ``run_*`` function called directly) the mask is all there
is: a single-threaded caller is held, a signal delivered to another thread takes its default action.
"""

from __future__ import annotations

import contextlib
import signal
import threading
from collections.abc import Iterator

SIGNALS = (signal.SIGTERM, signal.SIGINT)


class Terminated(BaseException):
    """SIGTERM, raised where the program is, so that the clean-up of Ctrl-C runs too (the default action
    would kill the process and leave a temporary output folder behind)."""


class _State:
    record: list[int] | None = None  #: the list of the innermost as_exceptions(): where the handlers record
    holds = 0  #: held() blocks (and restorations) in force in the main thread: the handlers only record


def _exception(signum: int) -> BaseException:
    return Terminated() if signum == signal.SIGTERM else KeyboardInterrupt()


def _handler(signum: int, frame: object) -> None:
    if _State.record is not None:
        _State.record.append(signum)
    if not _State.holds:
        raise _exception(signum)


def _main_thread() -> bool:
    return threading.current_thread() is threading.main_thread()


_POSIX = hasattr(signal, "pthread_sigmask")  # elsewhere the handlers alone


def _block(signals: tuple[int, ...] = ()) -> set[int]:
    """Block ``signals`` in this thread (``()``: only read the mask); the mask before."""
    return signal.pthread_sigmask(signal.SIG_BLOCK, signals) if _POSIX else set()


def _set_mask(mask: set[int]) -> None:
    if _POSIX:
        signal.pthread_sigmask(signal.SIG_SETMASK, mask)


@contextlib.contextmanager
def as_exceptions(record: list[int]) -> Iterator[None]:
    """SIGINT and SIGTERM raise ``KeyboardInterrupt`` and :class:`Terminated` inside the block and are appended
    to ``record``; afterwards the handlers and the signal mask are the caller's again (module docstring). A
    signal that arrives while they are being put back is raised once they are. In another thread than the main
    one (signal handlers are the main thread's), nothing is installed."""
    if not _main_thread():
        yield
        return
    mask = _block()  # only read: nothing to undo if a signal raises here
    outer = _State.record, _State.holds
    before: dict[int, object] = {}
    try:
        _block(SIGNALS)
        # read before anything is installed (None: a handler not set from Python, which could not be put back)
        before = {sig: h for sig in SIGNALS if (h := signal.getsignal(sig)) is not None}
        _State.record, _State.holds = record, 0
        for sig in before:
            signal.signal(sig, _handler)
        _set_mask(mask)  # one that arrived meanwhile is raised here, in the try
        yield
    finally:
        _State.holds += 1  # from here on a signal is only recorded: nothing interrupts the restoring
        arrived = len(record)
        try:
            _block(SIGNALS)
            for sig, handler in before.items():
                signal.signal(sig, handler)
        finally:
            _State.record, _State.holds = outer
            _set_mask(mask)
        if len(record) > arrived:  # it came while the handlers were still ours: the command was interrupted
            raise _exception(record[-1])


@contextlib.contextmanager
def held() -> Iterator[None]:
    """SIGINT and SIGTERM wait until the block is done (then they are raised, or delivered): an interrupt finds
    the state before or after the block, never half of it. Nested holds raise at the end of the outermost."""
    if not _main_thread():  # the handlers raise in the main thread only: nothing interrupts this one
        yield
        return
    mask = _block()
    record = _State.record
    seen = len(record) if record is not None else 0
    _State.holds += 1
    try:
        _block(SIGNALS)  # for a single-threaded process without our handlers
        yield
    finally:
        _State.holds -= 1
        _set_mask(mask)  # one blocked in this thread is delivered (raised) here
        if record is not None and len(record) > seen and not _State.holds:
            raise _exception(record[-1])


def forget_caught_interrupts() -> None:
    """Undo CPython's record of a ``KeyboardInterrupt`` that was caught (``python -m mrm_codegen`` only).

    CPython (3.8 and later) notes a ``KeyboardInterrupt`` that ends any ``exec``/``eval`` of a *string* (dataclasses
    and SymPy run such code while their modules import) and, under ``python -m``, ends the process with SIGINT
    (exit −2) after a clean exit, even though the command caught the interrupt and returned 130. Each such
    evaluation first clears that note, so an empty one that ends normally clears it. The console script is a
    script run, which CPython does not check; this makes ``-m`` exit as the command said.
    """
    exec("", {})  # noqa: S102 - an empty string: resets the interpreter's note, runs nothing
