"""Random behaviour programs over the vocabulary: what the recogniser and the universal tracker are trained on."""

from __future__ import annotations

import numpy as np

from pipeline.prompts.proposal import BehaviourCall
from pipeline.prompts.vocabulary import AMPLITUDES, SIDES, TEMPOS, VOCABULARY, Behaviour


def random_program(
    rng: np.random.Generator,
    max_calls: int = 3,
    behaviours: tuple[Behaviour, ...] = VOCABULARY,
    tempo: str | None = None,
) -> tuple[BehaviourCall, ...]:
    """1…max_calls of ``behaviours`` with random modifiers (``tempo`` fixed where given), never the same
    behaviour twice in a row (the recogniser reads two such calls as one)."""
    calls: list[BehaviourCall] = []
    for _ in range(int(rng.integers(1, max_calls + 1))):
        choices = [b for b in behaviours if not calls or b.name != calls[-1].name]
        b = choices[int(rng.integers(len(choices)))]
        lateral = str(rng.choice(SIDES))
        calls.append(
            BehaviourCall(
                b.name,
                tempo=(str(rng.choice(list(TEMPOS))) if tempo is None else tempo) if b.scalable else "",
                amplitude=str(rng.choice(list(AMPLITUDES))) if b.scalable else "",
                side=lateral if b.sided else "",
                direction=lateral if b.directed else "",
                repetitions=int(rng.integers(1, 4)) if b.repeatable else 1,
            )
        )
    return tuple(calls)
