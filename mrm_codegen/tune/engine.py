"""The Dask distributed client of ``sweep`` and ``tune``: an embedded ``LocalCluster`` of worker processes on
this machine, or a running scheduler (``--scheduler host:port``, ``tcp://host:port``, ``tls://…``) — the same
code path either way.

Tasks are pure (:func:`mrm_codegen.tune.task.evaluate`), so a worker lost mid-run costs only a re-run: Dask's
scheduler re-assigns the tasks that worker held to the others, and the client receives every result once.
"""

from __future__ import annotations

import contextlib
import logging
import os
import warnings
from collections.abc import Callable, Iterator
from typing import Any

from mrm_codegen.errors import UserError

#: how long a scheduler may take to answer before the address is refused [s]
CONNECT_TIMEOUT_S = 5.0


def check_address(address: str | None) -> None:
    """Refuse a malformed ``--scheduler`` before anything runs. Dask's own parser decides what an address is
    (``distributed.comm.addressing``: a bare ``host:port`` is tcp, any scheme of its comm registry — tcp, tls,
    ws, wss, inproc, ucx), so every address ``Client`` accepts is accepted here; on top of it a host-based
    scheme needs a host without whitespace and a port 1–65535 (Dask would only fail on connecting)."""
    if address is None:
        return
    from distributed.comm import registry
    from distributed.comm.addressing import parse_address, parse_host_port

    expected = "expected a Dask scheduler address such as 127.0.0.1:8786 or tcp://host:8786"
    try:
        scheme, location = parse_address(address, strict=False)
    except ValueError:
        raise UserError(f"--scheduler {address!r}: {expected}") from None
    if scheme not in registry.backends:
        raise UserError(f"--scheduler {address!r}: unknown scheme {scheme!r} (Dask knows "
                        f"{', '.join(sorted(registry.backends))}); {expected}")
    if scheme == "inproc":  # an in-process address names a process and a listener, not a host
        ok = bool(location) and not any(c.isspace() for c in location)
    else:
        try:
            host, port = parse_host_port(location)
        except ValueError:
            host, port = "", 0
        ok = bool(host) and not any(c.isspace() for c in host) and 0 < int(port) < 65536
    if not ok:
        raise UserError(f"--scheduler {address!r}: {expected}")


@contextlib.contextmanager
def dask_client(address: str | None, workers: int = 2) -> Iterator[Any]:
    """A connected ``distributed.Client``; closed (and the local cluster shut down) on the way out, Ctrl-C
    included. A scheduler that does not answer within :data:`CONNECT_TIMEOUT_S`: :class:`UserError`."""
    check_address(address)
    import dask
    from distributed import Client, LocalCluster

    # the evaluations are CPU-bound and single-threaded (the compiled loop, SymPy, flint): one thread per
    # worker process; no dashboard (a port the user did not ask for)
    with dask.config.set({"distributed.worker.daemon": False, "distributed.comm.timeouts.connect": "5s"}):
        if address is None:
            # the scheduler's HTTP endpoint moves to a free port when 8787 is taken (another cluster): not news
            warnings.filterwarnings("ignore", message="Port .* is already in use", category=UserWarning)
            # after a Ctrl-C the worker processes' semaphores are released by multiprocessing's resource
            # tracker, which says so on stderr; the tracker inherits this filter, so the interrupt stays one line
            quiet_tracker = "ignore::UserWarning:multiprocessing.resource_tracker"
            if quiet_tracker not in os.environ.get("PYTHONWARNINGS", ""):
                os.environ["PYTHONWARNINGS"] = ",".join(filter(None, [os.environ.get("PYTHONWARNINGS"),
                                                                      quiet_tracker]))
            cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None,
                                   silence_logs=logging.ERROR)
            try:
                client = Client(cluster)
            except BaseException:
                cluster.close()
                raise
        else:
            cluster = None
            try:
                client = Client(address, timeout=CONNECT_TIMEOUT_S)
            except (OSError, TimeoutError) as exc:
                raise UserError(f"--scheduler {address}: no Dask scheduler answers within {CONNECT_TIMEOUT_S:g} s "
                                f"({type(exc).__name__}); expected the address of a running `dask scheduler`"
                                ) from None
    try:
        yield client
    finally:
        with contextlib.suppress(Exception):
            client.close(timeout=5)
        if cluster is not None:
            with contextlib.suppress(Exception):
                cluster.close(timeout=5)


def n_slots(client: Any) -> int:
    """Tasks that can run at once (worker threads now known to the scheduler; at least 1)."""
    return max(1, sum(client.nthreads().values()))


def run_all(client: Any, fn: Callable[..., Any], calls: list[tuple[tuple, dict]],
            on_result: Callable[[int, Any], None]) -> None:
    """Submit ``fn(*args, **kwargs)`` for every call and hand each result to ``on_result(index, result)``
    as it arrives (any order)."""
    from distributed import as_completed

    futures = {client.submit(fn, *a, pure=False, **kw): k for k, (a, kw) in enumerate(calls)}
    for fut in as_completed(list(futures)):
        on_result(futures[fut], fut.result())
        fut.release()
