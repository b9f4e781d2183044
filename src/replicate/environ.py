"""Process-environment helpers."""

from __future__ import annotations

import contextlib
import os
import sys
import threading
import time
from collections.abc import Iterator

from replicate.cpu import CODE_PATHS

__all__ = [
    "ONE_THREAD",
    "PARENT_POLL",
    "SIMULATION_ENVIRON",
    "exit_with_parent",
    "one_thread",
    "quiet_stdout",
    "set_one_thread",
    "simulation_processes",
    "temporary_environ",
]


@contextlib.contextmanager
def temporary_environ(**variables: str) -> Iterator[None]:
    """Set environment variables for the duration of a ``with`` block, then restore them."""
    old = {k: os.environ.get(k) for k in variables}
    os.environ.update(variables)
    try:
        yield
    finally:
        for key, value in old.items():
            if value is None:
                os.environ.pop(key, None)
            else:
                os.environ[key] = value


#: The variables that cap the BLAS / OpenMP thread pools of NumPy, SciPy and PyTorch.
ONE_THREAD = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}


def one_thread() -> contextlib.AbstractContextManager[None]:
    """One BLAS / OpenMP thread for processes started inside the block (spawned pool workers
    read it at start-up, so their results do not depend on the number of workers)."""
    return temporary_environ(**ONE_THREAD)


#: The environment of every process that simulates (a walk's or a grip bench's pool worker, a
#: study's Ray task): one BLAS / OpenMP thread and the AVX2 code paths of NumPy, OpenBLAS, ATen,
#: MKL and oneDNN on any CPU (:data:`replicate.cpu.CODE_PATHS` ``["avx2"]``, which every CPU of
#: the machine kind has). A walk is chaotic: the same run on AVX-512 and on AVX2 kernels diverges
#: (docs/reliability.md, "Two CPUs"); with these settings a study walked across machines (sessions
#: on either CPU, a cluster of both) is one code path, and each of its runs is the same walk when
#: it is walked again on any of them (MKL aside, whose EPYC path no setting reproduces on a Xeon).
SIMULATION_ENVIRON = {**ONE_THREAD, **CODE_PATHS["avx2"]}


def simulation_processes() -> contextlib.AbstractContextManager[None]:
    """:data:`SIMULATION_ENVIRON` for processes started inside the block (spawned pool workers
    read it when NumPy and PyTorch load: the walks' and the grip bench's pools)."""
    return temporary_environ(**SIMULATION_ENVIRON)


def set_one_thread() -> None:
    """One BLAS / OpenMP thread for this process: call before NumPy is imported (benchmarks)."""
    os.environ.update(ONE_THREAD)


#: How often a pool worker checks that its parent is alive [s].
PARENT_POLL = 0.5


def exit_with_parent(poll: float = PARENT_POLL) -> None:
    """Make this process end when its parent dies: a pool ``initializer``.

    A daemon thread compares ``os.getppid()`` with the parent's PID every ``poll`` seconds; once
    the parent is gone (the worker was re-parented, e.g. after a SIGKILL of the parent, which
    runs no clean-up) it calls ``os._exit(1)``, so that no orphan worker goes on writing files.
    Writes that were under way are left as temporary files, never as a partial final file (the
    project writes to a temporary name, then renames it). POSIX; elsewhere the thread asks
    :func:`multiprocessing.parent_process` whether the parent is alive.
    """
    import multiprocessing

    parent = multiprocessing.parent_process()
    # The PID multiprocessing started us from (so that a parent dead before this runs counts).
    original = parent.pid if parent is not None and parent.pid else os.getppid()

    def gone() -> bool:
        if os.name == "posix":  # re-parented to init (or a subreaper) once the parent died
            return os.getppid() != original
        return parent is not None and not parent.is_alive()

    def watch() -> None:
        while not gone():
            time.sleep(poll)
        os._exit(1)

    threading.Thread(target=watch, name="exit-with-parent", daemon=True).start()


@contextlib.contextmanager
def quiet_stdout(stderr: bool = False) -> Iterator[None]:
    """Silence C-level stdout (and with ``stderr``, stderr) for the duration: PyBullet's banner
    on import (on stderr), its URDF importer listing every merged link (on stdout)."""
    streams = [sys.stdout, sys.stderr] if stderr else [sys.stdout]
    fds = []
    for stream in streams:
        stream.flush()
        try:
            fds.append(stream.fileno())
        except (AttributeError, OSError, ValueError):  # no real stream (a notebook kernel)
            continue
    saved = [os.dup(fd) for fd in fds]
    with open(os.devnull, "w") as devnull:
        for fd in fds:
            os.dup2(devnull.fileno(), fd)
        try:
            yield
        finally:
            for stream in streams:
                stream.flush()
            for fd, copy in zip(fds, saved, strict=True):
                os.dup2(copy, fd)
                os.close(copy)
