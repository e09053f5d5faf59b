"""Per-frame probabilities → the behaviour program a clip shows: runs of one behaviour, each with its side and
count, in order.

Runs shorter than ``MIN_RUN_S`` are transitions or flicker: each joins the neighbour the network finds more
likely over its frames. A run read as a turning behaviour (``Behaviour.turn``) is checked against the heading
the trajectory shows over it, the extraction's most accurate quantity: it becomes the turn nearest to how far
the robot turned, or, turned less than half the smallest, a transition that joins its neighbour (a robot
standing after a turn, facing away with a leg misplaced, reads to the network as more turning). A run read as a
gait (``Behaviour.gait``) is checked the same way against the root's net travel over it, which the extraction
measures to a centimetre: it travels less than half the shortest travel a prompt can ask, so it is in place, or
it is the travelling gait whose direction is nearest (a side-step's direction read from it too). Standing is not
a behaviour; two runs of one behaviour with only standing between them read as one call (the prompt's side is
compared the same way, ``pipeline.alignment.gate``).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from pipeline.alignment.corpus import COUNTS, LABELS, LATERAL, STAND
from pipeline.alignment.recogniser import FrameProbabilities
from pipeline.prompts.proposal import BehaviourCall, Proposal
from pipeline.prompts.vocabulary import AMPLITUDES, BY_NAME

MIN_RUN_S = 0.4
STAND_LABEL = LABELS.index(STAND)
TURNS = {LABELS.index(b.name): b.turn for b in BY_NAME.values() if b.turn > 0}  # label → how far it turns (rad)
NOT_A_TURN = -1  # a run read as a turn whose heading did not turn: it joins a neighbour
# label → the direction one repetition carries it (unit, forward and left); in-place gaits have none.
TRAVELS = {LABELS.index(b.name): np.array(b.travel) / np.hypot(*b.travel) for b in BY_NAME.values() if any(b.travel)}
IN_PLACE = [LABELS.index(b.name) for b in BY_NAME.values() if b.gait and not any(b.travel)]
# Half the shortest travel a prompt can ask (its gentlest amplitude, once): a gait that travels less is in place.
MIN_TRAVEL_M = min(np.hypot(*b.travel) for b in BY_NAME.values() if any(b.travel)) * min(AMPLITUDES.values()) / 2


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


def _neighbours(runs: list[list[int]], i: int, among: Callable[[int], bool]) -> list[int]:
    """The labels of run ``i``'s neighbours that ``among`` admits."""
    return [runs[j][0] for j in (i - 1, i + 1) if 0 <= j < len(runs) and among(runs[j][0])]


def _likeliest(labels: list[int], behaviour: np.ndarray, s: int, e: int, default: int = STAND_LABEL) -> int:
    """Of ``labels``, the one the network finds more likely over frames [s, e)."""
    return max(labels, key=lambda n: behaviour[s:e, n].mean(), default=default)


def _join_neighbour(runs: list[list[int]], i: int, behaviour: np.ndarray) -> list[list[int]]:
    """Run ``i`` relabelled as the neighbour the network finds more likely over its frames, then merged (one
    that is alone becomes standing)."""
    _, s, e = runs[i]
    runs[i][0] = _likeliest(_neighbours(runs, i, lambda n: n != NOT_A_TURN), behaviour, s, e)
    return _merge_equal(runs)


def _absorb_short(runs: list[list[int]], behaviour: np.ndarray, min_frames: int) -> list[list[int]]:
    while len(runs) > 1:
        short = [i for i, (_, s, e) in enumerate(runs) if e - s < min_frames]
        if not short:
            break
        runs = _join_neighbour(runs, min(short, key=lambda j: runs[j][2] - runs[j][1]), behaviour)
    return runs


def _check_turns(runs: list[list[int]], behaviour: np.ndarray, heading: np.ndarray) -> list[list[int]]:
    """Each run read as a turn becomes the turn nearest to how far the heading turned over it; one nearer to not
    turning at all joins its neighbour."""
    for run in runs:
        label, s, e = run
        if label in TURNS:
            turned = abs(float(heading[e - 1] - heading[s]))
            run[0] = min([NOT_A_TURN, *TURNS], key=lambda t: abs(TURNS.get(t, 0.0) - turned))
    runs = _merge_equal(runs)
    while NOT_A_TURN in (labels := [r[0] for r in runs]):
        runs = _join_neighbour(runs, labels.index(NOT_A_TURN), behaviour)
    return runs


def net_travel(position: np.ndarray, heading: np.ndarray, start: int, end: int) -> np.ndarray:
    """(2,) how far the root went over frames [start, end): forward and to the left of its heading at the start."""
    dx, dy = position[end - 1] - position[start]
    c, s = np.cos(heading[start]), np.sin(heading[start])
    return np.array([c * dx + s * dy, -s * dx + c * dy])


def _check_travel(
    runs: list[list[int]], behaviour: np.ndarray, position: np.ndarray, heading: np.ndarray, fps: float
) -> list[list[int]]:
    """Each run read as a gait becomes the one its net travel shows: in place (the in-place gait the network finds
    more likely over it, if it read a travelling one) or the travelling gait whose direction is nearest."""
    for run in runs:
        label, s, e = run
        if label not in TRAVELS and label not in IN_PLACE:
            continue
        went = net_travel(position, heading, s, e)
        if np.hypot(*went) < MIN_TRAVEL_M:
            if label in TRAVELS:
                run[0] = _likeliest(IN_PLACE, behaviour, s, e)
        else:
            # a side-step's direction is either way along its axis
            run[0] = max(TRAVELS, key=lambda n: abs(TRAVELS[n] @ went) if TRAVELS[n][1] else TRAVELS[n] @ went)
    # A walk steps in place as it sets off and as it stops: stepping in place for less than any in-place call a
    # prompt can ask, beside a walk, is that walk's (the walk the network finds more likely over it).
    shortest = round(min(BehaviourCall(LABELS[n], tempo="quickly").seconds() for n in IN_PLACE) * fps)

    def walks(i: int) -> list[int]:
        return _neighbours(runs, i, lambda n: n in TRAVELS)

    while short := [i for i, (label, s, e) in enumerate(runs) if label in IN_PLACE and e - s < shortest and walks(i)]:
        _, s, e = runs[short[0]]
        runs[short[0]][0] = _likeliest(walks(short[0]), behaviour, s, e)
    return _merge_equal(runs)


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
    if p.heading is not None:
        runs = _check_turns(runs, p.behaviour, p.heading)
    measured = p.heading is not None and p.position is not None
    if measured:
        runs = _check_travel(runs, p.behaviour, p.position, p.heading, p.fps)
    moving = _merge_equal([r for r in runs if r[0] != STAND_LABEL])
    calls = []
    for label, s, e in moving:
        name = LABELS[label]
        b = BY_NAME[name]
        lateral = LATERAL[1 + int(p.lateral[s:e, 1:].mean(axis=0).argmax())] if (b.sided or b.directed) else ""
        if measured and b.directed and label in TRAVELS:
            lateral = "left" if net_travel(p.position, p.heading, s, e)[1] > 0 else "right"
        reps = COUNTS[int(p.count[s:e].mean(axis=0).argmax())] if b.repeatable else 1
        call = BehaviourCall(
            name, side=lateral if b.sided else "", direction=lateral if b.directed else "", repetitions=reps
        )
        calls.append(RecognisedCall(call, s / p.fps, e / p.fps, float(p.behaviour[s:e, label].mean())))
    return Recognition(tuple(calls))
