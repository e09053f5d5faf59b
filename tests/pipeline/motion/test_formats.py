"""Every interchange format round-trips, the mocap import is verified against our FK, and bad files
fail with a clear error."""

from __future__ import annotations

import pickle

import numpy as np
import pytest
import torch

from pipeline import rotations as rot
from pipeline.motion import MotionError
from pipeline.motion.formats import MotionFormat, find_motion_files, read_motions, write_motion
from pipeline.motion.formats.ai4animation import foot_positions_local, read_ai4animation
from pipeline.motion.formats.quad_imaginarium import pose_axis_angle
from pipeline.motion.kinematics import body_trajectory
from pipeline.robot.kinematics import ForwardKinematics
from tests.conftest import MOCAP_DIR
from tests.pipeline.motion.helpers import pitching, spinning


@pytest.mark.parametrize("fmt", [MotionFormat.NATIVE, MotionFormat.BEYONDMIMIC, MotionFormat.QUAD_IMAGINARIUM])
def test_round_trip(go2, tmp_path, fmt):
    motion = spinning(go2)
    suffix = ".pkl" if fmt is MotionFormat.QUAD_IMAGINARIUM else ".npz"
    path = write_motion(motion, tmp_path / f"m{suffix}", fmt, go2)
    (back,) = read_motions(path)
    atol = 1e-12 if fmt is MotionFormat.NATIVE else 1e-6  # the other two store float32
    assert back.fps == motion.fps and back.num_frames == motion.num_frames
    np.testing.assert_allclose(back.root_pos, motion.root_pos, atol=atol)
    np.testing.assert_allclose(back.joint_pos, motion.joint_pos, atol=atol)
    assert rot.np_apply(rot.angle_between, back.root_quat, motion.root_quat).max() < 1e-3


def test_native_keeps_name_and_metadata(go2, tmp_path):
    motion = spinning(go2)
    motion.meta.update(prompt="spin around", instruction="Turn around")
    (back,) = read_motions(write_motion(motion, tmp_path / "m.npz", MotionFormat.NATIVE, go2))
    assert back.name == "spin" and back.meta == motion.meta


def test_beyondmimic_file_holds_body_states_in_mujoco_order(go2, tmp_path):
    motion = pitching(go2)
    path = write_motion(motion, tmp_path / "bm.npz", MotionFormat.BEYONDMIMIC, go2)
    data = np.load(path)
    keys = {"fps", "joint_pos", "joint_vel", "body_pos_w", "body_quat_w", "body_lin_vel_w", "body_ang_vel_w"}
    assert keys <= set(data.files)
    assert list(data["body_names"]) == list(go2.body_names)
    assert data["body_pos_w"].shape == (motion.num_frames, len(go2.body_names), 3)
    fk = ForwardKinematics(go2, dtype=torch.float64)(torch.tensor(motion.states))
    np.testing.assert_allclose(data["body_pos_w"], fk.pos.numpy(), atol=1e-6)
    bodies = body_trajectory(motion, go2)
    np.testing.assert_allclose(data["body_ang_vel_w"][:, 0], bodies.ang_vel[:, 0], atol=1e-5)


def test_quad_imaginarium_pickle_layout(go2, tmp_path):
    motions = [spinning(go2), pitching(go2)]
    from pipeline.motion.formats.quad_imaginarium import write_quad_imaginarium

    path = write_quad_imaginarium(motions, go2, tmp_path / "release.pkl")
    payload = pickle.loads(path.read_bytes())
    clip = payload["spin"]
    assert set(clip) == {"root_trans_offset", "root_rot", "dof", "pose_aa", "fps"}
    assert clip["pose_aa"].shape == (motions[0].num_frames, 13, 3)
    # root_rot is x y z w; pose_aa[0] is the root's rotation vector; a hinge body's is axis · angle.
    np.testing.assert_allclose(clip["root_rot"][:, 3], motions[0].root_quat[:, 0], atol=1e-6)
    aa = pose_axis_angle(motions[0], go2)
    np.testing.assert_allclose(aa[:, go2.body_names.index("FL_thigh"), 1], motions[0].joint_pos[:, 1])
    assert [m.name for m in read_motions(path)] == ["spin", "pitch"]


def test_pickles_that_carry_code_are_refused(tmp_path):
    path = tmp_path / "evil.pkl"
    path.write_bytes(pickle.dumps({"x": {"dof": print}}))
    with pytest.raises(MotionError, match="refusing"):
        read_motions(path)


def test_ai4animation_joint_order_is_verified_by_the_files_own_foot_positions(go2, mocap_files):
    fk = ForwardKinematics(go2, dtype=torch.float64)
    for path in mocap_files:
        motion = read_ai4animation(path)
        assert motion.fps == pytest.approx(1 / 0.01677)
        feet_world = fk.feet(torch.tensor(motion.states)).numpy()
        q = np.repeat(motion.root_quat[:, None], 4, axis=1)
        feet_local = rot.np_apply(rot.rotate_inverse, q, feet_world - motion.root_pos[:, None])
        error = np.linalg.norm(feet_local - foot_positions_local(path), axis=-1)
        assert error.max() < 0.01, f"{path.name}: feet off by {error.max():.4f} m"
        motion.check_joint_limits(go2.joint_limits)


def test_folders_expand_to_motion_files_only(mocap_files):
    found = find_motion_files([MOCAP_DIR])
    assert found == mocap_files  # LICENSE.txt is not mistaken for a clip


@pytest.mark.parametrize(
    ("name", "content", "message"),
    [
        ("a.npz", b"not a zip", "not a readable npz"),
        ("b.txt", b'{"Frames": [[1, 2]], "FrameDuration": 0.01}', "61 floats"),
        ("c.json", b"{ nope", "not an AMP motion JSON"),
        ("d.pkl", b"\x80\x04garbage", "not a readable motion pickle"),
        ("e.bvh", b"HIERARCHY", "unknown motion file type"),
    ],
)
def test_bad_files_fail_clearly(tmp_path, name, content, message):
    path = tmp_path / name
    path.write_bytes(content)
    with pytest.raises(MotionError, match=message):
        read_motions(path)


def test_npz_of_another_kind_is_rejected(tmp_path):
    path = tmp_path / "other.npz"
    np.savez(path, x=np.zeros(3))
    with pytest.raises(MotionError, match="neither"):
        read_motions(path)
