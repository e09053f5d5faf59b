"""The prompt–motion alignment gate: does the extracted motion show what the prompt asked, in order, on the
side asked, as many times as asked?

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


def _differences(asked: BehaviourCall, seen: BehaviourCall) -> list[str]:
    out = []
    if (asked.side or asked.direction) != (seen.side or seen.direction):
        out.append(f"{asked.name}: asked {asked.side or asked.direction}, saw {seen.side or seen.direction}")
    if asked.repetitions != seen.repetitions:
        out.append(f"{asked.name}: asked {asked.repetitions}×, saw {seen.repetitions}×")
    return out


def alignment_gate(proposal: Proposal, recognition: Recognition) -> GateDecision:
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
    differences = [d for a, s in zip(asked, seen, strict=True) for d in _differences(a, s)]
    scores = {
        "alignment_score": 1.0 - len(differences) / fields,
        "alignment_judged": 1.0,
        "alignment_confidence": confidence,
    }
    if differences:
        return GateDecision(False, scores, "; ".join(differences))
    return GateDecision(True, scores, f"saw what was asked: {summarise(seen)}")
