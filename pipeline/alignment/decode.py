"""Per-frame probabilities → the behaviour program a clip shows: runs of one behaviour, each with its side and
count, in order.

Runs shorter than ``MIN_RUN_S`` are transitions or flicker: each joins the neighbour the network finds more
likely over its frames. Standing is not a behaviour; two runs of one behaviour with only standing between them
read as one call (the prompt's side is compared the same way, ``pipeline.alignment.gate``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pipeline.alignment.corpus import COUNTS, LABELS, LATERAL, STAND
from pipeline.alignment.recogniser import FrameProbabilities
from pipeline.prompts.proposal import BehaviourCall, Proposal
from pipeline.prompts.vocabulary import BY_NAME

MIN_RUN_S = 0.4


@dataclass(frozen=True)
class RecognisedCall:
    call: BehaviourCall  # tempo and amplitude are not read: left empty
    start_s: float
    end_s: float
    confidence: float  # mean probability of its behaviour over its frames


@dataclass(frozen=True)
class Recognition:
    calls: tuple[RecognisedCall, ...]

    def program(self) -> tuple[BehaviourCall, ...]:
        return tuple(c.call for c in self.calls)

    def summary(self) -> str:
        """ "sit, then wave_paw (left, ×2)" or "standing still"."""
        return summarise(self.program()) if self.calls else "standing still"

    def description(self) -> str:
        """What a viewer sees, in the vocabulary's words: the dataset row's description."""
        return Proposal.of(self.program()).description if self.calls else "The robot stands still."


def summarise(program: tuple[BehaviourCall, ...] | list[BehaviourCall]) -> str:
    def one(c: BehaviourCall) -> str:
        extra = [w for w in (c.side or c.direction, f"×{c.repetitions}" if c.behaviour.repeatable else "") if w]
        return c.name + (f" ({', '.join(extra)})" if extra else "")

    return ", then ".join(one(c) for c in program)


def _runs(labels: np.ndarray) -> list[list[int]]:
    """[label, start, end) runs of equal labels."""
    edges = np.flatnonzero(np.diff(labels)) + 1
    starts = np.concatenate([[0], edges])
    ends = np.concatenate([edges, [len(labels)]])
    return [[int(labels[s]), int(s), int(e)] for s, e in zip(starts, ends, strict=True)]


def _absorb_short(runs: list[list[int]], behaviour: np.ndarray, min_frames: int) -> list[list[int]]:
    while len(runs) > 1:
        short = [i for i, (_, s, e) in enumerate(runs) if e - s < min_frames]
        if not short:
            break
        i = min(short, key=lambda j: runs[j][2] - runs[j][1])
        _, s, e = runs[i]
        neighbours = [j for j in (i - 1, i + 1) if 0 <= j < len(runs)]
        j = max(neighbours, key=lambda n: behaviour[s:e, runs[n][0]].mean())
        runs[i][0] = runs[j][0]
        runs = _merge_equal(runs)
    return runs


def _merge_equal(runs: list[list[int]]) -> list[list[int]]:
    merged: list[list[int]] = []
    for label, s, e in runs:
        if merged and merged[-1][0] == label:
            merged[-1][2] = e
        else:
            merged.append([label, s, e])
    return merged


def decode(p: FrameProbabilities) -> Recognition:
    labels = p.behaviour.argmax(axis=1)
    runs = _absorb_short(_runs(labels), p.behaviour, max(1, round(MIN_RUN_S * p.fps)))
    stand = LABELS.index(STAND)
    moving = _merge_equal([r for r in runs if r[0] != stand])
    calls = []
    for label, s, e in moving:
        name = LABELS[label]
        b = BY_NAME[name]
        lateral = LATERAL[1 + int(p.lateral[s:e, 1:].mean(axis=0).argmax())] if (b.sided or b.directed) else ""
        reps = COUNTS[int(p.count[s:e].mean(axis=0).argmax())] if b.repeatable else 1
        call = BehaviourCall(
            name, side=lateral if b.sided else "", direction=lateral if b.directed else "", repetitions=reps
        )
        calls.append(RecognisedCall(call, s / p.fps, e / p.fps, float(p.behaviour[s:e, label].mean())))
    return Recognition(tuple(calls))
