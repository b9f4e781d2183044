"""Reliability: pool workers never outlive a killed parent (no orphan goes on writing files)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

pytestmark = pytest.mark.skipif(sys.platform != "linux", reason="reads /proc (Linux)")

#: The parent: the dataset's pool (``replicate.dataset._pool``, spawned workers with the
#: ``environ.exit_with_parent`` initializer, as the platform experiment's pool), two long tasks
#: that first write their worker's PID.
PARENT = """
import os, sys, time
from pathlib import Path


def task(folder):
    Path(folder, f"{os.getpid()}.pid").write_text(str(os.getpid()))
    time.sleep(60)


if __name__ == "__main__":
    from replicate.dataset import _pool

    pool = _pool(2)
    for _ in range(2):
        pool.submit(task, sys.argv[1])
    time.sleep(120)
"""


def _alive(pid: int) -> bool:
    """Whether ``pid`` runs (a zombie, dead but not yet reaped by its new parent, does not)."""
    try:
        status = Path(f"/proc/{pid}/status").read_text()
    except (FileNotFoundError, ProcessLookupError):
        return False
    state = next(line for line in status.splitlines() if line.startswith("State:"))
    return "Z" not in state.split()[1]


def test_pool_workers_exit_when_their_parent_is_killed(tmp_path):
    script = tmp_path / "parent.py"
    script.write_text(textwrap.dedent(PARENT))
    pids = tmp_path / "pids"
    pids.mkdir()
    parent = subprocess.Popen([sys.executable, str(script), str(pids)], cwd=tmp_path)
    workers: list[int] = []
    try:
        deadline = time.monotonic() + 30.0
        while len(list(pids.glob("*.pid"))) < 2:
            assert parent.poll() is None, f"the parent exited early ({parent.returncode})"
            assert time.monotonic() < deadline, "the pool's workers never started their tasks"
            time.sleep(0.1)
        time.sleep(0.2)  # both PID files written whole
        workers = [int(p.read_text()) for p in pids.glob("*.pid")]
        assert all(_alive(pid) for pid in workers)
        parent.send_signal(signal.SIGKILL)  # no clean-up runs in the parent
        parent.wait(timeout=10)
        deadline = time.monotonic() + 5.0
        while any(_alive(pid) for pid in workers) and time.monotonic() < deadline:
            time.sleep(0.1)
        orphans = [pid for pid in workers if _alive(pid)]
        assert not orphans, f"workers {orphans} outlived their killed parent"
    finally:
        if parent.poll() is None:
            parent.kill()
            parent.wait(timeout=10)
        for pid in workers:  # the test's own processes, should the assertion have failed
            if _alive(pid):
                os.kill(pid, signal.SIGKILL)
