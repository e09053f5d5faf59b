"""The built-in grammar proposer: random programs of 1–3 vocabulary behaviours with modifiers.

Deterministic per seed, no duplicate programs in one call, and every program's base duration fits the
5–15 s clip length the choreographer produces.
"""

from __future__ import annotations

import itertools

import numpy as np

from pipeline.prompts.proposal import BehaviourCall, Proposal, ProposalError
from pipeline.prompts.vocabulary import AMPLITUDES, TEMPOS, VOCABULARY

MAX_PROGRAM_SECONDS = 13.0  # leaves room for the standing frames at both ends of a 15 s clip


def _call(rng: np.random.Generator) -> BehaviourCall:
    b = VOCABULARY[int(rng.integers(len(VOCABULARY)))]
    plain = rng.random() < 0.5  # half the calls carry no modifier: prompts read naturally
    return BehaviourCall(
        b.name,
        tempo="" if plain or not b.scalable else str(rng.choice(list(TEMPOS))),
        amplitude="" if plain or not b.scalable else str(rng.choice(list(AMPLITUDES))),
        side=str(rng.choice(["left", "right"])) if b.sided else "",
        direction=str(rng.choice(["left", "right"])) if b.directed else "",
        repetitions=int(rng.choice([1, 1, 2, 3])) if b.repeatable else 1,
    )


def program_seconds(calls: list[BehaviourCall]) -> float:
    return sum(c.seconds() for c in calls)


class GrammarProposer:
    def __init__(self, max_behaviours: int = 3):
        self.max_behaviours = max_behaviours

    def propose(self, n: int, seed: int = 0) -> list[Proposal]:
        if n < 0:
            raise ProposalError("n must be ≥ 0")
        rng = np.random.default_rng(seed)
        out: list[Proposal] = []
        seen: set[tuple[BehaviourCall, ...]] = set()
        attempts = 0
        while len(out) < n:
            attempts += 1
            if attempts > 50 * n + 1000:
                raise ProposalError(f"could not find {n} distinct programs")
            count = int(rng.choice(np.arange(1, self.max_behaviours + 1), p=_count_weights(self.max_behaviours)))
            calls = [_call(rng) for _ in range(count)]
            if any(a.name == b.name for a, b in itertools.pairwise(calls)):
                continue  # "sit, then sit" reads oddly
            if program_seconds(calls) > MAX_PROGRAM_SECONDS:
                continue
            proposal = Proposal.of(calls)
            if proposal.key() in seen:
                continue
            seen.add(proposal.key())
            out.append(proposal)
        return out


def _count_weights(k: int) -> np.ndarray:
    w = np.array([0.35, 0.45, 0.2][:k], dtype=float)
    return w / w.sum()
