"""The prompt defects a video model makes, as changes to a program: the motion shows ``program``, the prompt
asked for the changed one. Each returns None where it does not apply (no sided call has no other side)."""

from __future__ import annotations

import itertools
from collections.abc import Callable
from dataclasses import replace

import numpy as np

from pipeline.prompts.proposal import BehaviourCall
from pipeline.prompts.vocabulary import BY_NAME, VOCABULARY

Program = tuple[BehaviourCall, ...]


def other_behaviour(program: Program, rng: np.random.Generator) -> Program | None:
    """One call becomes another behaviour (not its neighbours', which would read as one call)."""
    i = int(rng.integers(len(program)))
    near = {c.name for c in program[max(0, i - 1) : i + 2]}
    b = [v for v in VOCABULARY if v.name not in near][int(rng.integers(len(VOCABULARY) - len(near)))]
    lateral = str(rng.choice(["left", "right"]))
    call = BehaviourCall(
        b.name,
        side=lateral if b.sided else "",
        direction=lateral if b.directed else "",
        repetitions=program[i].repetitions if b.repeatable and BY_NAME[program[i].name].repeatable else 1,
    )
    return (*program[:i], call, *program[i + 1 :])


def other_side(program: Program, rng: np.random.Generator) -> Program | None:
    """The other paw, or the other turning direction, for one call that has a side."""
    sided = [i for i, c in enumerate(program) if c.side or c.direction]
    if not sided:
        return None
    i = sided[int(rng.integers(len(sided)))]
    c = program[i]
    flip = {"left": "right", "right": "left"}
    changed = replace(c, side=flip.get(c.side, ""), direction=flip.get(c.direction, ""))
    return (*program[:i], changed, *program[i + 1 :])


def other_count(program: Program, rng: np.random.Generator) -> Program | None:
    """Another number of repetitions for one repeatable call."""
    counted = [i for i, c in enumerate(program) if c.behaviour.repeatable]
    if not counted:
        return None
    i = counted[int(rng.integers(len(counted)))]
    c = program[i]
    reps = [n for n in (1, 2, 3) if n != c.repetitions][int(rng.integers(2))]
    return (*program[:i], replace(c, repetitions=reps), *program[i + 1 :])


def other_order(program: Program, rng: np.random.Generator) -> Program | None:
    """The calls of a "then" chain in another order (one where no two equal behaviours meet)."""
    if len({c.name for c in program}) < 2:
        return None
    for _ in range(20):
        order = rng.permutation(len(program))
        shuffled = tuple(program[i] for i in order)
        if [c.name for c in shuffled] != [c.name for c in program] and all(
            a.name != b.name for a, b in itertools.pairwise(shuffled)
        ):
            return shuffled
    return None


PROMPT_DEFECTS: dict[str, Callable[[Program, np.random.Generator], Program | None]] = {
    "other_behaviour": other_behaviour,
    "other_side": other_side,
    "other_count": other_count,
    "other_order": other_order,
}
