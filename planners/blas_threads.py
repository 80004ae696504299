"""One BLAS thread while a pilot decides: its linear algebra is tiny.

SciPy's SLSQP and numpy's small products call OpenBLAS, whose threads cost far more than
they save on these sizes (40x on the MPC's solve when both cores are busy, the threads
spinning against the other worker). :func:`one_blas_thread` sets every loaded BLAS to one
thread for the duration of a ``with`` block and restores what it found.

It does what ``threadpoolctl.ThreadpoolController().limit(limits=1, user_api="blas")``
does, through the same library controllers (found once per process: building a
controller scans the loaded libraries, about 4 ms), without the per-call filtering and
bookkeeping: about 15 us a block instead of 100 us, which the MPC pays every decision.
The results of a BLAS call do not depend on its thread count here (each output element
is computed by the same kernel either way; the MPC's decisions are bit-identical).
"""

from __future__ import annotations

import functools
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

from threadpoolctl import ThreadpoolController


@functools.cache
def _blas_libraries() -> tuple[Any, ...]:
    """The loaded BLAS libraries' threadpoolctl controllers (looked up once)."""
    return tuple(ThreadpoolController().select(user_api="blas").lib_controllers)


@contextmanager
def one_blas_thread() -> Iterator[None]:
    """Run the block with every loaded BLAS library at one thread, then restore each."""
    changed = []
    for library in _blas_libraries():
        threads = library.get_num_threads()
        if threads != 1:
            library.set_num_threads(1)
            changed.append((library, threads))
    try:
        yield
    finally:
        for library, threads in changed:
            library.set_num_threads(threads)
