"""Screening: good clips pass; broken files and broken clips are rejected with the reason."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from pipeline.gates.screening import BuiltinScreener, Clip, load_clip, screen, screen_video
from pipeline.generation.backend import SimGenerator, film
from pipeline.motion import Motion
from pipeline.prompts.proposal import parse_prompt
from tests.chat_server import ChatServer
from tests.pipeline.gates import clips


def test_generated_clips_pass_with_their_scores(good_clip, other_clip):
    for clip, _, _ in (good_clip, other_clip):
        decision = BuiltinScreener().screen(clip)
        assert decision.passed, decision.reason
        assert decision.scores["max_camera_shift_px"] < 0.5 and decision.scores["edge_frames"] == 0
        assert decision.scores["max_stall_jump_ratio"] < 1.0  # both hold still, easing in and out


@pytest.mark.parametrize(
    ("corrupt", "reason"),
    [
        (lambda c: clips.recoloured(c.frames, c.background, len(c.frames) // 2), "appearance changes"),
        (lambda c: clips.warped(c.frames, c.background, len(c.frames) // 2), "grows"),
        (lambda c: clips.shaken(c.frames, len(c.frames) // 2), "camera or background moves"),
        (lambda c: np.repeat(c.frames[:1], len(c.frames), axis=0), "no motion"),
        (lambda c: clips.stalled(c.frames, len(c.frames) // 2, 12), "frozen frames"),  # 0.5 s, mid-turn
    ],
    ids=["recoloured", "warped", "camera-shaken", "frozen", "stalled"],
)
def test_broken_clips_are_rejected_with_the_reason(good_clip, corrupt, reason, tmp_path):
    clip, _, _ = good_clip
    broken = corrupt(clip)
    decision = BuiltinScreener().screen(replace(clip, frames=broken))
    assert not decision.passed and reason in decision.reason, decision.reason


def test_a_pose_held_to_the_end_is_no_stall_even_when_the_last_frame_differs(good_clip):
    """A good clip may end on a held pose; the encoder's last frame can still differ from the one before
    (seen on a filmed "bow"). Frozen frames jump ahead into a robot that moves; this jumps into nothing."""
    clip, _, _ = good_clip
    held = clips.stalled(clip.frames, len(clip.frames) // 2, len(clip.frames))
    held[-1] = np.clip(held[-1].astype(np.int16) + 3, 0, 255).astype(np.uint8)
    decision = BuiltinScreener().screen(replace(clip, frames=held))
    assert decision.scores["max_stall_jump_ratio"] == 0.0 and "frozen" not in decision.reason, decision.reason


def test_a_robot_that_sets_off_briskly_from_standing_is_no_stall(go2, tmp_path):
    """The README's first command, run again, filmed this prompt at seed 12 (half size): it stands still for 0.75 s,
    then its trot's first step changes the picture 2× the median of the alternating steps after it. That is the
    robot setting off, not a freeze: there was no motion before it to interrupt. A freeze inside the motion is
    still caught (the "stalled" case above)."""
    made = SimGenerator(go2).generate(
        parse_prompt("trots in place, then pounces forward playfully"), None, go2.canonical_camera.scaled(0.5), 12,
        tmp_path,
    )  # fmt: skip
    clip = load_clip(go2, made.video, made.meta_path)
    decision = BuiltinScreener().screen(clip)
    assert decision.passed, decision.reason
    assert decision.scores["max_stall_jump_ratio"] < 1.0


def test_a_robot_leaving_the_frame_is_cut_off(go2, good_clip, tmp_path):
    _, truth, made = good_clip
    out = clips.walking_out(truth, len(truth) // 2)
    left = film(go2, Motion(out, made.meta.fps), go2.canonical_camera, tmp_path)
    decision = screen_video(go2, left.video, left.meta_path, [BuiltinScreener()])
    assert not decision.passed and "cut off at the frame edge" in decision.reason, decision.reason


@pytest.mark.parametrize(
    ("damage", "reason"),
    [
        ("dropped", "metadata says"),
        ("truncated", "unreadable video"),
        ("fps", "fps, metadata says"),
        ("resolution", "metadata says"),
        ("missing", "no such video"),
    ],
)
def test_faulty_files_are_rejected_not_crashed(go2, good_clip, damage, reason, tmp_path):
    clip, _, made = good_clip
    if damage == "dropped":
        video, meta = clips.write_clip(clip.frames[::2], clip.meta, tmp_path)
        meta.write_text(
            meta.read_text().replace(f'"num_frames": {len(clip.frames[::2])}', f'"num_frames": {len(clip.frames)}')
        )
    elif damage == "truncated":
        video, meta = tmp_path / "video.mp4", made.meta_path
        video.write_bytes(made.video.read_bytes()[:2000])
    elif damage == "fps":
        video, meta = made.video, clip.meta.__class__(**{**clip.meta.__dict__, "fps": 30.0}).write(tmp_path / "m.json")
    elif damage == "resolution":
        camera = {**clip.meta.camera, "width": 640}
        video, meta = made.video, replace(clip.meta, width=640, camera=camera).write(tmp_path / "m.json")
    else:
        video, meta = tmp_path / "nothing.mp4", made.meta_path
    decision = screen_video(go2, video, meta, [BuiltinScreener()])
    assert not decision.passed and reason in decision.reason, decision.reason


class _Never:
    name = "never"

    def screen(self, clip: Clip):
        raise AssertionError("a later screener must not see a clip that already failed")


def test_screening_stops_at_the_first_failure(good_clip):
    clip, _, _ = good_clip
    frozen = replace(clip, frames=np.repeat(clip.frames[:1], 8, axis=0))
    assert not screen(frozen, [BuiltinScreener(), _Never()]).passed


def test_the_vlm_judge_scores_sampled_frames(good_clip):
    from pipeline.chat import ChatClient
    from pipeline.gates.vlm_judge import VLMJudge

    clip, _, _ = good_clip
    good = {"identity_consistency": 9, "naturalness": 8, "prompt_alignment": 7, "comment": "fine"}
    bad = {"identity_consistency": 3, "naturalness": 8, "prompt_alignment": 7, "comment": "two robots"}
    server = ChatServer([(200, "not json", 0), (200, bad, 0)], default=good)
    try:
        judge = VLMJudge(ChatClient(server.url, "tiny-vlm", backoff_s=0.01), frames=4)
        rejected = judge.screen(clip)  # the malformed reply is retried, then the bad scores count
        accepted = judge.screen(clip)
    finally:
        server.close()
    assert not rejected.passed and "identity consistency 3" in rejected.reason and "two robots" in rejected.reason
    assert accepted.passed and accepted.scores["vlm_naturalness"] == 8
    content = server.requests[-1]["body"]["messages"][0]["content"]
    assert [c["type"] for c in content] == ["text"] + ["image_url"] * 4
    assert content[1]["image_url"]["url"].startswith("data:image/jpeg;base64,")
    assert clip.meta.prompt["text"] in content[0]["text"]
