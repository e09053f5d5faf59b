"""The built-in grammar proposer and the proposal texts."""

from __future__ import annotations

import pytest

from pipeline.prompts.grammar import MAX_PROGRAM_SECONDS, GrammarProposer, program_seconds
from pipeline.prompts.proposal import BehaviourCall, Proposal, ProposalError, parse_prompt
from pipeline.prompts.vocabulary import VOCABULARY

REQUIRED = {
    "sit",
    "lie_down",
    "beg",
    "bow",
    "play_bow",
    "stretch",
    "wave_paw",
    "shake_paw",
    "nod",
    "look_around",
    "tilt",
    "dance",
    "sway",
    "hop",
    "jump",
    "spin",
    "turn_around",
    "pounce",
    "crouch",
    "stomp",
    "march",
    "back_up",
    "side_step",
    "rear_up",
}


def test_vocabulary_has_at_least_40_behaviours_including_the_companion_basics():
    names = {b.name for b in VOCABULARY}
    assert len(names) >= 40
    assert names >= REQUIRED


def test_proposals_are_deterministic_per_seed_and_never_duplicated():
    a = GrammarProposer().propose(300, seed=7)
    b = GrammarProposer().propose(300, seed=7)
    c = GrammarProposer().propose(300, seed=8)
    assert [p.text for p in a] == [p.text for p in b]
    assert [p.text for p in a] != [p.text for p in c]
    assert len({p.key() for p in a}) == 300


def test_proposals_use_modifiers_composition_and_fit_a_clip():
    proposals = GrammarProposer().propose(400, seed=1)
    calls = [c for p in proposals for c in p.behaviours]
    assert any(len(p.behaviours) > 1 for p in proposals) and any(", then " in p.text for p in proposals)
    assert {c.tempo for c in calls} >= {"", "slowly", "quickly"}
    assert {c.amplitude for c in calls} >= {"", "gently", "energetically"}
    assert {c.repetitions for c in calls} >= {1, 2, 3}
    assert {c.side for c in calls} >= {"left", "right"} and {c.direction for c in calls} >= {"left", "right"}
    assert all(program_seconds(list(p.behaviours)) <= MAX_PROGRAM_SECONDS for p in proposals)
    assert len({c.name for c in calls}) == len(VOCABULARY)  # every behaviour gets proposed


def test_the_three_texts_follow_the_papers_forms():
    p = Proposal.of([BehaviourCall("sit"), BehaviourCall("wave_paw", side="left", repetitions=2)])
    assert p.generation_prompt == (
        "Using the given image as the first and last frame, generate a video of the silver quadruped robot dog "
        "sits down on its haunches, then waves its left front paw twice, keeping camera pose unchanged, camera "
        "angle unchanged, scene unchanged, and no subject deformation."
    )
    assert p.instruction == "Sit down, then wave your left front paw twice."
    assert p.description.startswith("The robot lowers its hindquarters") and "left front paw" in p.description
    assert Proposal.from_details(p.text, p.details()) == p  # the stored round trip is lossless


def test_free_text_prompts_parse_into_behaviours():
    p = parse_prompt("Sit down, then wave your right paw three times quickly")
    assert [c.name for c in p.behaviours] == ["sit", "wave_paw"]
    assert p.behaviours[1].side == "right" and p.behaviours[1].repetitions == 3 and p.behaviours[1].tempo == "quickly"
    assert parse_prompt("do a happy dance").behaviours[0].name == "dance"
    assert parse_prompt("spin around to the right").behaviours[0].direction == "right"
    with pytest.raises(ProposalError, match="no known behaviour"):
        parse_prompt("recite a poem")


@pytest.mark.parametrize(
    "kwargs",
    [
        dict(name="fly"),
        dict(name="wave_paw"),
        dict(name="sit", side="left"),
        dict(name="sit", repetitions=2),
        dict(name="nod", repetitions=4),
        dict(name="nod", tempo="very"),
    ],
)
def test_invalid_calls_fail_clearly(kwargs):
    with pytest.raises(ProposalError):
        BehaviourCall(**kwargs)
