from __future__ import annotations

import itertools

import numpy as np

from pipeline.prompts.programs import random_program
from pipeline.prompts.vocabulary import VOCABULARY


def test_random_programs_never_repeat_a_behaviour_back_to_back():
    rng = np.random.default_rng(0)
    for _ in range(200):
        program = random_program(rng)
        assert 1 <= len(program) <= 3
        assert all(a.name != b.name for a, b in itertools.pairwise(program))


def test_a_program_can_be_drawn_from_some_behaviours_at_one_tempo():
    gaits = tuple(b for b in VOCABULARY if b.name in ("march", "prance", "walk_forward"))
    rng = np.random.default_rng(1)
    calls = [c for _ in range(50) for c in random_program(rng, behaviours=gaits, tempo="quickly")]
    assert {c.name for c in calls} == {"march", "prance", "walk_forward"}
    assert {c.tempo for c in calls} == {"quickly"}
