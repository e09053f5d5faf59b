"""Prompt proposals from an OpenAI-compatible chat endpoint (vLLM, Ollama, Gemini's compatible API, ...).

The model is asked for JSON; every reply is validated, and malformed, slow or failing replies are
retried with backoff before the call gives up with a clear error. Behaviours the reply names (or that
its action text mentions) are kept so that the embedded generator can still choreograph the prompt.
"""

from __future__ import annotations

import json
import re
import time
from dataclasses import dataclass

import httpx
from pydantic import BaseModel, Field, ValidationError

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


class _Retryable(Exception):
    pass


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
        body = {
            "model": self.model,
            "messages": [
                {"role": "system", "content": SYSTEM_PROMPT},
                {"role": "user", "content": f"Propose {count} distinct prompts."},
            ],
            "temperature": self.temperature,
            "seed": seed,
            "response_format": {"type": "json_object"},
        }
        headers = {"Authorization": f"Bearer {self.api_key}"} if self.api_key else {}
        last: str = ""
        for attempt in range(self.retries + 1):
            if attempt:
                time.sleep(self.backoff_s * 2 ** (attempt - 1))
            try:
                with httpx.Client(
                    base_url=self.base_url.rstrip("/"), timeout=self.timeout_s, transport=self.transport
                ) as client:
                    response = client.post("/chat/completions", json=body, headers=headers)
                return _parse(response)
            except (httpx.TimeoutException, httpx.TransportError) as exc:
                last = f"{type(exc).__name__}: {exc}"
            except _Retryable as exc:
                last = str(exc)
        raise ProposalError(f"prompt endpoint {self.base_url} failed after {self.retries + 1} tries: {last}")


def _parse(response: httpx.Response) -> list[_Item]:
    if response.status_code == 429 or response.status_code >= 500:
        raise _Retryable(f"HTTP {response.status_code}")
    if response.status_code >= 400:
        raise ProposalError(f"prompt endpoint refused the request: HTTP {response.status_code} {response.text[:200]}")
    try:
        content = response.json()["choices"][0]["message"]["content"]
        content = re.sub(r"^```(?:json)?\s*|\s*```$", "", content.strip())
        return _Reply.model_validate(json.loads(content)).prompts
    except (KeyError, IndexError, TypeError, ValueError, ValidationError) as exc:
        raise _Retryable(f"malformed reply: {str(exc)[:200]}") from exc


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
