"""A proposal: the three texts the pipeline needs, and the behaviour program when one is known.

- ``generation_prompt``: the paper's structured form for the video model,
- ``description``: what a viewer should see, in detail,
- ``instruction``: the spoken command ("Sit down, then wave your left front paw twice").

What a user or an LLM wrote travels unchanged (``Proposal.written``, ``details``/``from_details``): prompts are
open-vocabulary. Only the embedded ``sim`` generator needs a behaviour program from the 44-behaviour
vocabulary (``Proposal.program``), which it parses from the text when none was given.
"""

from __future__ import annotations

import re
from dataclasses import asdict, dataclass, field
from typing import Any

from pydantic import ConfigDict

from pipeline.prompts.vocabulary import AMPLITUDES, BY_NAME, REPETITION_WORDS, TEMPOS, VOCABULARY, Behaviour

ROBOT_PHRASE = "the silver quadruped robot dog"
GENERATION_TEMPLATE = (
    "Using the given image as the first and last frame, generate a video of {robot} {action}, keeping camera "
    "pose unchanged, camera angle unchanged, scene unchanged, and no subject deformation."
)
# For a prompt written as free text (often an imperative, "sit down and wave"), when no structured form was given.
FREE_TEXT_TEMPLATE = (
    "Using the given image as the first and last frame, generate a video in which {robot} does this: {text}. "
    "Keep camera pose unchanged, camera angle unchanged, scene unchanged, and no subject deformation."
)


class ProposalError(ValueError):
    pass


@dataclass(frozen=True)
class BehaviourCall:
    """One behaviour with its modifiers."""

    __pydantic_config__ = ConfigDict(extra="forbid")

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

    def seconds(self, take: float = 1.0) -> float:
        """How long the call takes: the behaviour's duration at its tempo, times ``take`` (a performance's own
        pace), never faster than the robot can perform it (``Behaviour.fastest``), times its repetitions."""
        b = self.behaviour
        return b.seconds * max(TEMPOS[self.tempo] * take, b.fastest) * self.repetitions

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
    behaviours: tuple[BehaviourCall, ...]  # empty when the prompt was written without a program
    text: str = field(default="")
    generation_prompt: str = field(default="")
    description: str = field(default="")
    instruction: str = field(default="")

    @staticmethod
    def of(calls: list[BehaviourCall] | tuple[BehaviourCall, ...]) -> Proposal:
        """The texts of a behaviour program (the grammar proposer's proposals)."""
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

    @staticmethod
    def written(
        text: str,
        generation_prompt: str | None = None,
        description: str | None = None,
        instruction: str | None = None,
        behaviours: tuple[BehaviourCall, ...] = (),
    ) -> Proposal:
        """A prompt as someone wrote it, kept verbatim; a missing generation prompt wraps the text."""
        text = text.strip()
        if not text:
            raise ProposalError("a prompt needs text")
        return Proposal(
            behaviours=tuple(behaviours),
            text=text,
            generation_prompt=generation_prompt or FREE_TEXT_TEMPLATE.format(robot=ROBOT_PHRASE, text=text.rstrip(".")),
            description=description or "",
            instruction=instruction or "",
        )

    def key(self) -> tuple[BehaviourCall, ...]:
        return self.behaviours

    def program(self) -> tuple[BehaviourCall, ...]:
        """The behaviour program to choreograph: the one given, else parsed from the text (ProposalError if
        the text names no vocabulary behaviour). Only the ``sim`` generator needs it."""
        return self.behaviours or parse_prompt(self.text).behaviours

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
        """The proposal as stored, every text unchanged (the inverse of ``details``)."""
        try:
            calls = tuple(BehaviourCall(**c) for c in details.get("behaviours") or ())
        except TypeError as exc:
            raise ProposalError(f"stored behaviours are malformed: {exc}") from None
        return Proposal.written(
            text, details.get("generation_prompt"), details.get("description"), details.get("instruction"), calls
        )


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
