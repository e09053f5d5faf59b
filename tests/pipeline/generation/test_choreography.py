"""The choreographer: every behaviour plays as a valid kinematic reference, each visibly its own."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
import torch

from pipeline import rotations as rot
from pipeline.generation.choreography import MAX_CLIP_S, MIN_CLIP_S, Choreographer, ChoreographyError
from pipeline.prompts.proposal import BehaviourCall, Proposal, parse_prompt
from pipeline.prompts.vocabulary import VOCABULARY
from pipeline.robot.kinematics import ForwardKinematics


@pytest.fixture(scope="module")
def choreographer(go2):
    return Choreographer(go2)


@pytest.fixture(scope="module")
def every_behaviour(choreographer):
    out = {}
    for b in VOCABULARY:
        call = BehaviourCall(b.name, side="left" if b.sided else "", direction="left" if b.directed else "")
        out[b.name] = choreographer(Proposal.of([call]))
    return out


def test_every_behaviour_is_a_valid_reference(go2, choreographer, every_behaviour):
    fk = ForwardKinematics(go2, dtype=torch.float64)
    stand = go2.default_state()
    lo, hi = go2.joint_limits.T
    for name, result in every_behaviour.items():
        m = result.motion
        assert MIN_CLIP_S <= m.duration <= MAX_CLIP_S, name
        np.testing.assert_allclose(m.states[0], stand, atol=1e-9, err_msg=name)  # starts in the default pose
        end = m.states[-1]  # ends standing, level, at the default height (heading and place may differ)
        np.testing.assert_allclose(end[7:], stand[7:], atol=1e-6, err_msg=name)
        assert abs(end[2] - stand[2]) < 1e-6, name
        up = rot.np_apply(rot.rotate, end[3:7], np.array([0.0, 0.0, 1.0]))
        np.testing.assert_allclose(up, [0, 0, 1], atol=1e-6, err_msg=name)
        assert ((m.joint_pos >= lo) & (m.joint_pos <= hi)).all(), f"{name} leaves its joint limits"
        feet = fk.feet(torch.tensor(m.states)).numpy()  # independent of the choreographer's own numbers
        assert feet[..., 2].min() >= choreographer.contact_z - 1e-3, f"{name}: a foot goes below the floor"
        planted = result.contact[1:] & result.contact[:-1]
        slide = np.linalg.norm(np.diff(feet, axis=0), axis=-1)[planted]
        assert slide.size == 0 or slide.max() < 1e-3, f"{name}: a planted foot slides {slide.max():.4f} m"
        speed = np.abs(np.diff(m.joint_pos, axis=0)).max() * m.fps
        assert speed < 15.0, f"{name}: joints jump ({speed:.1f} rad/s)"


def test_every_behaviour_at_its_quickest_and_largest_is_one_the_robot_can_perform(go2, choreographer):
    """What the tracking gate's pre-check refuses (a robot through itself, joints beyond their motors) is
    never what the sim generator films: a "quickly" no quicker than the behaviour can be performed."""
    from pipeline.tracking.feasibility import check_reference

    for b in VOCABULARY:
        if not b.scalable:
            continue
        call = BehaviourCall(b.name, tempo="quickly", amplitude="energetically",
                             side="right" if b.sided else "", direction="right" if b.directed else "")  # fmt: skip
        decision = check_reference(go2, choreographer(Proposal.of([call])).motion)
        assert decision.passed, f"{b.name}: {decision.reason}"


@pytest.mark.parametrize("prompt", ["walks forward a few steps three times", "side-steps to the left three times"])
def test_a_walk_too_long_for_the_camera_s_view_is_shortened_to_stay_in_it(go2, choreographer, prompt):
    """A fixed camera films the performance: a good clip never walks out of its frame, it walks less far."""
    from pipeline.generation.choreography.solver import STAGE_MARGIN

    motion = choreographer(parse_prompt(f"{prompt}, energetically")).motion
    camera = go2.canonical_camera
    landmarks = ForwardKinematics(go2, dtype=torch.float64).landmarks(torch.tensor(motion.states))
    pixels = camera.project_np(landmarks.numpy())
    margin = STAGE_MARGIN * camera.height
    assert (pixels >= margin).all() and (pixels <= np.array([camera.width, camera.height]) - margin).all()
    travel = np.linalg.norm(motion.states[-1, :2] - motion.states[0, :2])
    assert travel > 0.2, f"{prompt}: it still walks ({travel:.2f} m)"
    assert motion.meta["amplitude_scales"][0] < 1.0


def _descriptor(motion) -> np.ndarray:
    """Time-normalised joints, root height, orientation and travel: what a viewer sees."""
    s = motion.states[np.linspace(0, motion.num_frames - 1, 100).astype(int)]
    return np.concatenate([s[:, 7:].ravel(), 3 * s[:, :3].ravel(), 2 * s[:, 3:7].ravel()])


def test_every_behaviour_looks_different_from_every_other(every_behaviour):
    names = list(every_behaviour)
    desc = {n: _descriptor(every_behaviour[n].motion) for n in names}
    closest = min(
        ((np.sqrt(np.mean((desc[a] - desc[b]) ** 2)), a, b) for a, b in itertools.combinations(names, 2)),
        key=lambda t: t[0],
    )
    assert closest[0] > 0.02, f"{closest[1]} and {closest[2]} look alike (RMS {closest[0]:.3f})"


def test_composition_chains_segments_smoothly(choreographer):
    result = choreographer(parse_prompt("sit down, then wave your left paw twice, then spin around to the right"))
    assert [s.call.name for s in result.segments] == ["sit", "wave_paw", "spin"]
    m = result.motion
    assert np.abs(np.diff(m.states[:, 7:], axis=0)).max() < 0.3
    assert m.meta["behaviours"] == ["sit", "wave_paw", "spin"]


def test_seeds_vary_candidates_of_one_prompt_and_repeat_exactly(choreographer):
    p = parse_prompt("bow, then nod")
    a, b, c = (choreographer(p, seed=s).motion for s in (1, 1, 2))
    np.testing.assert_array_equal(a.states, b.states)
    assert a.num_frames != c.num_frames or not np.allclose(a.states, c.states)


def test_long_programs_are_compressed_to_15_seconds(choreographer):
    calls = [
        BehaviourCall("dance", repetitions=3),
        BehaviourCall("march", repetitions=3),
        BehaviourCall("spin", direction="left"),
    ]
    assert choreographer(Proposal.of(calls)).motion.duration <= MAX_CLIP_S


def test_a_prompt_with_nothing_to_play_is_a_clear_error(choreographer):
    empty = Proposal(behaviours=(), text="moonwalk")
    with pytest.raises(ChoreographyError, match="no known behaviour"):
        choreographer(empty)


def test_every_vocabulary_behaviour_has_its_primitive():
    from pipeline.generation.choreography.primitives import PRIMITIVES
    from pipeline.prompts.vocabulary import VOCABULARY

    assert sorted(PRIMITIVES) == sorted(b.name for b in VOCABULARY)
