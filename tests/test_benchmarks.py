"""The benchmarks: their numpy baseline casters against the compiled one, and smoke runs of
each benchmark script on a tiny size (nothing is timed or compared with a time)."""

from __future__ import annotations

import importlib
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from uav_nav_gym.sensors import cast_rays

ROOT = Path(__file__).resolve().parents[1]
BENCHMARKS = ROOT / "benchmarks"
sys.path.insert(0, str(BENCHMARKS))

from _reference_lidar import reference_cast  # noqa: E402


def _forest_scene(rng: np.random.Generator, n_trees: int):
    """Trunks over a 30 x 16 m strip and an origin outside all of them, at 0.2-4 m."""
    trees = np.column_stack(
        [
            rng.uniform(0, 30, n_trees),
            rng.uniform(-8, 8, n_trees),
            rng.uniform(0.1, 0.6, n_trees),
            rng.uniform(0.3, 4.0, n_trees),
        ]
    )
    while True:
        origin = np.array([rng.uniform(0, 30), rng.uniform(-8, 8), rng.uniform(0.2, 4.0)])
        radial = np.hypot(origin[0] - trees[:, 0], origin[1] - trees[:, 1])
        if not np.any((radial <= trees[:, 2] + 1e-3) & (origin[2] <= trees[:, 3] + 1e-3)):
            return trees, origin


@pytest.mark.parametrize("cull", [True, False], ids=["culled", "all trunks"])
def test_numpy_casters_give_the_compiled_casters_ranges(cull: bool) -> None:
    rng = np.random.default_rng(7)
    hits = dropped = 0
    for _ in range(40):
        trees, origin = _forest_scene(rng, int(rng.integers(0, 200)))
        directions = rng.normal(size=(600, 3))
        directions[:200, 2] *= 0.05  # many nearly level rays, where trunk sides matter
        directions /= np.linalg.norm(directions, axis=1, keepdims=True)
        max_range = rng.uniform(1.0, 6.0)
        expected, expected_hit = cast_rays(origin, directions, trees, max_range)
        ranges, hit = reference_cast(origin, directions, trees, max_range, cull=cull)
        np.testing.assert_array_equal(hit, expected_hit)
        np.testing.assert_allclose(ranges, expected, rtol=0, atol=1e-6)
        hits += int(hit.sum())
        reach = max_range + trees[:, 2]
        dropped += int(np.sum(np.hypot(*(origin[:2] - trees[:, :2]).T) > reach))
    assert hits > 2000  # the scenes return from trunks and the ground
    assert dropped > 1000  # and culling has trunks to drop


def _main(capsys: pytest.CaptureFixture[str], module: str, *args: str) -> str:
    """Run a benchmark's ``main(argv)`` in this process; its stdout."""
    importlib.import_module(module).main(list(args))
    return capsys.readouterr().out


def _run(script: str, *args: str) -> str:
    """Run a benchmark script in its own process, from the checkout under test; its
    stdout (for bench_mpc_solver, which reads its arguments when imported)."""
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    completed = subprocess.run(
        [sys.executable, str(BENCHMARKS / script), *args],
        capture_output=True,
        text=True,
        env=env,
        cwd=ROOT,
        timeout=600,
    )
    assert completed.returncode == 0, completed.stderr[-3000:]
    return completed.stdout


LADDER_ROWS = (
    "(1) finite diff., cold, minimize",
    "(2) finite diff., warm, minimize",
    "(3) analytic, warm, minimize",
    "(4) analytic, warm, lean driver",
)


def test_bench_mpc_prints_the_ladder(capsys) -> None:
    out = _main(capsys, "bench_mpc", "--max-steps", "12", "--every", "4", "--repeats", "1")
    for row in ("decision (map + JPS + SLSQP + control)", *LADDER_ROWS):
        assert row in out
    assert "over (1) finite differences + cold start + scipy.optimize.minimize" in out


def test_bench_safe_speed_prints_both_variants() -> None:
    out = _run("bench_safe_speed.py", "--seeds", "1000", "--rounds", "1", "--max-steps", "15")
    assert "MPC, safe speed (this checkout)" in out
    assert "MPC, safe_speed=False (this checkout)" in out
    assert "the safe speed alone" in out


def test_bench_mpc_solver_prints_the_ladder() -> None:
    out = _run("bench_mpc_solver.py", "--steps", "6", "--fd-every", "2", "--repeats", "1")
    for row in LADDER_ROWS:
        assert row in out
    assert "warm start" in out and "lean driver" in out


def test_bench_lidar_runs_both_numpy_casters(capsys) -> None:
    out = _main(
        capsys, "bench_lidar", "--scans", "40", "--reference-scans", "5", "--presets", "sparse"
    )
    assert "np culled med us" in out and "np all med us" in out
    assert out.splitlines()[1].startswith("sparse")


def test_bench_env_reports_both_workloads(capsys) -> None:
    out = _main(
        capsys,
        "bench_env",
        "--steps",
        "300",
        "--blocks",
        "2",
        "--vector-steps",
        "3",
        "--vector-envs",
        "2",
        "--presets",
        "sparse",
        "--world3d-steps",
        "50",
        "--world3d-rounds",
        "1",
    )
    lines = out.splitlines()
    assert lines[1].split()[:2] == ["sparse", "gentle"]
    assert "UAVForest3D-v0" in out and "target >= 50%" in out
    assert lines[2].split()[:2] == ["sparse", "sample"]
    # action_space.sample() flies into something within 300 steps, repeatedly.
    assert int(lines[2].split()[-2]) >= 2  # episodes, then their mean length
    # The vectorised table: each preset, then the 3D world batched as well.
    header = next(i for i, line in enumerate(lines) if "BatchedVecEnv steps/s" in line)
    assert [line.split()[0] for line in lines[header + 1 : header + 3]] == ["sparse", "forest3d"]


def test_bench_world3d_times_and_counts_the_forests(capsys) -> None:
    out = _main(capsys, "bench_world3d", "--seeds", "2")
    lines = out.splitlines()
    assert lines[2].startswith("with the route check") and lines[3].startswith("without")
    for row in ("start's altitude", "any one altitude", "column projection"):
        assert row in out
    assert "draws per forest" in lines[-1]


def test_bench_optimal_path3d_compares_with_the_exact_2d_d_star(capsys) -> None:
    out = _main(capsys, "bench_optimal_path3d", "--seeds", "5", "--forests3d", "0")
    row = out.splitlines()[2].split()
    exact, found = float(row[1]), float(row[2])
    assert exact - 1e-6 <= found <= exact * 1.005
    assert float(row[6]) == pytest.approx(float(row[5]), abs=1e-4)  # the narrowest gaps
    assert "target: within 0.5%" in out.splitlines()[-1]
