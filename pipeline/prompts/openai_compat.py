"""Prompt proposals from an OpenAI-compatible chat endpoint (vLLM, Ollama, Gemini's compatible API, ...).

The model is asked for JSON; every reply is validated, and malformed, slow or failing replies are
retried with backoff before the call gives up with a clear error. Behaviours the reply names (or that
its action text mentions) are kept so that the embedded generator can still choreograph the prompt.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

import httpx
from pydantic import BaseModel, Field

from pipeline.chat import ChatClient, ChatError
from pipeline.prompts.proposal import (
    GENERATION_TEMPLATE,
    ROBOT_PHRASE,
    BehaviourCall,
    Proposal,
    ProposalError,
    parse_prompt,
)
from pipeline.prompts.vocabulary import VOCABULARY

SYSTEM_PROMPT = (
    "You write motion prompts for a video model that animates a quadruped robot dog filmed by a fixed camera. "
    "Propose expressive, companion-like motions a small robot dog can perform in place or within a metre "
    "(sitting, waving a paw, dancing, turning around, ...), 5 to 15 seconds long, possibly composed with 'then'. "
    'Reply with JSON only: {"prompts": [{"action": "<third-person verb phrase, e.g. sits down, then waves its '
    'left front paw>", "description": "<what a viewer sees, in detail>", "instruction": "<the spoken command, '
    'e.g. Sit down, then wave your left front paw.>", "behaviours": [{"name": "<one of the known names>", '
    '"side": "left|right|", "direction": "left|right|", "tempo": "slowly|quickly|", '
    '"amplitude": "gently|energetically|", "repetitions": 1}]}]}. Known behaviour names: '
    + ", ".join(b.name for b in VOCABULARY)
    + "."
)


class _Behaviour(BaseModel):
    name: str
    side: str = ""
    direction: str = ""
    tempo: str = ""
    amplitude: str = ""
    repetitions: int = 1


class _Item(BaseModel):
    action: str = Field(min_length=3, max_length=500)
    description: str = Field(min_length=3, max_length=2000)
    instruction: str = Field(min_length=2, max_length=500)
    behaviours: list[_Behaviour] = Field(default_factory=list)


class _Reply(BaseModel):
    prompts: list[_Item]


@dataclass
class OpenAICompatProposer:
    base_url: str  # e.g. http://localhost:8000/v1
    model: str
    api_key: str = ""
    timeout_s: float = 60.0
    retries: int = 3
    backoff_s: float = 1.0
    temperature: float = 0.9
    per_request: int = 20
    transport: httpx.BaseTransport | None = None  # tests and proxies

    def propose(self, n: int, seed: int = 0) -> list[Proposal]:
        out: list[Proposal] = []
        seen: set[str] = set()
        request = 0
        while len(out) < n:
            if request > 3 * (n // self.per_request + 1) + 3:
                raise ProposalError(f"the model gave only {len(out)} distinct prompts of {n}")
            want = min(self.per_request, n - len(out))
            for item in self._ask(want, seed + request):
                proposal = _to_proposal(item)
                key = re.sub(r"\W+", " ", proposal.text.lower()).strip()
                if key not in seen:
                    seen.add(key)
                    out.append(proposal)
            request += 1
        return out[:n]

    def _ask(self, count: int, seed: int) -> list[_Item]:
        client = ChatClient(
            self.base_url, self.model, self.api_key, self.timeout_s, self.retries, self.backoff_s, self.transport
        )
        messages = [
            {"role": "system", "content": SYSTEM_PROMPT},
            {"role": "user", "content": f"Propose {count} distinct prompts."},
        ]
        try:
            return client.ask_json(messages, lambda data: _Reply.model_validate(data).prompts, self.temperature, seed)
        except ChatError as exc:
            raise ProposalError(str(exc)) from exc


def _to_proposal(item: _Item) -> Proposal:
    calls: tuple[BehaviourCall, ...] = ()
    try:
        calls = tuple(BehaviourCall(**b.model_dump()) for b in item.behaviours)
    except ProposalError:
        calls = ()
    if not calls:
        try:
            calls = parse_prompt(item.action).behaviours
        except ProposalError:
            calls = ()  # a prompt for the video model only; the sim generator will say it cannot play it
    action = item.action.strip().rstrip(".")
    return Proposal(
        behaviours=calls,
        text=action,
        generation_prompt=GENERATION_TEMPLATE.format(robot=ROBOT_PHRASE, action=action),
        description=item.description.strip(),
        instruction=item.instruction.strip(),
    )
