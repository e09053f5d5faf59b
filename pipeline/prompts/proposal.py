"""A proposal: a short behaviour program plus the three texts the pipeline needs.

- ``generation_prompt``: the paper's structured form for the video model,
- ``description``: what a viewer should see, in detail,
- ``instruction``: the spoken command ("Sit down, then wave your left front paw twice").
"""

from __future__ import annotations

import re
from dataclasses import asdict, dataclass, field
from typing import Any

from pipeline.prompts.vocabulary import AMPLITUDES, BY_NAME, REPETITION_WORDS, TEMPOS, VOCABULARY, Behaviour

ROBOT_PHRASE = "the silver quadruped robot dog"
GENERATION_TEMPLATE = (
    "Using the given image as the first and last frame, generate a video of {robot} {action}, keeping camera "
    "pose unchanged, camera angle unchanged, scene unchanged, and no subject deformation."
)


class ProposalError(ValueError):
    pass


@dataclass(frozen=True)
class BehaviourCall:
    """One behaviour with its modifiers."""

    name: str
    tempo: str = ""  # "", "slowly", "quickly"
    amplitude: str = ""  # "", "gently", "energetically"
    side: str = ""  # paw side for sided behaviours
    direction: str = ""  # for directed behaviours
    repetitions: int = 1

    def __post_init__(self) -> None:
        if self.name not in BY_NAME:
            raise ProposalError(f"unknown behaviour {self.name!r}")
        b = BY_NAME[self.name]
        if self.tempo not in TEMPOS or self.amplitude not in AMPLITUDES:
            raise ProposalError(
                f"{self.name}: tempo must be one of {list(TEMPOS)}, amplitude one of {list(AMPLITUDES)}"
            )
        if b.sided != bool(self.side) or (self.side and self.side not in ("left", "right")):
            raise ProposalError(f"{self.name}: side must be {'left or right' if b.sided else 'empty'}")
        if b.directed != bool(self.direction) or (self.direction and self.direction not in ("left", "right")):
            raise ProposalError(f"{self.name}: direction must be {'left or right' if b.directed else 'empty'}")
        if not 1 <= self.repetitions <= 3 or (self.repetitions > 1 and not b.repeatable):
            raise ProposalError(f"{self.name}: repetitions must be 1{'-3' if b.repeatable else ''}")

    @property
    def behaviour(self) -> Behaviour:
        return BY_NAME[self.name]

    def _fill(self, text: str) -> str:
        return text.format(side=self.side, direction=self.direction)

    def _manner(self) -> str:
        """ "twice", "gently", "twice, gently and quickly"."""
        how = " and ".join(w for w in (self.amplitude, self.tempo) if w)
        count = REPETITION_WORDS[self.repetitions] if self.repetitions > 1 else ""
        return ", ".join(w for w in (count, how) if w)

    def clause(self) -> str:
        return " ".join(w for w in (self._fill(self.behaviour.clause), self._manner()) if w)

    def command(self) -> str:
        return " ".join(w for w in (self._fill(self.behaviour.command), self._manner()) if w)

    def description(self) -> str:
        return self._fill(self.behaviour.description)


@dataclass(frozen=True)
class Proposal:
    behaviours: tuple[BehaviourCall, ...]
    text: str = field(default="")
    generation_prompt: str = field(default="")
    description: str = field(default="")
    instruction: str = field(default="")

    @staticmethod
    def of(calls: list[BehaviourCall] | tuple[BehaviourCall, ...]) -> Proposal:
        if not calls:
            raise ProposalError("a proposal needs at least one behaviour")
        action = ", then ".join(c.clause() for c in calls)
        command = ", then ".join(c.command() for c in calls)
        description = "The robot " + "; then it ".join(c.description() for c in calls) + "."
        return Proposal(
            behaviours=tuple(calls),
            text=action,
            generation_prompt=GENERATION_TEMPLATE.format(robot=ROBOT_PHRASE, action=action),
            description=description,
            instruction=command[0].upper() + command[1:] + ".",
        )

    def key(self) -> tuple[BehaviourCall, ...]:
        return self.behaviours

    def details(self) -> dict[str, Any]:
        """What the control plane stores with the prompt."""
        return {
            "generation_prompt": self.generation_prompt,
            "description": self.description,
            "instruction": self.instruction,
            "behaviours": [asdict(c) for c in self.behaviours],
        }

    @staticmethod
    def from_details(text: str, details: dict[str, Any]) -> Proposal:
        """Rebuild from stored details, or parse `text` when no behaviour list was stored."""
        if details.get("behaviours"):
            return Proposal.of([BehaviourCall(**c) for c in details["behaviours"]])
        return parse_prompt(text)


# --- free text → behaviour list ------------------------------------------------------------------
_NUMBERS = {"once": 1, "twice": 2, "two times": 2, "three times": 3, "thrice": 3, "2 times": 2, "3 times": 3}
_KEYWORDS = sorted(((kw, b) for b in VOCABULARY for kw in b.keywords), key=lambda kb: -len(kb[0]))


def _modifiers(piece: str, behaviour: Behaviour) -> BehaviourCall:
    def word(synonyms: dict[str, str]) -> str:
        return next((canonical for w, canonical in synonyms.items() if re.search(rf"\b{w}\b", piece)), "")

    tempo = word(
        {
            "slowly": "slowly",
            "slow": "slowly",
            "quickly": "quickly",
            "quick": "quickly",
            "fast": "quickly",
            "rapidly": "quickly",
        }
    )
    amplitude = word(
        {
            "gently": "gently",
            "softly": "gently",
            "small": "gently",
            "energetically": "energetically",
            "excitedly": "energetically",
            "big": "energetically",
        }
    )
    lr = "right" if re.search(r"\bright\b", piece) else "left"
    reps = next((n for w, n in _NUMBERS.items() if w in piece), 1)
    return BehaviourCall(
        behaviour.name,
        tempo=tempo,
        amplitude=amplitude,
        side=lr if behaviour.sided else "",
        direction=lr if behaviour.directed else "",
        repetitions=min(reps, 3) if behaviour.repeatable else 1,
    )


def parse_prompt(text: str) -> Proposal:
    """Find vocabulary behaviours in a free-text prompt, in order ("sit down, then wave your paw")."""
    pieces = [p.strip() for p in re.split(r",?\s*\b(?:then|and then|after that|afterwards|;)\b\s*|[;.]", text.lower())]
    calls = []
    for piece in pieces:
        if not piece:
            continue
        match = next((b for kw, b in _KEYWORDS if re.search(rf"\b{re.escape(kw)}", piece)), None)
        if match is not None:
            calls.append(_modifiers(piece, match))
    if not calls:
        raise ProposalError(f"no known behaviour in {text!r}; known: {', '.join(b.name for b in VOCABULARY)}")
    return Proposal.of(calls)
