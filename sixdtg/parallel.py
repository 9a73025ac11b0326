"""Local process pools for the build stages, with BLAS threads pinned to 1 in every worker.

Without the pinning, two numpy workers on a 2-core machine run about 3x slower than one. The
variables are set in the parent's environment while the pool lives, so every spawned worker has
them before it imports numpy (the parent's own BLAS pool is already set up and is unaffected).
"""

from __future__ import annotations

import contextlib
import multiprocessing as mp
import os
import sys
from concurrent.futures import ProcessPoolExecutor, as_completed

from tqdm.auto import tqdm

PINNED = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}


@contextlib.contextmanager
def pinned_env():
    """Set ``PINNED`` (one BLAS/OpenMP thread) while worker processes start, so that they inherit it."""
    old = {k: os.environ.get(k) for k in PINNED}
    os.environ.update(PINNED)
    try:
        yield
    finally:
        for k, v in old.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


_LIMITS = []


def pin_blas_threads() -> None:
    """Limit this process's BLAS and OpenMP pools to one thread (threadpoolctl). A forked worker inherits
    the parent's pools, already set up before ``PINNED`` could apply; left alone, two workers of two
    BLAS threads each on two cores ran numpy's matrix products about 3x slower."""
    from threadpoolctl import threadpool_limits

    _LIMITS.append(threadpool_limits(1))


def progress_bar(total: int, desc: str, unit: str, enabled: bool):
    """A tqdm bar on stderr; off a terminal (logs, CI) it redraws at most every 10 s."""
    tty = sys.stderr.isatty()
    return tqdm(
        total=total, desc=desc, unit=unit, disable=not enabled, dynamic_ncols=True, mininterval=0.2 if tty else 10.0
    )


def run_tasks(
    fn,
    tasks: list,
    *,
    workers: int = 1,
    progress: bool = False,
    desc: str = "",
    unit: str = "task",
    start_method: str = "spawn",
):
    """Run ``fn(task)`` for every task; yields ``(task_index, result)`` as tasks finish.

    ``workers <= 1`` runs in this process. ``fn`` must be a module-level function (picklable).
    ``start_method`` "fork" starts workers in milliseconds, for short pure-numpy jobs (scoring); the
    build stages spawn, so that no GL or zarr thread state is inherited.
    """
    bar = progress_bar(len(tasks), desc, unit, progress)
    try:
        if workers <= 1 or len(tasks) <= 1:
            for i, t in enumerate(tasks):
                r = fn(t)
                bar.update(1)
                yield i, r
            return
        # Workers spawn lazily while tasks are submitted, so the environment stays pinned throughout.
        init = pin_blas_threads if start_method == "fork" else None  # spawned workers read PINNED at start
        with (
            pinned_env(),
            ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context(start_method), initializer=init) as pool,
        ):
            futs = {pool.submit(fn, t): i for i, t in enumerate(tasks)}
            for f in as_completed(futs):
                bar.update(1)
                yield futs[f], f.result()
    finally:
        bar.close()


def available_cores() -> int:
    """Cores this process may run on (its CPU affinity where the platform tells it)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


def check_workers(workers) -> int:
    """The worker count to use: an integer >= 1 (else ConfigError), capped at the available cores with a
    notice on stderr (more processes than cores only cost memory)."""
    from sixdtg.errors import ConfigError

    if isinstance(workers, bool) or not isinstance(workers, int):
        raise ConfigError(f"workers must be an integer >= 1, got {workers!r}")
    if workers < 1:
        raise ConfigError(f"workers must be >= 1, got {workers}")
    cores = available_cores()
    if workers > cores:
        print(f"note: --workers {workers} is more than the {cores} available cores; using {cores}", file=sys.stderr)
        return cores
    return workers


DASK_CONNECT_TIMEOUT = 10
"""Seconds to wait for a Dask scheduler before a build stops with an error."""


def run_dask(fn, tasks: list, address: str, progress: bool, desc: str = "shards") -> list:
    """Run per-shard tasks on an existing Dask cluster (the same module-level functions as the local pool);
    returns their results in completion order."""
    from sixdtg.errors import InputError, require

    distributed = require("distributed", "dask")
    try:
        client = distributed.Client(address, timeout=DASK_CONNECT_TIMEOUT)
    except (OSError, TimeoutError, ValueError, TypeError) as exc:
        raise InputError(
            f"cannot reach the Dask scheduler {address!r} within {DASK_CONNECT_TIMEOUT} s ({type(exc).__name__}: {exc})"
        ) from None
    with client:
        futs = client.map(fn, tasks, pure=False)
        out = []
        with progress_bar(len(futs), desc, "shard", progress) as bar:
            for f in distributed.as_completed(futs):
                out.append(f.result())
                bar.update(1)
    return out
