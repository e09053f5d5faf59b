"""The alignment gate compares the prompt's program with the recognised one: behaviours in order, the side, the
count; and it says why it rejects."""

from __future__ import annotations

import itertools
from dataclasses import replace

import numpy as np

from pipeline.alignment.corpus import COUNTS, LABELS, LATERAL, STAND
from pipeline.alignment.decode import decode
from pipeline.alignment.gate import alignment_gate, expected_program
from pipeline.alignment.recogniser import FrameProbabilities
from pipeline.prompts.proposal import BehaviourCall, Proposal


def _frames(*runs: tuple[str, str, int, int]) -> FrameProbabilities:
    """Confident per-frame probabilities for (behaviour, lateral, count, frames) runs."""
    rows = [(name, lateral, count) for name, lateral, count, n in runs for _ in range(n)]
    b = np.full((len(rows), len(LABELS)), 0.01)
    lat = np.full((len(rows), len(LATERAL)), 0.05)
    c = np.full((len(rows), len(COUNTS)), 0.05)
    for i, (name, lateral, count) in enumerate(rows):
        b[i, LABELS.index(name)] = 1.0
        lat[i, LATERAL.index(lateral)] = 1.0
        c[i, COUNTS.index(count)] = 1.0
    return FrameProbabilities(b / b.sum(1, keepdims=True), lat / lat.sum(1, keepdims=True), c / c.sum(1, keepdims=True))


def _seen(*runs):
    return decode(_frames((STAND, "", 1, 15), *runs, (STAND, "", 1, 15)))


def test_runs_become_calls_in_order_with_side_and_count():
    seen = _seen(("sit", "", 1, 60), ("wave_paw", "left", 2, 50))
    assert [(c.call.name, c.call.side, c.call.repetitions) for c in seen.calls] == [
        ("sit", "", 1),
        ("wave_paw", "left", 2),
    ]
    assert seen.calls[0].start_s == 15 / 25 and seen.calls[0].confidence > 0.5
    assert seen.summary() == "sit, then wave_paw (left, ×2)"
    assert seen.description().startswith("The robot lowers its hindquarters")


def test_a_flicker_shorter_than_a_behaviour_joins_its_neighbours():
    seen = _seen(("nod", "", 2, 40), ("bow", "", 1, 3), ("nod", "", 2, 40))
    assert [c.call.name for c in seen.calls] == ["nod"]


def _turning(heading_turns: list[tuple[int, float]], *runs):
    """``runs`` between standing, with the trajectory's heading turning by each (frames, radians) in turn."""
    p = _frames((STAND, "", 1, 15), *runs, (STAND, "", 1, 15))
    steps = np.concatenate([np.full(15, 0.0), *(np.full(n, turn / n) for n, turn in heading_turns)])
    steps = np.concatenate([steps, np.zeros(len(p.behaviour) - len(steps))])
    return decode(replace(p, heading=np.cumsum(steps)))


def test_a_turn_is_the_one_the_heading_shows():
    """The network's turn label is checked against how far the trajectory turned over it."""
    half, full = np.pi, 2 * np.pi
    assert _turning([(60, full)], ("spin", "left", 1, 60)).summary() == "spin (left)"
    assert _turning([(60, half)], ("spin", "left", 1, 60)).summary() == "turn_around (left)"
    # Standing after a turn, facing away, read as more turning: it turned nothing, so it is no second turn.
    after = _turning([(60, half), (30, 0.0)], ("turn_around", "left", 1, 60), ("spin", "left", 1, 30))
    assert after.summary() == "turn_around (left)"
    # A turn label on a behaviour that does not turn joins its neighbour; alone, it is standing.
    assert _turning([(60, 0.0)], ("sit", "", 1, 40), ("spin", "right", 1, 30)).summary() == "sit"
    assert _turning([(60, 0.0)], ("spin", "right", 1, 60)).calls == ()


def test_a_half_turn_does_not_pass_for_the_spin_asked_and_a_full_one_does():
    half, full = np.pi, 2 * np.pi
    asked = Proposal.written("spin around to the left")
    assert alignment_gate(asked, _turning([(60, full)], ("spin", "left", 1, 60))).passed
    decision = alignment_gate(asked, _turning([(60, half)], ("spin", "left", 1, 60)))
    assert not decision.passed and "saw turn_around (left)" in decision.reason


def _travelling(travel: list[tuple[int, float, float]], heading: float, *runs, second: str = "trot_in_place"):
    """``runs`` between standing, the root going (forward, left) metres of a heading of ``heading`` rad over
    each (frames, forward, left) in turn; the network's second choice everywhere is ``second``."""
    p = _frames((STAND, "", 1, 15), *runs, (STAND, "", 1, 15))
    b = p.behaviour.copy()
    b[:, LABELS.index(second)] += 0.1
    p = replace(p, behaviour=b / b.sum(1, keepdims=True))
    local = np.concatenate([np.zeros((15, 2)), *(np.tile([f / n, left / n], (n, 1)) for n, f, left in travel)])
    local = np.concatenate([local, np.zeros((len(p.behaviour) - len(local), 2))])
    c, s = np.cos(heading), np.sin(heading)
    steps = local @ np.array([[c, s], [-s, c]])  # rows: forward and left on the floor
    return decode(replace(p, heading=np.full(len(steps), heading), position=np.cumsum(steps, axis=0)))


def test_a_gait_is_the_one_the_travel_shows():
    """The network's gait label is checked against how far, and which way, the trajectory went over it."""
    for facing in (0.0, 2.0):  # the same whichever way the robot faces
        # Stepping in place that walked 25 cm forward is a walk; one that went 15 cm left is a side-step left.
        assert _travelling([(60, 0.25, 0.0)], facing, ("trot_in_place", "", 1, 60)).summary() == "walk_forward (×1)"
        side = _travelling([(60, 0.0, 0.15)], facing, ("side_step", "right", 1, 60))
        assert side.summary() == "side_step (left, ×1)"
        assert _travelling([(60, -0.2, 0.02)], facing, ("march", "", 1, 60)).summary() == "back_up (×1)"
        # A walk that stayed within a few centimetres stepped in place: the in-place gait the network prefers.
        assert _travelling([(60, 0.03, 0.0)], facing, ("walk_forward", "", 1, 60)).summary() == "trot_in_place (×1)"
        marched = _travelling([(60, 0.03, 0.0)], facing, ("walk_forward", "", 1, 60), second="march")
        assert marched.summary() == "march (×1)"
        # What is not a gait is left alone, however far the root went.
        assert _travelling([(60, 0.3, 0.0)], facing, ("sway", "", 2, 60)).summary() == "sway (×2)"


def test_stepping_in_place_as_a_walk_stops_is_the_walk_and_a_trot_after_it_is_a_trot():
    # The shortest in-place call a prompt can ask is 2.1 s ("quickly", 52 frames at 25 fps).
    stopping = [(60, 0.3, 0.0), (30, 0.0, 0.0)]
    walk = ("walk_forward", "", 1, 60)
    assert _travelling(stopping, 0.0, walk, ("trot_in_place", "", 1, 30)).summary() == "walk_forward (×1)"
    trot = _travelling([(60, 0.3, 0.0), (70, 0.0, 0.0)], 0.0, walk, ("trot_in_place", "", 1, 70))
    assert trot.summary() == "walk_forward (×1), then trot_in_place (×1)"


def test_a_walk_that_stepped_in_place_does_not_pass_for_the_walk_asked():
    asked = Proposal.written("walk forward")
    assert alignment_gate(asked, _travelling([(60, 0.3, 0.0)], 0.0, ("trot_in_place", "", 1, 60))).passed
    decision = alignment_gate(asked, _travelling([(60, 0.01, 0.0)], 0.0, ("walk_forward", "", 1, 60)))
    assert not decision.passed and "saw trot_in_place" in decision.reason


def test_standing_still_shows_nothing():
    assert _seen().calls == () and _seen().summary() == "standing still"


def test_the_prompt_passes_when_it_was_done():
    decision = alignment_gate(
        Proposal.written("sit down, then wave your left paw twice"),
        _seen(("sit", "", 1, 60), ("wave_paw", "left", 2, 50)),
    )
    assert decision.passed and decision.scores["alignment_score"] == 1.0 and "saw what was asked" in decision.reason


def test_each_prompt_defect_is_rejected_with_its_reason():
    asked = Proposal.written("sit down, then wave your left paw twice")
    cases = {
        "another behaviour": (_seen(("sit", "", 1, 60), ("shake_paw", "left", 2, 50)), "saw sit, then shake_paw"),
        "the other paw": (_seen(("sit", "", 1, 60), ("wave_paw", "right", 2, 50)), "asked left, saw right"),
        "the wrong order": (
            _seen(("wave_paw", "left", 2, 50), ("sit", "", 1, 60)),
            "saw wave_paw (left, ×2), then sit",
        ),
        "half of it": (_seen(("sit", "", 1, 60)), "asked for sit, then wave_paw (left, ×2); saw sit"),
    }
    for name, (seen, reason) in cases.items():
        decision = alignment_gate(asked, seen)
        assert not decision.passed and reason in decision.reason, (name, decision.reason)
        assert decision.scores["alignment_score"] < 1.0


def test_a_count_that_differs_is_reported_and_rejects_only_where_counts_are_judged():
    asked = Proposal.written("sit down, then wave your left paw twice")
    seen = _seen(("sit", "", 1, 60), ("wave_paw", "left", 3, 50))
    reported = alignment_gate(asked, seen)
    assert reported.passed and "counts not judged: wave_paw: asked 2×, saw 3×" in reported.reason
    assert reported.scores["alignment_counts_match"] == 0.0 and reported.scores["alignment_score"] < 1.0
    judged = alignment_gate(asked, seen, judge_counts=True)
    assert not judged.passed and judged.reason == "wave_paw: asked 2×, saw 3×"


def test_a_prompt_outside_the_vocabulary_cannot_be_judged_and_says_so():
    decision = alignment_gate(Proposal.written("moonwalk across a stage"), _seen(("sit", "", 1, 60)))
    assert not decision.passed and "names none" in decision.reason and decision.scores["alignment_judged"] == 0.0


def test_calls_of_one_behaviour_in_a_row_are_compared_as_one():
    program = expected_program(Proposal.of([BehaviourCall("nod"), BehaviourCall("nod", repetitions=2)]))
    assert [(c.name, c.repetitions) for c in program] == [("nod", 3)]


def test_each_prompt_defect_changes_what_it_names_and_only_that():
    import numpy as np

    from pipeline.alignment.prompt_defects import other_behaviour, other_count, other_order, other_side

    rng = np.random.default_rng(0)
    program = Proposal.written("sit down, then wave your left paw twice, then spin to the right").program()
    for _ in range(20):
        changed = other_behaviour(program, rng)
        differ = [i for i, (a, b) in enumerate(zip(program, changed, strict=True)) if a.name != b.name]
        assert len(differ) == 1
        assert all(a.name != b.name for a, b in itertools.pairwise(changed))
        flipped = other_side(program, rng)
        assert [c.name for c in flipped] == [c.name for c in program]
        assert sum((a.side, a.direction) != (b.side, b.direction) for a, b in zip(program, flipped, strict=True)) == 1
        counted = other_count(program, rng)
        assert counted[1].repetitions != 2 and counted[1].name == "wave_paw"  # the only repeatable call
        assert [c.name for c in other_order(program, rng)] != [c.name for c in program]
    sit = Proposal.written("sit down").program()
    assert other_side(sit, rng) is None and other_count(sit, rng) is None and other_order(sit, rng) is None
