"""Sharded generators in worker processes, so that one `v2c data ...` command uses every core.

Both data generators (``synth.gnet_scenes.generate_dataset``, ``synth.demos.generate_demos``)
take ``shard = (i, n)`` and render items i, i + n, i + 2n, ... (each item depends only on the
seed and its index), so shards together write exactly the files of one run. ``run_workers``
runs a function once per worker, each call with its own arguments, in a fresh (spawned: Drake's
renderer and torch are not fork-safe) process. The demonstrations split a shard among k workers
with ``worker_shards`` (worker w taking (i + n w, n k)); the GNet images, which share a scene
per batch of 50, split it into runs of consecutive images (``contiguous_parts``).

The workers render with Mesa's llvmpipe in their own thread (``LP_NUM_THREADS=0`` unless the
caller's environment sets it): one worker per core already keeps every core busy, and
llvmpipe's raster threads on top only contend with the other workers. The pixels are the same
(checked on a demonstration clip and six GNet images, byte for byte), and `v2c data demos` went
from 1.84 to 1.97 clips/s with it.
"""

from __future__ import annotations

import concurrent.futures
import multiprocessing
import os
from typing import Callable

from v2c_drake.errors import InputError


def default_workers() -> int:
    """One worker per CPU core (the cores this process may use)."""
    return max(1, len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1)


def parse_shard(text: str | None) -> tuple[int, int]:
    """``--shard i/n`` (0 <= i < n) -> (i, n); None -> (0, 1). InputError otherwise."""
    if text is None:
        return 0, 1
    try:
        i, n = (int(v) for v in text.split("/"))
    except ValueError:
        raise InputError(f"--shard {text!r}: expected i/n with 0 <= i < n, e.g. 0/2") from None
    if not (n >= 1 and 0 <= i < n):
        raise InputError(f"--shard {text!r}: expected i/n with 0 <= i < n, e.g. 0/2")
    return i, n


def check_workers(workers: int | None) -> int:
    """``--workers`` -> a worker count: None -> one per core; InputError below 1."""
    if workers is None:
        return default_workers()
    if workers < 1:
        raise InputError(f"--workers must be >= 1, got {workers}")
    return workers


def worker_shards(shard: tuple[int, int], workers: int) -> list[tuple[int, int]]:
    """Shard (i, n) split into ``workers`` shards that together cover the same items."""
    i, n = shard
    if workers < 1:
        raise ValueError(f"workers must be >= 1, got {workers}")
    return [(i + n * w, n * workers) for w in range(workers)]


def contiguous_parts(indices: list[int], parts: int) -> list[list[int]]:
    """``indices`` (ascending) cut into at most ``parts`` non-empty runs of consecutive entries,
    their lengths differing by at most one. A GNet data worker given a run builds each batch's
    scene once; a batch cut between two runs is built by both."""
    size, extra = divmod(len(indices), parts)
    runs, start = [], 0
    for k in range(parts):
        end = start + size + (k < extra)
        if end > start:
            runs.append(indices[start:end])
        start = end
    return runs


def _render_in_one_thread() -> None:
    """Worker initializer: llvmpipe rasterises in the rendering thread (see the module docstring)."""
    os.environ.setdefault("LP_NUM_THREADS", "0")


def run_workers(function: Callable, per_worker: list[dict], **common) -> list:
    """``function(**per_worker[k], progress=(k == 0), **common)`` for each k in its own process;
    their results in order. The first worker shows its progress bar."""
    context = multiprocessing.get_context("spawn")
    progress = common.pop("progress", True)
    with concurrent.futures.ProcessPoolExecutor(len(per_worker), mp_context=context,
                                                initializer=_render_in_one_thread) as pool:
        futures = [pool.submit(function, **own, progress=progress and k == 0, **common)
                   for k, own in enumerate(per_worker)]
        return [f.result() for f in futures]
