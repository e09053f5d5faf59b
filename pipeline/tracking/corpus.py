"""The universal tracker's motions: random behaviour programs over the whole vocabulary, choreographed by our own
choreographer, fast gait-like programs (locomotion behaviours only, quickly) and runs (trotting or pacing across
the floor at 0.5–2 m/s, which no filmed behaviour reaches: ``pipeline.generation.choreography.runs``); every one
must pass the tracking gate's feasibility pre-check, so the tracker never learns what the gate would refuse. The
shared mocap clips are never in it (evaluation only).

Each program draws from its own seed (``SeedSequence(seed).spawn``), so the corpus is the same whatever the
number of worker processes.
"""

from __future__ import annotations

import hashlib
import json
import pickle
from collections.abc import Callable
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import numpy as np
from pydantic import ConfigDict

from pipeline.generation.choreography import Choreographer, ChoreographyError
from pipeline.generation.choreography.runs import RunSettings, run
from pipeline.motion import Motion
from pipeline.process_pool import map_in_processes
from pipeline.prompts.programs import random_program
from pipeline.prompts.proposal import Proposal
from pipeline.prompts.vocabulary import VOCABULARY
from pipeline.robot.model import Robot
from pipeline.tracking.criteria import FeasibilityLimits
from pipeline.tracking.feasibility import check_reference

GAITS: tuple[str, ...] = ("walk_forward", "back_up", "side_step", "march", "trot_in_place", "prance", "spin")


@dataclass(frozen=True)
class CorpusSettings:
    __pydantic_config__ = ConfigDict(extra="forbid")

    programs: int = 2000  # the built-in tracker's run: 1,992 feasible programs, 5.1 h of motion
    seed: int = 0
    max_calls: int = 3  # behaviours chained with "then" in one program
    gait_share: float = 0.25  # programs of locomotion behaviours only, all "quickly"
    run_share: float = 0.0  # runs instead of programs; the built-in tracker's run had none (bench/README)

    def __post_init__(self) -> None:
        shares = (self.gait_share, self.run_share)
        if self.programs < 1 or self.max_calls < 1 or not all(0.0 <= x <= 1.0 for x in shares):
            raise ValueError("a corpus needs ≥ 1 program of ≥ 1 call, and gait_share and run_share in [0, 1]")


@dataclass
class Corpus:
    motions: list[Motion]
    refused: dict[str, int] = field(default_factory=dict)  # programs left out, by the first word of the reason

    @property
    def frames(self) -> int:
        return sum(m.num_frames for m in self.motions)


class _ProgramMaker:
    """One process's choreographer: a program's seed in, its feasible motion out (or why it was left out)."""

    def __init__(self, robot: Robot, settings: CorpusSettings, limits: FeasibilityLimits):
        self.robot = robot
        self.choreographer = Choreographer(self.robot)
        self.settings, self.limits = settings, limits
        self.gaits = tuple(b for b in VOCABULARY if b.name in GAITS)

    def __call__(self, item: tuple[int, np.random.SeedSequence]) -> Motion | str:
        index, seed = item
        rng = np.random.default_rng(seed)
        s = self.settings
        try:
            # No draw without runs: a recipe without them keeps the corpus it had before runs existed.
            if s.run_share > 0 and rng.random() < s.run_share:
                motion = self._run(index, rng)
            else:
                motion = self._program(index, rng)
        except ChoreographyError as exc:
            return f"choreography: {exc}"
        decision = check_reference(self.robot, motion, self.limits)
        return motion if decision.passed else f"infeasible: {decision.reason}"

    def _program(self, index: int, rng: np.random.Generator) -> Motion:
        s = self.settings
        gait = rng.random() < s.gait_share
        program = (
            random_program(rng, s.max_calls, self.gaits, tempo="quickly") if gait else random_program(rng, s.max_calls)
        )
        proposal = Proposal.of(program)
        chor = self.choreographer(proposal, name=f"program {index}: {proposal.text}", seed=int(rng.integers(2**31)))
        return chor.motion.with_meta(calls=[asdict(c) for c in program], gait=gait)

    def _run(self, index: int, rng: np.random.Generator) -> Motion:
        motion = run(self.choreographer, rng, RunSettings()).motion
        return replace(motion, name=f"program {index}: {motion.name}").with_meta(calls=[], gait=False)


def make_corpus(
    robot: Robot,
    settings: CorpusSettings,
    limits: FeasibilityLimits | None = None,
    workers: int = 1,
    progress: Callable[[int, int], None] | None = None,
    cache: Path | None = None,
) -> Corpus:
    """``settings.programs`` programs, choreographed in ``workers`` processes; the feasible ones, in order. With a
    ``cache`` folder, a corpus made before with the same robot, settings and limits is read back instead (each call
    of a resumable run needs the same corpus, and making it takes minutes)."""
    limits = limits or FeasibilityLimits()
    key = json.dumps([asdict(robot.description), asdict(settings), asdict(limits)], sort_keys=True, default=str)
    cached = cache / f"corpus-{hashlib.sha256(key.encode()).hexdigest()[:16]}.pkl" if cache else None
    if cached is not None and cached.exists():
        return pickle.loads(cached.read_bytes())
    seeds = np.random.SeedSequence(settings.seed).spawn(settings.programs)
    made = map_in_processes(_ProgramMaker, (robot, settings, limits), enumerate(seeds), workers)
    corpus = Corpus([])
    for done, result in enumerate(made, 1):
        if isinstance(result, Motion):
            corpus.motions.append(result)
        else:
            kind = result.split(":", 1)[0]
            corpus.refused[kind] = corpus.refused.get(kind, 0) + 1
        if progress is not None:
            progress(done, settings.programs)
    if cached is not None:
        cached.parent.mkdir(parents=True, exist_ok=True)
        tmp = cached.with_suffix(".tmp")
        tmp.write_bytes(pickle.dumps(corpus))
        tmp.replace(cached)
    return corpus
