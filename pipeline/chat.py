"""One OpenAI-compatible chat endpoint that answers in JSON (vLLM, Ollama, Gemini's compatible API, ...).

Shared by the prompt proposer and the VLM screening judge: slow, failing (429/5xx) or malformed replies
are retried with exponential backoff; a refusal (other 4xx) or running out of tries is a clear error.
Errors are short and fixed in form (status code, exception class): they are recorded and shown, so they
never echo a reply's body or the endpoint's address.
"""

from __future__ import annotations

import json
import re
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, TypeVar

import httpx

T = TypeVar("T")


class ChatError(RuntimeError):
    """The endpoint refused the request or gave no usable reply."""


class _Retryable(Exception):
    pass


@dataclass
class ChatClient:
    base_url: str  # e.g. http://localhost:8000/v1
    model: str
    api_key: str = ""
    timeout_s: float = 60.0
    retries: int = 3
    backoff_s: float = 1.0
    transport: httpx.BaseTransport | None = None  # tests and proxies

    def ask_json(
        self, messages: list[dict[str, Any]], parse: Callable[[Any], T], temperature: float = 0.0, seed: int = 0
    ) -> T:
        """Send ``messages``; ``parse`` turns the reply's JSON into a value (raising ValueError if it can't)."""
        body = {
            "model": self.model,
            "messages": messages,
            "temperature": temperature,
            "seed": seed,
            "response_format": {"type": "json_object"},
        }
        headers = {"Authorization": f"Bearer {self.api_key}"} if self.api_key else {}
        last = ""
        for attempt in range(self.retries + 1):
            if attempt:
                time.sleep(self.backoff_s * 2 ** (attempt - 1))
            try:
                with httpx.Client(
                    base_url=self.base_url.rstrip("/"), timeout=self.timeout_s, transport=self.transport
                ) as client:
                    response = client.post("/chat/completions", json=body, headers=headers)
                return _parse(response, parse)
            except (httpx.TimeoutException, httpx.TransportError) as exc:
                last = type(exc).__name__
            except _Retryable as exc:
                last = str(exc)
        raise ChatError(f"chat endpoint failed after {self.retries + 1} tries: {last}")


def _parse(response: httpx.Response, parse: Callable[[Any], T]) -> T:
    if response.status_code == 429 or response.status_code >= 500:
        raise _Retryable(f"HTTP {response.status_code}")
    if response.status_code >= 400:
        raise ChatError(f"chat endpoint refused the request: HTTP {response.status_code}")
    try:
        content = response.json()["choices"][0]["message"]["content"]
        content = re.sub(r"^```(?:json)?\s*|\s*```$", "", content.strip())
        return parse(json.loads(content))
    except (KeyError, IndexError, TypeError, ValueError) as exc:  # pydantic's ValidationError is a ValueError
        raise _Retryable(f"malformed reply ({type(exc).__name__})") from exc
