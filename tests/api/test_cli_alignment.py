"""`unimo alignment make-data`, `train` (on several corpora, from another recogniser) and `recognise` as a user
chains them; what cannot be used is refused with a clear error."""

from __future__ import annotations

from typer.testing import CliRunner

from api.cli.main import app
from pipeline.alignment.recogniser import Recogniser

runner = CliRunner()


def said(result) -> str:
    return " ".join(result.output.split())  # the console wraps long lines


def test_make_data_train_on_two_corpora_from_the_builtin_recogniser_and_recognise(tmp_path):
    first, second, model = tmp_path / "first", tmp_path / "second", tmp_path / "model"
    for folder, seed in ((first, "1"), (second, "2")):
        made = runner.invoke(app, ["alignment", "make-data", "-o", str(folder), "--clips", "4", "--seed", seed,
                                   "--workers", "1"])  # fmt: skip
        assert made.exit_code == 0, made.output
    from pipeline.alignment.weights import DEFAULT_RECOGNISER

    trained = runner.invoke(
        app,
        ["alignment", "train", "--data", str(first), "--data", str(second), "-o", str(model), "--steps", "2",
         "--batch", "4", "--init", str(DEFAULT_RECOGNISER)],
    )  # fmt: skip
    assert trained.exit_code == 0, trained.output
    assert "choreographed:first" in trained.output and "choreographed:second" in trained.output
    recipe = Recogniser.recipe_of(model / "recogniser.pt")
    assert Recogniser.recipe_of(DEFAULT_RECOGNISER) in recipe and f"--data {second}" in recipe  # how to remake it


def test_what_is_not_a_corpus_or_a_recogniser_is_refused(tmp_path):
    missing = runner.invoke(app, ["alignment", "train", "--data", str(tmp_path / "nothing"), "-o", str(tmp_path)])
    assert missing.exit_code == 1 and "is not a recogniser corpus" in said(missing)
    corpus = tmp_path / "corpus"
    assert (
        runner.invoke(app, ["alignment", "make-data", "-o", str(corpus), "--clips", "2", "--workers", "1"]).exit_code
        == 0
    )
    (tmp_path / "bad.pt").write_bytes(b"not a checkpoint")
    bad = runner.invoke(app, ["alignment", "train", "--data", str(corpus), "--init", str(tmp_path / "bad.pt")])
    assert bad.exit_code == 1 and "not a recogniser checkpoint" in said(bad)
    other = runner.invoke(app, ["alignment", "make-extracted", "-o", str(corpus), "--clips", "2", "--workers", "1"])
    assert other.exit_code == 1 and "other settings" in said(other)  # a choreographed corpus is never appended to
