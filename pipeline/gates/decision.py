"""What every gate returns: the decision, the scores it was made on, and why, in words."""

from __future__ import annotations

from dataclasses import dataclass, field


@dataclass(frozen=True)
class GateDecision:
    passed: bool
    scores: dict[str, float] = field(default_factory=dict)
    reason: str = ""  # for a rejection: what failed, with the numbers; for a pass: a one-line summary

    @staticmethod
    def combine(decisions: list[GateDecision]) -> GateDecision:
        """All checks must pass; the first failure gives the reason, every check's scores are kept."""
        scores: dict[str, float] = {}
        for d in decisions:
            scores.update(d.scores)
        failed = [d for d in decisions if not d.passed]
        if failed:
            return GateDecision(False, scores, "; ".join(d.reason for d in failed))
        return GateDecision(True, scores, "; ".join(d.reason for d in decisions if d.reason))
