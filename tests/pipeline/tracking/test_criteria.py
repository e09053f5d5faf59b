"""The tracking gate's verdict from episode errors: absolute limits on means and peaks, each error's worst
second held to standing still's on the clip, and a share of episodes that must succeed."""

from __future__ import annotations

import pytest
import torch

from pipeline.tracking.criteria import ERRORS, PEAKS, WORST_SECOND, TrackedLevels, TrackingCriteria, judge
from pipeline.tracking.evaluate import _worst_window

CRITERIA = TrackingCriteria()


def episode(scale: float = 1.0, **errors: float) -> dict[str, float]:
    """An episode that completed with every error at ``scale`` of its tracked level (worst second = mean)."""
    row = {"completed": 1.0}
    for name in ERRORS:
        row[name] = row[WORST_SECOND[name]] = scale * getattr(CRITERIA.tracked, name)
    row |= dict.fromkeys(PEAKS, 1.0)
    return row | errors


def test_absolute_limits_hold_the_means_and_peaks_and_let_the_root_drift_with_the_path():
    limits = CRITERIA.limits(path_m=2.0, standing=None)
    assert limits["mpjpe_deg"] == CRITERIA.max_mpjpe_deg and limits["peak_ori_deg"] == CRITERIA.max_peak_ori_deg
    assert limits["mrpe_cm"] == pytest.approx(CRITERIA.max_mrpe_cm + 2.0 * CRITERIA.max_mrpe_cm_per_m)
    assert not any(name in limits for name in WORST_SECOND.values())  # no yardstick, no relative limit


def test_a_worst_second_may_be_half_of_standing_stills_or_the_tracked_level_whichever_is_larger():
    standing = episode(10.0)  # standing still errs 10x the tracked levels in its worst second
    limits = CRITERIA.limits(0.0, standing)
    assert limits[WORST_SECOND["mpjpe_deg"]] == pytest.approx(5.0 * TrackedLevels().mpjpe_deg)
    barely = CRITERIA.limits(0.0, episode(0.5))  # a clip standing still nearly tracks
    assert barely[WORST_SECOND["mroe_deg"]] == TrackedLevels().mroe_deg


def test_standing_still_is_rejected_on_a_clip_that_moves_and_a_tracking_policy_accepted():
    standing = episode(4.0)
    assert not judge([standing], CRITERIA, 0.0, standing).accepted
    tracking = [episode(1.0)] * 16
    verdict = judge(tracking, CRITERIA, 0.0, standing)
    assert verdict.accepted and verdict.success_share == 1.0 and verdict.reason == ""


def test_a_rejection_names_the_error_its_value_and_its_limit():
    standing = episode(4.0)
    drifting = episode(1.0, **{WORST_SECOND["mrpe_cm"]: 9.0})  # 9 cm > max(3 cm, half of standing's 12 cm)
    verdict = judge([drifting] * 16, CRITERIA, 0.0, standing)
    assert not verdict.accepted and verdict.worst == WORST_SECOND["mrpe_cm"]
    assert verdict.reason.startswith("worst-second MRPE over 6.0 cm in 16 of 16 episodes (median 9.0 cm, worst 9.0")


def test_a_motion_passes_when_enough_of_its_episodes_do_and_falls_are_named_as_falls():
    standing = episode(4.0)
    one_bad = [episode(1.0)] * 15 + [episode(1.0, peak_joint_deg=45.0)]
    assert judge(one_bad, CRITERIA, 0.0, standing).accepted  # 15 of 16 ≥ 90 %
    two_bad = [episode(1.0)] * 14 + [episode(1.0, peak_joint_deg=45.0)] * 2
    verdict = judge(two_bad, CRITERIA, 0.0, standing)  # named by what failed, not by the median's worst
    assert not verdict.accepted and verdict.reason.startswith("peak joint error over 30.0° in 2 of 16 episodes")
    falls = [episode(1.0, completed=0.0)] * 4 + [episode(1.0)] * 12
    verdict = judge(falls, CRITERIA, 0.0, standing)
    assert not verdict.accepted and verdict.reason.startswith("terminated (fell or lost the reference) in 4 of 16")
    assert verdict.completed_share == 0.75


def test_criteria_refuse_nonsense():
    with pytest.raises(ValueError):
        TrackingCriteria(min_success_share=0.0)
    with pytest.raises(ValueError):
        TrackingCriteria(episodes=0)


def test_the_worst_second_is_the_largest_one_second_mean_within_each_episode():
    values = torch.tensor([[1.0, 1.0], [1.0, 3.0], [5.0, 3.0], [1.0, 9.0], [1.0, 0.0]])  # (steps, envs)
    steps = torch.tensor([5.0, 3.0])  # the second episode ended after 3 steps (its 9 comes later)
    assert _worst_window(values, steps, window=2).tolist() == [3.0, 3.0]
    short = _worst_window(values, torch.tensor([5.0, 1.0]), window=2)  # shorter than a window: its mean
    assert short.tolist() == [3.0, 1.0]
