"""The prompt–motion alignment gate: does the extracted motion show what the prompt asked, in order, on the
side asked (and, with ``judge_counts``, as many times as asked)?

The prompt's program (``Proposal.program``) is compared with the recognised one call by call. Tempo and
amplitude are not judged: they change how a behaviour looks, not which one it is. A prompt that names no
vocabulary behaviour cannot be judged by the recogniser; the gate says so and rejects it (name the VLM judge
for open-vocabulary prompts, ``AlignmentSettings.vlm``).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

from pydantic import ConfigDict

from pipeline.alignment.decode import Recognition, summarise
from pipeline.gates.decision import GateDecision
from pipeline.gates.screening import VLMJudgeSettings
from pipeline.prompts.proposal import BehaviourCall, Proposal, ProposalError


@dataclass(frozen=True)
class AlignmentSettings:
    """The alignment stage's settings for a batch: the built-in recogniser, by the name the deployment gives it
    (``UNIMO_MODELS.recognisers``; built in: ``default``), or a VLM judge's prompt-alignment score instead."""

    __pydantic_config__ = ConfigDict(extra="forbid")

    recogniser: str = "default"
    # Repetition counts decide only when this is on: the built-in recogniser misreads about one count in six
    # (bench/README.md, "Alignment gate"), so by default a count that differs is reported, not rejected.
    judge_counts: bool = False
    vlm: VLMJudgeSettings | None = None  # for open-vocabulary prompts, which the recogniser cannot judge


def expected_program(proposal: Proposal) -> tuple[BehaviourCall, ...]:
    """The prompt's program as the recogniser can see it: consecutive calls of one behaviour read as one, with
    their repetitions added (up to 3)."""
    merged: list[BehaviourCall] = []
    for call in proposal.program():
        if merged and merged[-1].name == call.name:
            last = merged[-1]
            reps = min(3, last.repetitions + call.repetitions) if call.behaviour.repeatable else 1
            merged[-1] = replace(last, repetitions=reps)
        else:
            merged.append(call)
    return tuple(merged)


def _side_differs(asked: BehaviourCall, seen: BehaviourCall) -> list[str]:
    if (asked.side or asked.direction) == (seen.side or seen.direction):
        return []
    return [f"{asked.name}: asked {asked.side or asked.direction}, saw {seen.side or seen.direction}"]


def _count_differs(asked: BehaviourCall, seen: BehaviourCall) -> list[str]:
    if asked.repetitions == seen.repetitions:
        return []
    return [f"{asked.name}: asked {asked.repetitions}×, saw {seen.repetitions}×"]


def alignment_gate(proposal: Proposal, recognition: Recognition, judge_counts: bool = False) -> GateDecision:
    try:
        asked = expected_program(proposal)
    except ProposalError:
        return GateDecision(
            False,
            {"alignment_score": 0.0, "alignment_judged": 0.0},
            "the built-in recogniser judges prompts made of vocabulary behaviours and this one names none; "
            "name a VLM judge for open-vocabulary prompts",
        )
    seen = recognition.program()
    confidence = min((c.confidence for c in recognition.calls), default=0.0)
    fields = sum(1 + bool(c.side or c.direction) + c.behaviour.repeatable for c in asked)
    if [c.name for c in asked] != [c.name for c in seen]:
        matched = sum(a.name == s.name for a, s in zip(asked, seen, strict=False))
        scores = {"alignment_score": matched / fields, "alignment_judged": 1.0, "alignment_confidence": confidence}
        return GateDecision(False, scores, f"asked for {summarise(asked)}; saw {recognition.summary()}")
    pairs = list(zip(asked, seen, strict=True))
    sides = [d for a, s in pairs for d in _side_differs(a, s)]
    counts = [d for a, s in pairs for d in _count_differs(a, s)]
    scores = {
        "alignment_score": 1.0 - (len(sides) + len(counts)) / fields,
        "alignment_judged": 1.0,
        "alignment_confidence": confidence,
        "alignment_counts_match": float(not counts),
    }
    decisive = sides + (counts if judge_counts else [])
    if decisive:
        return GateDecision(False, scores, "; ".join(decisive))
    unjudged = f" (counts not judged: {'; '.join(counts)})" if counts else ""
    return GateDecision(True, scores, f"saw what was asked: {summarise(seen)}{unjudged}")
