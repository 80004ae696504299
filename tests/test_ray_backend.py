"""``evaluate.py --backend ray``: the process backend's rows, faults, Ctrl-C and --resume.

The reference for every Ray run is the default process backend flying the same plan: the
rows must be equal bit for bit except the wall-clock ``compute_*`` columns. The Ray tests
are skipped where Ray is not installed (``pip install -e ".[ray]"``); CI installs it.
Each Ray run is the CLI's own (a local instance of 2 CPUs, or a test cluster through
``--address``), and every test checks that Ray is shut down afterwards.
"""

from __future__ import annotations

import csv
import sys
from collections import Counter
from pathlib import Path

import pytest

from evaluation.cli import main
from evaluation.store import COLUMNS, COMPUTE_COLUMNS, EpisodeLog

TESTS = Path(__file__).resolve().parent
# A seeded preset and a fixed forest, the APF and the PPO (whose model each worker
# loads once): 2 x (4 + 1) = 10 episodes.
PLAN = ["--planners", "apf,ppo", "--preset", "default,paper", "--episodes", "4"]
KEPT = [c for c in COLUMNS if c not in COMPUTE_COLUMNS]


def evaluate(out: Path, *extra: str, plan: list[str] = PLAN) -> int:
    return main([*plan, "--out", str(out), "--no-figures", "--workers", "2", *extra])


def read_rows(out: Path) -> list[dict[str, str]]:
    with (out / "episodes.csv").open(newline="") as handle:
        reader = csv.DictReader(handle)
        assert tuple(reader.fieldnames or ()) == COLUMNS
        return list(reader)


def reproducible(rows: list[dict[str, str]]) -> list[tuple[str, ...]]:
    """Each row's text without the wall-clock columns, in file order."""
    return [tuple(row[c] for c in KEPT) for row in rows]


def key(row: dict[str, str]) -> tuple[str, str, str]:
    return (row["planner"], row["seed"], row["cell"])


@pytest.fixture
def ray():
    """The ray module (the test is skipped without it); checks the CLI shut Ray down."""
    module = pytest.importorskip("ray")
    yield module
    initialized = module.is_initialized()
    module.shutdown()
    assert not initialized, "the run left this process connected to Ray"


@pytest.fixture(scope="module")
def process_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The reference: the default process backend on PLAN."""
    out = tmp_path_factory.mktemp("process")
    assert evaluate(out, "--backend", "process") == 0
    return out


def test_ray_rows_equal_the_process_backend_bit_for_bit(ray, process_run, tmp_path) -> None:
    assert evaluate(tmp_path, "--backend", "ray") == 0
    expected, got = read_rows(process_run), read_rows(tmp_path)
    assert len(expected) == 10 and not any(row["error"] for row in expected)
    assert reproducible(got) == reproducible(expected)
    # The figures' trajectories are written by the parent whichever backend flew them.
    names = sorted(p.name for p in (tmp_path / "trajectories").glob("*.npz"))
    assert names == sorted(p.name for p in (process_run / "trajectories").glob("*.npz"))
    assert len(names) == 4  # the first seed of each preset, per planner


def test_a_killed_worker_is_retried_and_its_episode_recorded_once(
    ray, process_run, tmp_path, monkeypatch
) -> None:
    """On a test cluster joined through --address: one worker SIGKILLs itself mid-episode
    (evaluation_policies.DyingPilot); a raising pilot errors in every episode."""
    from ray.cluster_utils import Cluster

    marker = tmp_path / "died"
    # Read by the workers, which inherit the environment of the cluster started below.
    monkeypatch.setenv("UAV_NAV_GYM_TEST_DYING_MARKER", str(marker))
    monkeypatch.syspath_prepend(str(TESTS))  # where --policy finds evaluation_policies
    cluster = Cluster(initialize_head=True, head_node_args={"num_cpus": 2})
    try:
        status = evaluate(
            tmp_path / "out",
            "--backend",
            "ray",
            "--address",
            cluster.address,
            "--policy",
            "dying=evaluation_policies:DyingPilot",
            "--policy",
            "raising=evaluation_policies:RaisingPilot",
            plan=["--planners", "apf", "--preset", "default", "--episodes", "2"],
        )
    finally:
        cluster.shutdown()
    assert status == 0
    assert marker.is_file() and int(marker.read_text()) > 0  # a worker did die
    rows = read_rows(tmp_path / "out")
    counts = Counter(key(row) for row in rows)
    assert sorted(counts) == sorted(
        (planner, str(seed), "default")
        for planner in ("apf", "dying", "raising")
        for seed in (2_000_000, 2_000_001)
    )
    assert set(counts.values()) == {1}  # nothing lost, nothing twice
    by_key = {key(row): row for row in rows}
    reference = {key(row): row for row in read_rows(process_run)}
    for seed in ("2000000", "2000001"):
        # The retried episode flew from the start: it equals the APF's uninterrupted one.
        dying, apf = by_key[("dying", seed, "default")], reference[("apf", seed, "default")]
        assert dying["error"] == ""
        assert [dying[c] for c in KEPT[1:]] == [apf[c] for c in KEPT[1:]]
        assert reproducible([by_key[("apf", seed, "default")]]) == reproducible([apf])
        raising = by_key[("raising", seed, "default")]
        assert "RuntimeError: deliberate failure at step 5" in raising["error"]
        assert raising["success"] == "False" and raising["motion_time"] == ""


def test_an_interrupted_ray_run_leaves_a_csv_that_resume_completes(
    ray, process_run, tmp_path, monkeypatch
) -> None:
    """Ctrl-C after the second row; then --resume, on the process backend, flies exactly
    the missing episodes.

    The interrupt is the KeyboardInterrupt that Python's SIGINT handler raises in the main
    thread, raised right there: a real signal (``signal.raise_signal``) was not always
    turned into one on a loaded machine (seen once in CI, under xdist), which made the
    test's outcome depend on timing rather than on the CSV handling it checks."""
    append = EpisodeLog.append
    written: list[int] = []

    def append_then_interrupt(self: EpisodeLog, row: dict) -> None:
        append(self, row)
        written.append(1)
        if len(written) == 2:
            raise KeyboardInterrupt

    monkeypatch.setattr(EpisodeLog, "append", append_then_interrupt)
    assert evaluate(tmp_path, "--backend", "ray") == 130
    monkeypatch.setattr(EpisodeLog, "append", append)
    kept = read_rows(tmp_path)
    assert len(kept) == 2 and len({key(row) for row in kept}) == 2
    assert evaluate(tmp_path, "--backend", "process", "--resume") == 0
    rows = read_rows(tmp_path)
    assert reproducible(rows) == reproducible(read_rows(process_run))
    # The two rows flown before the interruption were kept, not flown again.
    assert {tuple(r.values()) for r in kept} <= {tuple(r.values()) for r in rows}


def test_backend_ray_without_ray_says_how_to_install(monkeypatch, tmp_path, capsys) -> None:
    monkeypatch.setitem(sys.modules, "ray", None)  # `import ray` now fails, as if absent
    with pytest.raises(SystemExit) as exit_info:
        evaluate(tmp_path, "--backend", "ray")
    assert exit_info.value.code == 2
    assert 'pip install -e ".[ray]"' in capsys.readouterr().err
    from evaluation.ray_backend import require_ray

    with pytest.raises(ImportError, match=r"pip install -e \"\.\[ray\]\""):
        require_ray()


def test_address_without_the_ray_backend_is_refused(tmp_path, capsys) -> None:
    with pytest.raises(SystemExit) as exit_info:
        evaluate(tmp_path, "--address", "auto")
    assert exit_info.value.code == 2
    assert "--address auto needs --backend ray" in capsys.readouterr().err
