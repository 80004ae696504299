"""Norms of the pilots' small float64 vectors on Python floats.

``np.linalg.norm`` of a 2- or 3-vector costs about 2.5 us of dispatch; the pilots take
several a decision. :func:`norm` sums the squares in order and takes the square root,
which for float64 vectors of this size is what numpy computes, bit for bit
(``tests/test_vectors.py`` checks it on random vectors). Not for float32 input: numpy
then computes in single precision.
"""

from __future__ import annotations

import math

import numpy as np


def norm(vector: np.ndarray) -> float:
    """Euclidean norm of a float64 vector of 2 to 4 entries (``np.linalg.norm``'s value)."""
    total = 0.0
    for value in vector.tolist():
        total += value * value
    return math.sqrt(total)
