"""Sharded generators in worker processes, so that one `v2c data ...` command uses every core.

Both data generators (``apps.gnet_data.generate_dataset``, ``apps.demo_data.generate_demos``)
take ``shard = (i, n)`` and render items i, i + n, i + 2n, ... (each item depends only on the
seed and its index), so shards together write exactly the files of one run. ``run_workers``
runs a function once per worker, each call with its own arguments, in a fresh (spawned: Drake's
renderer and torch are not fork-safe) process of a ``worker_pool`` (which the grasp trials also
use, one trial a task). The demonstrations split a shard among k workers
with ``worker_shards`` (worker w taking (i + n w, n k)); the GNet images, which share a scene
per batch of 50, split it into runs of consecutive images (``contiguous_parts``).

The workers render with Mesa's llvmpipe in their own thread (``LP_NUM_THREADS=0`` unless the
caller's environment sets it): one worker per core already keeps every core busy, and
llvmpipe's raster threads on top only contend with the other workers. The pixels are the same
either way (a demonstration clip and six GNet images, byte for byte); `v2c data demos` renders
1.97 clips/s so, 1.84 with llvmpipe's threads.

Workers die with their parent: each asks the kernel for SIGTERM when the process that started it
ends (``PR_SET_PDEATHSIG``), so a killed `v2c data ...` leaves no orphan rendering on. SIGTERM
removes the temporary file of a write in progress (``io.remove_unfinished``: nothing is left
half-written), silences the worker's stderr and ends it through ``SystemExit``. Workers ignore SIGINT: a Ctrl-C reaches the parent, which stops them and
prints one line (the CLI), instead of every worker printing its own traceback.
"""

from __future__ import annotations

import contextlib
import ctypes
import multiprocessing
import multiprocessing.pool
import os
import signal
import sys
from collections.abc import Callable, Iterator

from v2c_drake import io
from v2c_drake.errors import InputError


def default_workers() -> int:
    """One worker per CPU core (the cores this process may use)."""
    return max(1, len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1)


_SHARD = ("expected i/n, whole numbers with 0 <= i < n: part i of the work cut into n parts "
          "(items i, i+n, i+2n, ...), e.g. 0/2 and 1/2 for two machines")


def parse_shard(text: str | None) -> tuple[int, int]:
    """``--shard i/n`` (0 <= i < n) -> (i, n); None -> (0, 1). InputError otherwise."""
    if text is None:
        return 0, 1
    try:
        i, n = (int(v) for v in text.split("/"))
    except ValueError:
        raise InputError(f"--shard {text!r}: {_SHARD}") from None
    if not (n >= 1 and 0 <= i < n):
        raise InputError(f"--shard {text!r}: {_SHARD}")
    return i, n


MAX_WORKERS_PER_CORE = 4  # more processes only contend for the cores and the memory


def check_workers(workers: int | None) -> int:
    """``--workers`` -> a worker count: None -> one per core; InputError below 1 or above
    ``MAX_WORKERS_PER_CORE`` per core (each worker holds its own renderer and networks)."""
    if workers is None:
        return default_workers()
    if workers < 1:
        raise InputError(f"--workers must be >= 1, got {workers}")
    most = MAX_WORKERS_PER_CORE * default_workers()
    if workers > most:
        raise InputError(f"--workers {workers}: at most {most} on this machine ({MAX_WORKERS_PER_CORE} "
                         f"per core; more only contend for the cores and the memory)")
    return workers


def worker_shards(shard: tuple[int, int], workers: int) -> list[tuple[int, int]]:
    """Shard (i, n) split into ``workers`` shards that together cover the same items."""
    i, n = shard
    if workers < 1:
        raise ValueError(f"workers must be >= 1, got {workers}")
    return [(i + n * w, n * workers) for w in range(workers)]


def contiguous_parts(indices, parts: int) -> list:
    """``indices`` (ascending; a list or an array) cut into at most ``parts`` non-empty runs of
    consecutive entries (slices of it), their lengths differing by at most one. A GNet data
    worker given a run builds each batch's scene once; a batch cut between two runs is built by
    both."""
    size, extra = divmod(len(indices), parts)
    runs, start = [], 0
    for k in range(parts):
        end = start + size + (k < extra)
        if end > start:
            runs.append(indices[start:end])
        start = end
    return runs


PR_SET_PDEATHSIG = 1  # prctl(2): the signal this process gets when its parent ends


def _exit_on_sigterm(signum, frame) -> None:
    """End a worker that its parent stops: its unfinished files are removed (``io.atomic_path``
    records them: the SystemExit that unwinds the worker may land where no ``finally`` removes
    them). The worker's stderr goes to /dev/null first: a worker stopped in the middle of an
    import (pydrake wraps the SystemExit in an ImportError, which multiprocessing prints) has
    nothing to tell the user, whose one line comes from the parent."""
    io.remove_unfinished()
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, sys.stderr.fileno())
    os.close(devnull)
    sys.exit(128 + signum)


def _start_worker(parent: int) -> None:
    """Worker initializer: llvmpipe rasterises in the rendering thread (see the module
    docstring), SIGINT is left to the parent, and the worker ends when the parent does."""
    os.environ.setdefault("LP_NUM_THREADS", "0")
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, _exit_on_sigterm)
    libc = ctypes.CDLL(None, use_errno=True)
    if libc.prctl(PR_SET_PDEATHSIG, signal.SIGTERM, 0, 0, 0) != 0:
        raise OSError(ctypes.get_errno(), "prctl(PR_SET_PDEATHSIG) failed")
    if os.getppid() != parent:  # the parent ended before the request was made
        os._exit(1)


@contextlib.contextmanager
def worker_pool(workers: int) -> Iterator[multiprocessing.pool.Pool]:
    """A pool of ``workers`` fresh (spawned) processes that die with this one (see the module
    docstring). Leaving the block normally waits for the work handed out; an exception or
    Ctrl-C stops every worker at once."""
    pool = multiprocessing.get_context("spawn").Pool(workers, initializer=_start_worker,
                                                     initargs=(os.getpid(),))
    try:
        yield pool
        pool.close()
        pool.join()
    finally:
        pool.terminate()  # a no-op after close() and join(); otherwise it stops the workers now


def run_workers(function: Callable, per_worker: list[dict], **common) -> list:
    """``function(**per_worker[k], progress=(k == 0), **common)`` for each k in its own process;
    their results in order. The first worker shows its progress bar. An exception in a worker
    is raised here."""
    progress = common.pop("progress", True)
    with worker_pool(len(per_worker)) as pool:
        pending = [pool.apply_async(function, kwds={**own, "progress": progress and k == 0, **common})
                   for k, own in enumerate(per_worker)]
        return [p.get() for p in pending]
