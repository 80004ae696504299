"""The training scripts' own option handling (the training itself is far too long for a test)."""

from __future__ import annotations

import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("script", ["train_ppo.sh", "train_recipe.sh"])
def test_scripts_parse(script):
    subprocess.run(["bash", "-n", str(ROOT / "scripts" / script)], check=True)


@pytest.mark.parametrize(
    ("arguments", "message"),
    [(["--bogus"], "unknown option --bogus"), (["runs/x", "--seed"], "--seed needs a number")],
)
def test_train_ppo_refuses_bad_options_before_any_work(arguments, message):
    done = subprocess.run(
        ["bash", str(ROOT / "scripts" / "train_ppo.sh"), *arguments],
        capture_output=True,
        text=True,
        timeout=30,
    )
    assert done.returncode == 2
    assert message in done.stderr
