"""The same code path on a multi-process cluster: a Dask scheduler and two workers started as separate
processes (the ``dask`` CLI), a small ``tune`` through ``--scheduler``; one worker is killed mid-run and the run
still completes every candidate, none lost (issue 13)."""

from __future__ import annotations

import json
import os
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import pytest
from test_tune_cli import CERTIFIABLE, DURATION, ROOT

pytestmark = [pytest.mark.slow, pytest.mark.cli]

DASK = Path(sys.executable).with_name("dask")


def _start(args: list[str], log: Path) -> subprocess.Popen:
    return subprocess.Popen(args, stdout=log.open("wb"), stderr=subprocess.STDOUT, start_new_session=True)


def _stop(p: subprocess.Popen) -> None:
    """SIGKILL to the process group of ``p``: every process here is started in a session of its own
    (start_new_session), so the group is ``p`` and its children, never pytest's; and only while ``p`` has not
    been waited for, so that its id cannot have been handed to another process."""
    if p.poll() is None:
        os.killpg(p.pid, signal.SIGKILL)
    p.wait(timeout=30)


def _completed(db: Path) -> int:
    try:
        with sqlite3.connect(db, timeout=1) as c:
            return c.execute("select count(*) from trials where state = 'COMPLETE'").fetchone()[0]
    except sqlite3.Error:
        return 0


@pytest.mark.skipif(not DASK.exists(), reason="the dask CLI is installed with distributed")
def test_tune_through_a_scheduler_survives_a_killed_worker(tmp_path):
    spec = tmp_path / "spec.toml"
    spec.write_text((ROOT / "specs" / "reference.toml").read_text(encoding="utf-8") + CERTIFIABLE, encoding="utf-8")
    sched_file = tmp_path / "scheduler.json"
    procs = [_start([str(DASK), "scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
                     "--scheduler-file", str(sched_file)], tmp_path / "scheduler.log")]
    try:
        deadline = time.monotonic() + 60
        while not sched_file.exists() and time.monotonic() < deadline:
            time.sleep(0.2)
        address = json.loads(sched_file.read_text())["address"]
        workers = [_start([str(DASK), "worker", "--scheduler-file", str(sched_file), "--nworkers", "1",
                           "--nthreads", "1", "--no-dashboard"], tmp_path / f"worker{k}.log") for k in range(2)]
        procs += workers
        out = tmp_path / "tu"
        budget = 3
        run = subprocess.Popen([sys.executable, "-m", "mrm_codegen", "tune", "--spec", str(spec), "--budget",
                                str(budget), "--seeds", "1", "--duration", DURATION, "--scheduler", address,
                                "--out", str(out), "--quiet"], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                               start_new_session=True)  # _stop kills its group: its own, not pytest's
        procs.append(run)
        deadline = time.monotonic() + 300
        while _completed(out / "study.db") < 1 and run.poll() is None and time.monotonic() < deadline:
            time.sleep(0.5)
        assert run.poll() is None, run.communicate()  # still running: the kill lands mid-run
        _stop(workers[0])  # the tasks it held are re-assigned to the other worker
        stdout, stderr = run.communicate(timeout=600)
        assert run.returncode == 0, stderr.decode()
        rep = json.loads((out / "report.json").read_text())
        assert rep["candidates_evaluated"] == budget
        with sqlite3.connect(out / "study.db") as c:
            states = dict(c.execute("select state, count(*) from trials group by state").fetchall())
        assert states == {"COMPLETE": budget}, states  # nothing lost, nothing failed
        assert rep["best"]["spec"] == "best.toml" and (out / "best.toml").is_file()
    finally:
        for p in reversed(procs):
            _stop(p)
