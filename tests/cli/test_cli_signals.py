"""SIGINT and SIGTERM in the CLI (mrm_codegen/interrupts.py).

A signal that arrives inside a C extension's initialisation (an import of numpy, matplotlib's Agg backend …)
reaches ``cli.main`` as ``ImportError("initialization failed")``, not as the exception its handler raised;
``main`` must still report the interruption (one line, 130 / 143), not a traceback.

An in-process ``main()`` (a test suite runs hundreds) leaves the process as it found it: the handlers, the
main thread's signal mask, no signal pending, no record of its own (issue 20: a module-level record of the
last signal outlived the call, and a signal landing while the handlers were being put back left them
installed). A hold (output.py's swap) holds a signal back in a multi-threaded process too, where a signal
mask alone does not: the kernel hands a process-directed signal to a thread that does not block it.
"""

from __future__ import annotations

import os
import signal
import threading
import time

import pytest

from mrm_codegen import cli, interrupts
from mrm_codegen.interrupts import Terminated

pytestmark = [pytest.mark.cli]


def _interrupted_inside_an_import(sig: int):
    def fake_run(argv):
        try:
            signal.raise_signal(sig)  # to this thread: the handler runs here, nothing is left pending
            time.sleep(5)
        except BaseException as exc:  # what CPython does to an exception raised in a module's init
            raise ImportError("initialization failed") from exc
        raise AssertionError("the signal was not delivered")
    return fake_run


@pytest.mark.parametrize(("sig", "code", "line"), [(signal.SIGTERM, 143, "mrm-codegen: terminated\n"),
                                                   (signal.SIGINT, 130, "mrm-codegen: interrupted\n")])
def test_signal_converted_on_its_way_out_is_still_an_interruption(monkeypatch, capsys, sig, code, line):
    monkeypatch.setattr(cli, "_run", _interrupted_inside_an_import(sig))
    assert cli.main([]) == code
    assert capsys.readouterr().err == line


def test_an_import_error_without_a_signal_is_not_hidden(monkeypatch):
    def broken(argv):
        raise ImportError("a real bug")
    monkeypatch.setattr(cli, "_run", broken)
    with pytest.raises(ImportError, match="a real bug"):
        cli.main([])


def _state() -> tuple[object, ...]:
    return (signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM),
            signal.pthread_sigmask(signal.SIG_BLOCK, ()), signal.sigpending())


@pytest.fixture
def caller():
    """A caller with handlers of its own for both signals and SIGUSR1 blocked; put back afterwards."""
    calls: list[int] = []

    def own(signum, frame):
        calls.append(signum)

    saved = _state()
    old = {sig: signal.signal(sig, own) for sig in interrupts.SIGNALS}
    mask = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGUSR1})
    try:
        yield calls
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, mask)
        for sig, handler in old.items():
            signal.signal(sig, handler)
        assert _state() == saved


@pytest.fixture
def other_thread():
    """A thread that does not block the signals (as numpy's OpenBLAS threads, Dask's, a thread pool)."""
    stop = threading.Event()
    t = threading.Thread(target=stop.wait, daemon=True)
    t.start()
    yield t
    stop.set()
    t.join()


def _wait_until(condition, seconds: float = 10.0) -> None:
    deadline = time.monotonic() + seconds
    while not condition() and time.monotonic() < deadline:
        time.sleep(0.001)  # the main thread runs a signal's Python handler here


def _recorded() -> bool:
    """main()'s record (the innermost one) holds a signal."""
    return bool(interrupts._State.record)


#: a command's _run and main()'s exit code
_OUTCOMES = {"returns": (lambda argv: 0, 0), "error exit": (lambda argv: 2, 2),
             "sigterm": (lambda argv: signal.raise_signal(signal.SIGTERM), 143),
             "sigint": (lambda argv: signal.raise_signal(signal.SIGINT), 130),
             "converted": (_interrupted_inside_an_import(signal.SIGTERM), 143)}


@pytest.mark.parametrize("outcome", _OUTCOMES)
def test_main_leaves_the_process_as_it_found_it(monkeypatch, capsys, caller, outcome):
    run, code = _OUTCOMES[outcome]
    monkeypatch.setattr(cli, "_run", run)
    before = _state()
    assert cli.main([]) == code
    assert _state() == before  # handlers, mask (SIGUSR1 still blocked, SIGINT/SIGTERM not), nothing pending
    assert caller == []  # the command's signal was the command's, not handed on to the caller
    assert interrupts._State.record is None and interrupts._State.holds == 0
    assert not getattr(cli, "_received", None)  # the module-level record of the last signal is gone


def test_main_in_another_thread_installs_nothing(monkeypatch, caller):
    seen = []
    monkeypatch.setattr(cli, "_run", lambda argv: seen.append(signal.getsignal(signal.SIGTERM)) or 0)
    t = threading.Thread(target=lambda: seen.append(cli.main([])))
    t.start()
    t.join()
    assert seen[1] == 0 and seen[0] is signal.getsignal(signal.SIGTERM)  # the caller's handler throughout


def test_a_signal_while_the_handlers_are_put_back_leaves_none_of_ours(monkeypatch, capsys, caller, other_thread):
    """SIGTERM lands after the command's work, while main() restores the handlers (delivered to another
    thread, so a mask does not hold it): the exit is 143 and the caller's handlers are back all the same."""
    real = signal.signal
    calls = []

    def landing_during_restore(sig, handler):
        calls.append(sig)
        if len(calls) == 3:  # two installed, now the first one is put back
            os.kill(os.getpid(), signal.SIGTERM)
            _wait_until(_recorded)
        return real(sig, handler)

    monkeypatch.setattr(cli, "_run", lambda argv: 0)
    monkeypatch.setattr(signal, "signal", landing_during_restore)
    before = _state()
    assert cli.main([]) == 143
    monkeypatch.undo()
    assert len(calls) == 4 and _state() == before and caller == []
    assert capsys.readouterr().err == "mrm-codegen: terminated\n"


def test_a_hold_holds_in_a_multi_threaded_process(other_thread):
    """os.kill() to the process while the main thread holds: the kernel hands the signal to the other thread
    (the main one blocks it), the main thread runs the handler at its next check. It must only be recorded
    there and raised when the hold ends (a mask alone raised it inside the hold)."""
    record: list[int] = []
    reached = []
    with pytest.raises(Terminated), interrupts.as_exceptions(record):
        with interrupts.held():
            os.kill(os.getpid(), signal.SIGTERM)
            _wait_until(lambda: record)
            reached.append("the end of the hold")
        reached.append("past the hold")
    assert reached == ["the end of the hold"] and record == [signal.SIGTERM]
    assert interrupts._State.holds == 0 and signal.sigpending() == set()


def test_nested_holds_raise_at_the_end_of_the_outermost(other_thread):
    record: list[int] = []
    reached = []
    with pytest.raises(KeyboardInterrupt), interrupts.as_exceptions(record):
        with interrupts.held():
            with interrupts.held():
                os.kill(os.getpid(), signal.SIGINT)
                _wait_until(lambda: record)
            reached.append("between the holds")
        reached.append("past the holds")
    assert reached == ["between the holds"] and record == [signal.SIGINT]


def test_a_hold_without_our_handlers_blocks_and_restores_the_mask():
    """``run_*`` called directly (no handlers of ours): the mask is all there is, and it is put back."""
    before = _state()
    with interrupts.held():
        assert {signal.SIGINT, signal.SIGTERM} <= signal.pthread_sigmask(signal.SIG_BLOCK, ())
    assert _state() == before


@pytest.mark.parametrize("forget", [False, True])
def test_python_m_exits_with_the_code_after_an_interrupt_caught_inside_exec(tmp_path, forget):
    """CPython's premise and the fix (``interrupts.forget_caught_interrupts``, called by ``mrm_codegen/__main__``):
    under ``python -m``, a KeyboardInterrupt that ended an ``exec`` of a string — caught, as the CLI catches a
    Ctrl-C that landed in an import running dataclasses' or SymPy's exec'd code — turns exit 7 into death by
    SIGINT (−2); after the fix the process exits 7. (Found as a 1-in-12 failure of test_output_folders'
    Ctrl-C-during-generate case: "mrm-codegen: interrupted" printed, exit −2.)"""
    import subprocess
    import sys

    pkg = tmp_path / "caught"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "__main__.py").write_text(
        "from mrm_codegen.interrupts import forget_caught_interrupts\n"
        "try:\n    exec('raise KeyboardInterrupt')\nexcept KeyboardInterrupt:\n    pass\n"
        + ("forget_caught_interrupts()\n" if forget else "") + "raise SystemExit(7)\n")
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(tmp_path), *sys.path])}
    r = subprocess.run([sys.executable, "-m", "caught"], cwd=tmp_path, env=env, capture_output=True, text=True,
                       timeout=120)
    assert r.returncode == (7 if forget else -signal.SIGINT), r.stderr
