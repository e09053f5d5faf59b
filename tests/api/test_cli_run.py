"""`unimo run`: the main job end to end in its own process (embedded defaults, Ray on this machine)."""

from __future__ import annotations

import os
import subprocess
import sys

from tests.conftest import REPO


def test_run_ends_with_the_funnel_the_reasons_and_the_dataset(tmp_path):
    prompts = tmp_path / "prompts.txt"
    prompts.write_text("moonwalk elegantly across the stage\nbreakdance on its head\n")
    env = {**os.environ, "UNIMO_HOME": str(tmp_path / "home"), "UNIMO_RAY_NUM_CPUS": "2", "PYTHONPATH": str(REPO)}
    result = subprocess.run(
        [sys.executable, "-m", "api.cli.main", "run", "--file", str(prompts), "--quick"],
        capture_output=True, text=True, env=env, cwd=REPO, timeout=300,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr[-2000:]
    bars = result.stderr.replace("\n", " ")
    assert "2/2" in bars and "passed 0, rejected 2, failed 0" in bars  # the last frame: final counts
    out = result.stdout
    assert "Gate funnel" in out and "generating" in out
    assert "Why the others did not pass" in out and "cannot play" in out
    assert "states: rejected 2" in out
    assert f"dataset: {tmp_path / 'home' / 'dataset'} (finished)" in out.replace("\n", "")
