"""planners.blas_threads: one BLAS thread inside the block, the previous count after."""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import pytest
from threadpoolctl import ThreadpoolController

from planners.blas_threads import one_blas_thread


def _blas_threads() -> list[int]:
    return [info["num_threads"] for info in ThreadpoolController().select(user_api="blas").info()]


@pytest.fixture
def two_blas_threads() -> Iterator[list[int]]:
    """Every loaded BLAS at two threads for the test; yields the counts (restored after)."""
    controller = ThreadpoolController()
    if not controller.select(user_api="blas").lib_controllers:
        pytest.skip("no BLAS library loaded")
    with controller.limit(limits=2, user_api="blas"):
        yield _blas_threads()


def test_one_thread_inside_and_the_previous_count_restored(two_blas_threads):
    with one_blas_thread():
        assert _blas_threads() == [1] * len(two_blas_threads)
        np.ones((50, 50)) @ np.ones((50, 50))  # BLAS still works
    assert _blas_threads() == two_blas_threads


def test_restored_when_the_block_raises(two_blas_threads):
    with pytest.raises(RuntimeError), one_blas_thread():
        raise RuntimeError("inside")
    assert _blas_threads() == two_blas_threads
