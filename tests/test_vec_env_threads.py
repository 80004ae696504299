"""BatchedVecEnv with one thread leaves the process's OpenMP thread count alone.

numba's OpenMP layer and torch share libgomp: ``numba.set_num_threads`` (and numba's pool
launch) set the calling thread's OpenMP count, which torch's MKL then reads. A one-thread
batched env that restored numba's count after each step put a training's policy forward
passes on two spinning OpenMP threads (two one-thread trainings side by side ran at about
a fifth of their speed).
"""

from __future__ import annotations

import numpy as np
import torch

from uav_nav_gym.env import UAVForestEnv
from uav_nav_gym.vec_env import BatchedVecEnv


def _step(threads: int, preset: str = "default") -> None:
    venv = BatchedVecEnv([lambda: UAVForestEnv(preset=preset)] * 3, threads=threads)
    venv.seed(0)
    venv.reset()
    for _ in range(3):
        venv.step(np.zeros((3, 4), dtype=np.float32))
    venv.close()


def test_one_thread_leaves_torch_on_its_thread_count():
    before = torch.get_num_threads()
    try:
        torch.set_num_threads(1)
        _step(threads=1)
        assert torch.get_num_threads() == 1
        _step(threads=1, preset="forest3d")
        assert torch.get_num_threads() == 1
    finally:
        torch.set_num_threads(before)
