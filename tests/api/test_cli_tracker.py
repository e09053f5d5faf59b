"""``unimo tracker train``: the universal tracker's recipe from the command line, resumable, settings checked."""

from __future__ import annotations

import json

from typer.testing import CliRunner

from api.cli.main import app
from pipeline.tracking.universal_weights import UniversalWeights

runner = CliRunner()


def test_unknown_recipe_settings_are_refused(tmp_path):
    settings = tmp_path / "universal.json"
    settings.write_text(json.dumps({"corpus": {"programmes": 10}}))
    result = runner.invoke(app, ["tracker", "train", "--settings", str(settings), "--state", str(tmp_path / "s.pt")])
    assert result.exit_code == 2 and "programmes" in result.output
    assert not (tmp_path / "s.pt").exists()


def test_a_tiny_run_trains_and_exports_and_keeps_its_corpus_beside_its_state(tmp_path):
    settings = tmp_path / "universal.json"
    settings.write_text(json.dumps({"held_out": {"programs": 1, "seed": 9}, "eval_interval": 1}))
    args = ["tracker", "train", "--settings", str(settings), "--programs", "2", "--worlds", "4", "--iterations", "1",
            "--state", str(tmp_path / "state.pt"), "-o", str(tmp_path / "universal.pt"), "--device", "cpu",
            "--curve", str(tmp_path / "curve.json")]  # fmt: skip
    result = runner.invoke(app, args)
    assert result.exit_code == 0, result.output
    assert "done" in result.output and "iteration 1:" in result.output
    assert [p["iteration"] for p in json.loads((tmp_path / "curve.json").read_text())] == [0, 1]
    assert UniversalWeights.load(tmp_path / "universal.pt").recipe["trained"]["iterations"] == 1
    assert len(list(tmp_path.glob("corpus-*.pkl"))) == 2  # the corpus and the held-out programs, for the next call
