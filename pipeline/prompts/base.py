"""The prompt-proposal interface: ``propose(n, seed) -> list[Proposal]``, deterministic per seed."""

from __future__ import annotations

from typing import Protocol

from pipeline.prompts.proposal import Proposal


class PromptProposer(Protocol):
    def propose(self, n: int, seed: int = 0) -> list[Proposal]: ...
