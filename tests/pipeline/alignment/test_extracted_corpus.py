"""An extracted corpus is choreography filmed and put through the real extraction, each frame keeping its
label; clip i is the same however the run is cut, so an interrupted or extended run only makes what is
missing, and a folder of another corpus is refused."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.alignment.corpus import LABELS, STAND
from pipeline.alignment.corpus_file import read_corpus, write_extracted_corpus
from pipeline.alignment.extracted_corpus import ExtractedCorpusSettings, Take
from pipeline.alignment.features import trajectory_features
from pipeline.extraction.fitting import FitSettings
from pipeline.extraction.weights import DEFAULT_CHECKPOINT

TINY_TAKES = (Take(0.25, FitSettings(iterations=8, contact_iterations=4)),)  # a quarter-size clip, a short fit


def test_an_extracted_corpus_keeps_its_labels_and_completes_only_what_is_missing(tmp_path):
    made: list[int] = []
    settings = ExtractedCorpusSettings(clips=2, seed=3, max_calls=1)
    path = write_extracted_corpus(
        tmp_path, settings, TINY_TAKES, DEFAULT_CHECKPOINT, workers=1, save_every=1,
        progress=lambda done, total: made.append(done),
    )  # fmt: skip
    clips, programs, info = read_corpus(path)
    assert made == [1, 2] and len(clips) == 2 and info["kind"] == "extracted" and info["finished"] == 2
    for (motion, labels), program in zip(clips, programs, strict=True):
        assert len(trajectory_features(motion)) == len(labels.behaviour)  # a label for every frame read
        shown = {LABELS[i] for i in np.unique(labels.behaviour)}
        assert shown == {STAND, program[0].name}
    made.clear()
    write_extracted_corpus(
        tmp_path, settings, TINY_TAKES, DEFAULT_CHECKPOINT, workers=1, progress=lambda *a: made.append(a)
    )
    assert made == []  # nothing left to make
    more = ExtractedCorpusSettings(clips=3, seed=3, max_calls=1)
    write_extracted_corpus(
        tmp_path, more, TINY_TAKES, DEFAULT_CHECKPOINT, workers=1, progress=lambda d, t: made.append(d)
    )
    again, _, _ = read_corpus(path)
    assert made == [3] and len(again) == 3
    assert np.array_equal(again[0][0].states, clips[0][0].states)  # the clips made before are kept as they were
    with pytest.raises(ValueError, match="other settings"):
        write_extracted_corpus(tmp_path, ExtractedCorpusSettings(clips=3, seed=4, max_calls=1), TINY_TAKES,
                               DEFAULT_CHECKPOINT, workers=1)  # fmt: skip
