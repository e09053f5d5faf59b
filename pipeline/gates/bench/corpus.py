"""The labelled corpus of the gate benchmark: which prompt each clip films, and with which defect (or none).

Prompts come from the grammar proposer (one or two behaviours: what a batch asks for, kept short so the
benchmark runs on a CPU) and every defect of ``pipeline.generation.defects`` gets the same number of clips. A
defect must apply to the prompt it is filmed with (another side needs a call that has one; a nod cannot be
played too fast for its motors), so each clip carries a few candidate prompts: the first the generator can
film with its defect is the one filmed.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pipeline.generation.defects import DEFECTS, PROMPT_DEFECTS, defect_rng, defective_program
from pipeline.prompts.grammar import GrammarProposer
from pipeline.prompts.proposal import Proposal

DEFECTIVE_SHARE = 0.75  # of the corpus; the rest are good clips, whose rejections are false rejects
CANDIDATES = 8  # prompts a defective clip may try (a nod or a trot cannot be played too fast for the motors)


@dataclass(frozen=True)
class CorpusClip:
    index: int
    seed: int  # the generator's seed for this clip
    candidates: tuple[Proposal, ...]  # the first one the defect applies to is filmed
    defect: str | None  # None: a good clip

    @property
    def family(self) -> str:
        return DEFECTS[self.defect].family if self.defect else "good"


def composition(clips: int) -> tuple[int, int]:
    """(clips per defect, good clips) for a corpus of about ``clips``: DEFECTIVE_SHARE defective, shared evenly."""
    per_defect = max(1, round(clips * DEFECTIVE_SHARE / len(DEFECTS)))
    return per_defect, max(1, clips - per_defect * len(DEFECTS))


def plan_corpus(per_defect: int, good: int, seed: int = 0) -> list[CorpusClip]:
    """``per_defect`` clips of every defect and ``good`` clean ones, in a shuffled order (so that a run cut
    short still covers every family)."""
    labels: list[str | None] = [d for d in sorted(DEFECTS) for _ in range(per_defect)] + [None] * good
    labels = [labels[i] for i in np.random.default_rng(seed).permutation(len(labels))]
    pool = iter(GrammarProposer(max_behaviours=2).propose(CANDIDATES * 3 * len(labels) + 100, seed=seed))
    clips = []
    for index, defect in enumerate(labels):
        clip_seed = seed * 100_003 + index
        candidates: list[Proposal] = []
        while len(candidates) < (1 if defect is None else CANDIDATES):
            proposal = next(pool)
            if defect not in PROMPT_DEFECTS or defective_program(defect, proposal.program(), defect_rng(clip_seed)):
                candidates.append(proposal)
        clips.append(CorpusClip(index, clip_seed, tuple(candidates), defect))
    return clips
