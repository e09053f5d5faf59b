from __future__ import annotations

import numpy as np
import pytest

from pipeline.gates.screening import load_clip
from pipeline.generation.backend import SimGenerator
from pipeline.motion.formats import read_motions
from pipeline.prompts.proposal import parse_prompt


@pytest.fixture(scope="session")
def good_clip(go2, tmp_path_factory):
    """A generated clip with visible motion: (Clip, truth states at the video rate, its files)."""
    out = tmp_path_factory.mktemp("good_clip")
    made = SimGenerator(go2).generate(parse_prompt("turn around"), None, go2.canonical_camera, 3, out)
    clip = load_clip(go2, made.video, made.meta_path)
    (truth,) = read_motions(made.truth)
    return clip, np.asarray(truth.states), made


@pytest.fixture(scope="session")
def other_clip(go2, tmp_path_factory):
    out = tmp_path_factory.mktemp("other_clip")
    made = SimGenerator(go2).generate(
        parse_prompt("sit down, then wave your left paw"), None, go2.canonical_camera, 4, out
    )
    (truth,) = read_motions(made.truth)
    return load_clip(go2, made.video, made.meta_path), np.asarray(truth.states), made
