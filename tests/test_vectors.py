"""planners.vectors.norm gives np.linalg.norm's value bit for bit on small float64 vectors."""

from __future__ import annotations

import numpy as np
import pytest

from planners.vectors import norm


@pytest.mark.parametrize("size", [2, 3, 4])
def test_norm_is_numpys_bit_for_bit(size):
    rng = np.random.default_rng(size)
    vectors = rng.normal(size=(20000, size)) * 10.0 ** rng.uniform(-4, 4, size=(20000, 1))
    assert all(norm(v) == float(np.linalg.norm(v)) for v in vectors)
    assert norm(np.zeros(size)) == 0.0
