"""The recogniser trains resumably on a corpus, saves small weights-only checkpoints and refuses files that are
not its own; the built-in checkpoint reads choreographed programs it never saw."""

from __future__ import annotations

import pickle
from dataclasses import replace

import numpy as np
import pytest
import torch

from pipeline.alignment.corpus import CorpusSettings, make_corpus
from pipeline.alignment.decode import decode
from pipeline.alignment.gate import alignment_gate
from pipeline.alignment.recogniser import Recogniser, RecogniserConfig, RecogniserError
from pipeline.alignment.train import LATEST, Corpus, TrainSettings, train
from pipeline.alignment.weights import DEFAULT_RECOGNISER
from pipeline.generation.choreography import Choreographer
from pipeline.prompts.proposal import BehaviourCall, Proposal, parse_prompt

TINY = TrainSettings(steps=4, batch=2, save_every=2, holdout=0.25, config=RecogniserConfig(hidden=16, layers=1))


@pytest.fixture(scope="module")
def corpus(go2):
    clips = make_corpus(go2, CorpusSettings(clips=4, seed=7, max_calls=1))
    programs = [tuple(BehaviourCall(**c) for c in m.meta["calls"]) for m, _ in clips]
    return [Corpus("choreographed", clips, programs)]


def test_training_resumes_where_it_stopped_and_refuses_other_settings(corpus, tmp_path):
    clips = corpus[0].clips
    steps: list[int] = []

    class Stop(Exception):
        pass

    def stop_after_3(step, total, loss, evaluation):
        steps.append(step)
        if step == 3:
            raise Stop

    with pytest.raises(Stop):
        train(corpus, tmp_path, TINY, "go2", "test", stop_after_3)
    assert torch.load(tmp_path / LATEST, weights_only=True)["step"] == 2  # the last checkpoint
    steps.clear()
    path, evaluation = train(corpus, tmp_path, TINY, "go2", "test", lambda s, *_: steps.append(s))
    assert steps == [3, 4]  # went on from step 2
    held = evaluation["choreographed"]
    assert held.clips == 1 and 0.0 <= held.frame_accuracy <= 1.0
    with pytest.raises(ValueError, match="other settings"):
        train(corpus, tmp_path, TrainSettings(steps=5, batch=2), "go2", "test")
    with pytest.raises(ValueError, match="other settings or data"):
        train([*corpus, Corpus("more", clips[:2], corpus[0].programs[:2])], tmp_path, TINY, "go2", "test")
    rec = Recogniser.load(path)
    p = rec.probabilities(clips[0][0])
    assert p.behaviour.shape[0] == len(clips[0][1].behaviour) and np.allclose(p.behaviour.sum(1), 1.0, atol=1e-4)
    # the trajectory's own heading and floor position ride along, for the turn and travel checks
    assert p.heading.shape == (len(p.behaviour),) and p.position.shape == (len(p.behaviour), 2)
    assert np.allclose(p.position[0], clips[0][0].root_pos[0, :2])
    assert rec.robot == "go2" and all(
        v.dtype == torch.float16 for v in torch.load(path, weights_only=True)["state_dict"].values()
    )


def test_training_draws_from_every_corpus_and_can_start_from_another_recogniser(corpus, tmp_path):
    base, _ = train(corpus, tmp_path / "base", TINY, "go2", "test")
    second = Corpus("extracted", corpus[0].clips[:2], corpus[0].programs[:2])
    path, evaluation = train([*corpus, second], tmp_path / "tuned", TINY, "go2", "base then tuned", init=base)
    assert set(evaluation) == {"choreographed", "extracted"} and evaluation["extracted"].clips == 1
    start = Recogniser.load(base)
    tuned = Recogniser.load(path)
    assert np.array_equal(tuned.mean, start.mean)  # it reads features as the recogniser it started from
    assert Recogniser.recipe_of(path) == "base then tuned"
    with pytest.raises(ValueError, match="another network"):
        train(
            corpus,
            tmp_path / "other",
            replace(TINY, config=RecogniserConfig(hidden=8, layers=1)),
            "go2",
            "t",
            init=base,
        )
    with pytest.raises(ValueError, match="at least two clips"):
        train([Corpus("one", corpus[0].clips[:1], corpus[0].programs[:1])], tmp_path / "x", TINY, "go2", "t")


def test_files_that_are_not_a_recogniser_are_refused(tmp_path):
    other = tmp_path / "other.pt"
    torch.save({"kind": "keypoints"}, other)
    with pytest.raises(RecogniserError, match="not a recogniser"):
        Recogniser.load(other)
    code = tmp_path / "code.pt"
    code.write_bytes(pickle.dumps(Proposal.written("x")))  # an arbitrary object: never unpickled
    with pytest.raises(RecogniserError):
        Recogniser.load(code)
    ckpt = torch.load(DEFAULT_RECOGNISER, weights_only=True)
    ckpt["labels"] = ckpt["labels"][:-1]
    old = tmp_path / "old.pt"
    torch.save(ckpt, old)
    with pytest.raises(RecogniserError, match="another vocabulary"):
        Recogniser.load(old)


# Prompts performed with a take (seed) of their own, never in the recogniser's corpus (random programs, random
# takes): the default checkpoint must read each one's behaviours, order and sides, so that the gate passes it
# against its own prompt and rejects it against one that asks for the other side, another behaviour or another
# order. Counts are left out, as the default gate leaves them: the recogniser miscounts about one segment in six
# (bench/README.md, "Alignment gate"; this checkpoint reads "wave your left paw twice" here as ×3).
HELD_OUT = [
    ("sit down, then wave your left paw twice", "sit down, then wave your right paw twice"),
    ("nod three times", "nod three times, then sit down"),
    ("spin to the right, then bow", "spin to the left, then bow"),
    ("walk forward, then lie down", "lie down, then walk forward"),
    ("side-step to the left twice", "side-step to the right twice"),
]


@pytest.mark.parametrize(("prompt", "wrong"), HELD_OUT, ids=[p for p, _ in HELD_OUT])
def test_the_builtin_recogniser_reads_takes_it_never_saw(go2, prompt, wrong):
    rec = Recogniser.load(DEFAULT_RECOGNISER)
    motion = Choreographer(go2)(parse_prompt(prompt), seed=12345).motion
    seen = decode(rec.probabilities(motion))
    assert alignment_gate(Proposal.written(prompt), seen).passed, seen.summary()
    assert not alignment_gate(Proposal.written(wrong), seen).passed
