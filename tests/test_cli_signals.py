"""A signal that arrives inside a C extension's initialisation (an import of numpy, matplotlib's Agg
backend …) reaches ``cli.main`` as ``ImportError("initialization failed")``, not as the exception its
handler raised; ``main`` must still report the interruption (one line, 130 / 143), not a traceback."""

from __future__ import annotations

import os
import signal
import time

import pytest

from mrm_codegen import cli


def _interrupted_inside_an_import(sig: int):
    def fake_run(argv):
        try:
            os.kill(os.getpid(), sig)
            time.sleep(5)  # the handler raises here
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


def test_handlers_are_restored(monkeypatch):
    monkeypatch.setattr(cli, "_run", lambda argv: 0)
    before = signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM)
    assert cli.main([]) == 0
    assert (signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM)) == before
