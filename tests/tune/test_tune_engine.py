"""``--scheduler``: every address Dask's own parser accepts is accepted (a bare host:port is tcp, issue 22);
a malformed one is a one-line UserError before anything runs. Parsing only: connecting is test_tune_cli's
(a refused port) and test_tune_distributed's (a live scheduler)."""

from __future__ import annotations

import pytest

from mrm_codegen.errors import UserError
from mrm_codegen.tune.engine import check_address


@pytest.mark.parametrize("address", ["127.0.0.1:8799", "localhost:8786", "tcp://10.0.0.5:8786", "tls://h.example:1",
                                     "ws://h:8786", "[::1]:8786", "tcp://[::1]:8786", "inproc://10.0.0.5/123/1",
                                     None])
def test_addresses_dask_accepts_are_accepted(address):
    check_address(address)
    if address is not None:  # and Dask's parser agrees: the scheme is known, the location has a port
        from distributed.comm.addressing import parse_address

        assert parse_address(address, strict=False)[0] in {"tcp", "tls", "ws", "inproc"}


@pytest.mark.parametrize("address, needle", [
    ("http://h:8786", "unknown scheme 'http'"), ("host", "expected a Dask scheduler address"),
    ("tcp://", "expected"), (":8786", "expected"), ("h:port", "expected"), ("h:0", "expected"),
    ("h:65536", "expected"), ("a b:1", "expected"), ("tcp://h:1/x", "expected"), ("", "expected"),
])
def test_malformed_addresses_are_one_line_errors(address, needle):
    with pytest.raises(UserError) as exc:
        check_address(address)
    assert needle in str(exc.value) and "\n" not in str(exc.value) and f"--scheduler {address!r}" in str(exc.value)
