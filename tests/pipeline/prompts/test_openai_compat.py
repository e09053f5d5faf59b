"""The OpenAI-compatible proposer against a small local HTTP server speaking that protocol."""

from __future__ import annotations

import pytest

from pipeline.prompts.openai_compat import OpenAICompatProposer
from pipeline.prompts.proposal import ProposalError
from tests.chat_server import ChatServer

GOOD = {
    "prompts": [
        {
            "action": "sits down, then waves its left front paw",
            "description": "It sits and waves.",
            "instruction": "Sit down, then wave your left front paw.",
            "behaviours": [{"name": "sit"}, {"name": "wave_paw", "side": "left"}],
        },
        {"action": "spins around to the right", "description": "A full turn.", "instruction": "Spin around."},
        {"action": "moonwalks elegantly", "description": "A smooth glide.", "instruction": "Moonwalk!"},
    ]
}


@pytest.fixture
def server(request):
    s = ChatServer(getattr(request, "param", []), default=GOOD)
    yield s
    s.close()


def _proposer(server, **kw):
    return OpenAICompatProposer(server.url, "tiny-llm", api_key="sk-test", backoff_s=0.01, per_request=3, **kw)


def test_proposals_come_back_validated_with_behaviours(server):
    proposals = _proposer(server).propose(3, seed=5)
    assert [p.text for p in proposals] == [i["action"] for i in GOOD["prompts"]]
    assert [c.name for c in proposals[0].behaviours] == ["sit", "wave_paw"]
    assert proposals[1].behaviours[0].name == "spin"  # parsed from the action text
    assert proposals[2].behaviours == ()  # unknown to the vocabulary, kept for the video model
    assert proposals[0].generation_prompt.startswith("Using the given image as the first and last frame")
    req = server.requests[0]
    assert req["path"] == "/v1/chat/completions" and req["auth"] == "Bearer sk-test"
    assert req["body"]["model"] == "tiny-llm" and req["body"]["seed"] == 5


@pytest.mark.parametrize(
    "server", [[(200, "not json at all", 0), (200, {"prompts": [{"action": 1}]}, 0), (503, GOOD, 0)]], indirect=True
)
def test_malformed_and_failing_replies_are_retried(server):
    proposals = _proposer(server).propose(3)
    assert len(proposals) == 3 and len(server.requests) == 4


@pytest.mark.parametrize("server", [[(200, GOOD, 2.0)]], indirect=True)
def test_slow_replies_time_out_and_are_retried(server):
    proposals = _proposer(server, timeout_s=0.3).propose(2)
    assert len(proposals) == 2 and len(server.requests) == 2


@pytest.mark.parametrize("server", [[(500, GOOD, 0)] * 10], indirect=True)
def test_an_endpoint_that_keeps_failing_gives_a_clear_error(server):
    with pytest.raises(ProposalError, match="failed after 3 tries: HTTP 500"):
        _proposer(server, retries=2).propose(2)


@pytest.mark.parametrize("server", [[(401, '{"error": "bad key"}', 0)]], indirect=True)
def test_a_refusal_is_not_retried(server):
    with pytest.raises(ProposalError, match="HTTP 401"):
        _proposer(server).propose(1)
    assert len(server.requests) == 1
