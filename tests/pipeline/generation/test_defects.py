"""The sim generator films a prompt with any defect a video model makes, and says which in the metadata:

- physics defects make references the tracking gate's pre-check rejects, each for its own reason;
- video defects change what the frames show (colour, a limb, the camera, the robot's place, the timing, the
  light, an object in front) and nothing else, and never reach the robot's own model;
- prompt defects film another program than the one the prompt asks for, and the prompt stays as asked;
- a defect that cannot apply to a prompt leaves the clip clean, or is refused with ``strict``;
- a batch's defect rates are checked at the boundary.
"""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.generation.backend import SimGenerator
from pipeline.generation.choreography import Choreographer
from pipeline.generation.defects import (
    DEFECTS,
    PHYSICS_DEFECTS,
    DefectNotApplicable,
    DefectSettings,
    defect_rng,
    defective_motion,
)
from pipeline.generation.settings import GenerationSettings
from pipeline.generation.video_io import read_video
from pipeline.motion.formats.native import read_native
from pipeline.prompts.proposal import parse_prompt
from pipeline.tracking.feasibility import check_reference

REASONS = {
    "hovering": "does not fall freely",
    "high_jump": "at most 40 cm",
    "too_fast": "beyond its motor's",
    "through_floor": "into the floor",
    "skating": "(skating)",
    "self_collision": "the robot through itself",
}


@pytest.fixture(scope="module")
def sit_then_wave(go2):
    return Choreographer(go2)(parse_prompt("sit down, then wave your left paw"), seed=0).motion


@pytest.mark.parametrize("name", sorted(PHYSICS_DEFECTS))
def test_each_physics_defect_is_rejected_by_the_feasibility_pre_check_for_its_own_reason(go2, sit_then_wave, name):
    assert check_reference(go2, sit_then_wave).passed
    for seed in range(3):
        decision = check_reference(go2, defective_motion(name, go2, sit_then_wave, defect_rng(seed)))
        assert not decision.passed and REASONS[name] in decision.reason, (seed, decision.reason)


def test_a_nod_cannot_be_played_too_fast_for_the_motors(go2):
    nod = Choreographer(go2)(parse_prompt("nod"), seed=0).motion
    assert defective_motion("too_fast", go2, nod, defect_rng(0)) is None


@pytest.fixture(scope="module")
def filmed(go2, tiny_camera, tmp_path_factory):
    """The same prompt and seed filmed clean and with every video and prompt defect, small and at 4 fps."""
    generator = SimGenerator(go2, fps=4.0)
    proposal = parse_prompt("wave your left paw twice, then sit down")
    out = {}
    for name in [None, *[d for d, info in DEFECTS.items() if info.family != "physics"]]:
        folder = tmp_path_factory.mktemp(name or "clean")
        made = generator.generate(proposal, None, tiny_camera, 3, folder, defect=name)
        frames, _ = read_video(made.video)
        out[name] = (made, frames)
    return out


def _robot_pixels(frames: np.ndarray, background: np.ndarray) -> np.ndarray:
    return np.abs(frames.astype(int) - background.astype(int)).max(-1) > 40


@pytest.fixture(scope="module")
def tiny_camera(go2):
    return go2.canonical_camera.scaled(0.25)


def test_video_defects_change_the_frames_as_named_and_say_so(go2, filmed, tiny_camera):
    from pipeline.generation.render import SceneRenderer

    with SceneRenderer(go2, tiny_camera) as renderer:
        background = renderer.background()
    clean_made, clean = filmed[None]
    assert "defect" not in clean_made.meta.extra
    for name, (made, frames) in filmed.items():
        if name is not None:
            assert made.meta.extra["defect"] == name and made.meta.num_frames == len(frames)

    def diff(a, b):
        return np.abs(a.astype(float) - b.astype(float)).mean()

    drift = filmed["identity_drift"][1]
    hue = [frames_colour(f, background) for f in (drift[0], drift[-1], clean[-1])]
    assert np.abs(hue[1] - hue[2]).max() > 30 and np.abs(hue[0] - frames_colour(clean[0], background)).max() < 3
    assert diff(filmed["limb_resize"][1][-1], clean[-1]) > 0.3  # the leg looks otherwise at the end ...
    assert diff(filmed["limb_resize"][1][0], clean[0]) < 0.05  # ... and not at the start
    shaken = filmed["camera_shake"][1]
    assert max(diff(s, c) for s, c in zip(shaken, clean, strict=True)) > 3
    gone = _robot_pixels(filmed["leaves_frame"][1][-1:], background).sum()
    assert gone < 0.1 * _robot_pixels(clean[-1:], background).sum()
    # The picture stalls (the same state shown while the clean clip moves) or skips frames.
    shown, moving = read_native(filmed["frozen_frames"][0].truth).states, read_native(clean_made.truth).states
    if len(shown) == len(moving):
        still = np.abs(np.diff(shown, axis=0)).max(1) == 0
        assert (still & (np.abs(np.diff(moving, axis=0)).max(1) > 0)).sum() >= 3
    else:
        assert len(shown) < len(moving)
    flicker = filmed["flicker"][1]
    assert max(abs(f.mean() - c.mean()) for f, c in zip(flicker, clean, strict=True)) > 15
    occluded = filmed["occlusion"][1]
    assert max(diff(o, c) for o, c in zip(occluded, clean, strict=True)) > 2
    assert diff(occluded[0], clean[0]) == 0


def frames_colour(frame: np.ndarray, background: np.ndarray) -> np.ndarray:
    return frame[_robot_pixels(frame[None], background)[0]].mean(0)


def test_a_defective_look_never_reaches_the_robots_own_model(go2, filmed):
    from pipeline.robot.model import load_robot

    assert "identity_drift" in filmed and "limb_resize" in filmed  # filmed with this very robot
    fresh = load_robot("go2").model
    for array in ("geom_rgba", "mat_rgba", "body_pos"):
        assert np.array_equal(getattr(fresh, array), getattr(go2.model, array)), array


def test_prompt_defects_film_another_program_and_keep_the_prompt(filmed):
    clean_made, _ = filmed[None]
    clean_truth = read_native(clean_made.truth)
    for name in ("other_behaviour", "other_side", "other_count", "other_order"):
        made, _ = filmed[name]
        assert made.meta.prompt["text"] == clean_made.meta.prompt["text"]
        truth = read_native(made.truth)
        same = truth.num_frames == clean_truth.num_frames and np.allclose(truth.states, clean_truth.states)
        assert not same, name


def test_a_defect_that_cannot_apply_leaves_the_clip_clean_or_is_refused_when_strict(go2, tiny_camera, tmp_path):
    generator = SimGenerator(go2, fps=8.0)
    nod = parse_prompt("nod")
    made = generator.generate(nod, None, tiny_camera, 0, tmp_path / "a", defect="other_side")
    assert "defect" not in made.meta.extra
    with pytest.raises(DefectNotApplicable, match="other_side"):
        generator.generate(nod, None, tiny_camera, 0, tmp_path / "b", defect="other_side", strict=True)


def test_defect_rates_are_checked_and_drawn_at_their_rates():
    with pytest.raises(ValueError, match="unknown defects"):
        DefectSettings({"melting": 0.1})
    with pytest.raises(ValueError, match="sum to at most 1"):
        DefectSettings({"flicker": 0.7, "hovering": 0.6})
    with pytest.raises(ValueError, match="filmed by the sim generator"):
        GenerationSettings(generator="wan22", defects=DefectSettings({"flicker": 0.1}))
    rates = DefectSettings({"flicker": 0.2, "hovering": 0.3})
    rng = np.random.default_rng(0)
    drawn = [rates.pick(rng) for _ in range(4000)]
    assert abs(drawn.count("flicker") / 4000 - 0.2) < 0.03 and abs(drawn.count(None) / 4000 - 0.5) < 0.03
