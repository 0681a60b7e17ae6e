"""Where the encounters run: inline, in a local process pool, or on a Dask cluster.

Each encounter is one task (:func:`~sepassured.montecarlo.encounter.run_encounter`, from
``(seed, index)`` alone), so the results are the same wherever and in whatever order they
run; they come back sorted by index. Dask: ``scheduler`` is the scheduler's address
(``pip install 'sepassured[dask]'``).
"""

from __future__ import annotations

import multiprocessing
import os
import uuid
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor, as_completed

from sepassured.errors import InputError
from sepassured.montecarlo.config import MonteCarloConfig
from sepassured.montecarlo.encounter import EncounterResult, run_encounter

Progress = Callable[[int, int], None]
"""(done, total) after each finished encounter."""


def _pool_context() -> multiprocessing.context.BaseContext:
    """Fork server with the simulator preloaded: each worker starts as a cheap fork of a
    clean, single-threaded process (forking the caller, which may run threads, is unsafe)."""
    if "forkserver" in multiprocessing.get_all_start_methods():
        ctx = multiprocessing.get_context("forkserver")
        ctx.set_forkserver_preload(["sepassured.montecarlo"])
        return ctx
    return multiprocessing.get_context("spawn")


def _run_local(
    config: MonteCarloConfig, workers: int, progress: Progress | None
) -> list[EncounterResult]:
    n = config.encounters
    if workers <= 1:
        out = []
        for i in range(n):
            out.append(run_encounter(config.seed, i, config))
            if progress:
                progress(i + 1, n)
        return out
    results: list[EncounterResult] = []
    with ProcessPoolExecutor(max_workers=workers, mp_context=_pool_context()) as pool:
        futures = [pool.submit(run_encounter, config.seed, i, config) for i in range(n)]
        for done, fut in enumerate(as_completed(futures), 1):
            results.append(fut.result())
            if progress:
                progress(done, n)
    return results


def _run_dask(
    config: MonteCarloConfig, scheduler: str, progress: Progress | None
) -> list[EncounterResult]:
    try:
        from dask.distributed import Client
        from dask.distributed import as_completed as dask_completed
    except ImportError as exc:
        raise InputError(
            "--scheduler", scheduler, "needs dask.distributed: pip install 'sepassured[dask]'"
        ) from exc
    n = config.encounters
    results: list[EncounterResult] = []
    try:
        client = Client(scheduler, timeout=30)  # type: ignore[no-untyped-call]
    except (OSError, TimeoutError) as exc:
        raise InputError("--scheduler", scheduler, f"cannot connect ({exc})") from exc
    run_id = uuid.uuid4().hex[:8]  # a fresh key per run: a shared scheduler may cache keys
    with client:
        futures = [
            client.submit(run_encounter, config.seed, i, config, key=f"mc-{run_id}-{i}", pure=False)
            for i in range(n)
        ]
        for done, fut in enumerate(dask_completed(futures), 1):  # type: ignore[no-untyped-call]
            results.append(fut.result())
            if progress:
                progress(done, n)
    return results


def run_montecarlo(
    config: MonteCarloConfig,
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    progress: Progress | None = None,
) -> list[EncounterResult]:
    """Every encounter of ``config``, sorted by index: on the Dask cluster at ``scheduler``
    if given, else in ``workers`` local processes (default: the CPU count; 1: inline)."""
    if scheduler:
        results = _run_dask(config, scheduler, progress)
    else:
        w = workers if workers is not None else (os.cpu_count() or 1)
        results = _run_local(config, min(w, config.encounters), progress)
    return sorted(results, key=lambda r: r.index)
