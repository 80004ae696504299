"""An evaluation worker runs its libraries on one thread each (the workers fill the cores)."""

from __future__ import annotations

import multiprocessing
from concurrent.futures import ProcessPoolExecutor

from threadpoolctl import threadpool_info

from evaluation.worker import initialize_worker


def test_a_spawned_worker_runs_blas_on_one_thread():
    # numpy's OpenBLAS is loaded before the initializer runs, so the environment variables
    # alone leave it at one thread per core: the initializer must set it directly.
    context = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(1, mp_context=context, initializer=initialize_worker) as pool:
        libraries = pool.submit(threadpool_info).result(timeout=300)
    blas = [library["num_threads"] for library in libraries if library["user_api"] == "blas"]
    assert blas, "no BLAS library loaded in the worker"
    assert blas == [1] * len(blas)
