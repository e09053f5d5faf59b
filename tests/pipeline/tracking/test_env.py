"""The batched env on warp's CPU device: layout, resets, packing, terminations, the standing case."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from pipeline.motion import Motion
from pipeline.tracking.config import EnvConfig
from pipeline.tracking.env import TrackingEnv
from pipeline.tracking.evaluate import evaluate
from pipeline.tracking.sampling import AdaptiveSampler


def _zero_policy(obs):
    return torch.zeros(obs.batch_size[0], 12)


def test_a_standing_reference_is_tracked_by_zero_actions(go2, standing):
    """Action 0 follows the reference's joints, trimmed for the PD's sag under the robot's weight."""
    env = TrackingEnv(go2, [standing], EnvConfig(envs_per_motion=2).evaluation(2))
    (result,) = evaluate(env, [_zero_policy])
    assert result.completed_share == 1.0 and all(e["steps"] == standing.num_frames - 1 for e in result.episodes)
    assert result.mpjpe_deg < 1.0 and result.mrpe_cm < 2.5 and result.mroe_deg < 1.0, result.summary()


def test_the_simulated_robot_stands_at_its_default_root_height(go2, standing):
    """The reference's standing height is the simulator's: its soft foot contacts sink the feet ~1.3 cm, and a
    reference that stands higher (the foot spheres merely touching the floor) is one no policy can match."""
    env = TrackingEnv(go2, [standing], EnvConfig(envs_per_motion=1).deterministic())
    env.reset_all()
    for _ in range(50):
        env.step(torch.zeros(1, env.num_actions))
    root_z = float(env.sim.body_pos()[0, go2.anchor_index, 2])
    assert root_z == pytest.approx(go2.description.default_pose.root_height, abs=0.002)
    (still,) = evaluate(env, [_zero_policy])
    assert still.mbpe_mm < 3.0 and still.mfpe_mm < 5.0, still.summary()  # no offset left to err by


def test_without_the_trim_the_pd_sags_under_the_robots_weight(go2, standing):
    env = TrackingEnv(go2, [standing], EnvConfig(envs_per_motion=1).deterministic())
    assert float(env.trim.abs().max()) > 0.1  # the calves sag ~8° at kp 40
    env.trim.zero_()
    (sagging,) = evaluate(env, [_zero_policy])
    assert sagging.mpjpe_deg > 2.0, sagging.summary()


def test_solver_caps_reach_the_physics_and_a_standing_robot_stays_tracked(go2, standing):
    config = EnvConfig(envs_per_motion=2, solver_iterations=10, solver_ls_iterations=20).evaluation(2)
    env = TrackingEnv(go2, [standing], config)
    assert (env.sim.mj_model.opt.iterations, env.sim.mj_model.opt.ls_iterations) == (10, 20)
    assert (env.sim.model.opt.iterations, env.sim.model.opt.ls_iterations) == (10, 20)
    capped = env.sim.mjw.OverflowType.ITERATIONS | env.sim.mjw.OverflowType.LS_ITERATIONS
    assert not env.sim.model.opt.warn_overflow & capped  # reaching a chosen cap prints nothing
    (result,) = evaluate(env, [_zero_policy])
    assert result.completed_share == 1.0 and result.mpjpe_deg < 1.0, result.summary()


def test_only_the_chosen_solver_cap_is_silenced(go2, standing):
    env = TrackingEnv(go2, [standing], EnvConfig(envs_per_motion=2, solver_iterations=10, solver_ls_iterations=None))
    warned, kinds = env.sim.model.opt.warn_overflow, env.sim.mjw.OverflowType
    assert not warned & kinds.ITERATIONS and warned & kinds.LS_ITERATIONS  # the model's own line-search limit


def test_observations_follow_the_recorded_layout(go2, standing):
    env = TrackingEnv(go2, [standing], EnvConfig(envs_per_motion=2).deterministic(2))
    obs = env.get_observations()
    sizes = env.observation_sizes()
    assert obs["policy"].shape == (2, sum(sizes.values()))
    assert obs["critic"].shape == (2, sum(sizes.values()) + 9 * len(go2.body_names))
    at = 0
    parts = {}
    for name, size in sizes.items():
        parts[name] = obs["policy"][:, at : at + size]
        at += size
    # Reset onto the reference: its anchor sits on the robot's, the joints are the default pose.
    assert torch.allclose(parts["reference_anchor_pos_b"], torch.zeros(2, 3), atol=1e-4)
    assert torch.allclose(parts["reference_anchor_ori_b"], torch.tensor([1.0, 0, 0, 1, 0, 0]).expand(2, 6), atol=1e-4)
    assert torch.allclose(parts["joint_pos_rel"], torch.zeros(2, 12), atol=1e-5)
    assert torch.allclose(parts["reference_joint_pos"], torch.tensor(go2.default_state()[7:], dtype=torch.float32))


def test_several_motions_share_one_simulator(go2, standing):
    crouch = standing.states.copy()
    crouch[:, 2] -= 0.05
    crouch[:, [8, 11, 14, 17]] += 0.3
    crouch[:, [9, 12, 15, 18]] -= 0.5
    motions = [standing, Motion(crouch, 50.0, name="crouch")]
    env = TrackingEnv(go2, motions, EnvConfig(envs_per_motion=3).evaluation(3))
    assert env.motion_of.tolist() == [0, 0, 0, 1, 1, 1] and env.slices == [slice(0, 3), slice(3, 6)]
    joints = env.sim.joint_pos()
    assert torch.allclose(joints[:3], torch.tensor(standing.states[0, 7:], dtype=torch.float32), atol=1e-5)
    assert torch.allclose(joints[3:], torch.tensor(crouch[0, 7:], dtype=torch.float32), atol=1e-5)


def test_a_reference_the_robot_cannot_follow_terminates(go2, standing):
    flying = standing.states.copy()
    flying[20:, 2] += np.linspace(0, 1.0, len(flying) - 20)  # the reference rises a metre into the air
    env = TrackingEnv(go2, [Motion(flying, 50.0, name="fly")], EnvConfig(envs_per_motion=1).evaluation(1))
    (result,) = evaluate(env, [_zero_policy])
    (episode,) = result.episodes
    assert episode["completed"] == 0.0 and 20 < episode["steps"] < len(flying) - 1


def test_terminations_are_the_robots_own_unless_chosen(go2, standing):
    from pipeline.robot.description import BEYONDMIMIC_TERMINATIONS

    robot_sized = TrackingEnv(go2, [standing], EnvConfig(envs_per_motion=1).deterministic())
    assert robot_sized.limits == go2.description.terminations
    assert robot_sized.limits.anchor_height_m < 0.5 * go2.description.default_pose.root_height  # not a humanoid's
    paper = TrackingEnv(go2, [standing], EnvConfig(envs_per_motion=1, terminations="beyondmimic").deterministic())
    assert paper.limits == BEYONDMIMIC_TERMINATIONS


def test_a_robot_that_loses_its_reference_terminates(go2, standing):
    sliding = standing.states.copy()
    sliding[:, 0] += np.linspace(0.0, 1.5, len(sliding))  # the reference walks off without the robot
    env = TrackingEnv(go2, [Motion(sliding, 50.0, name="off")], EnvConfig(envs_per_motion=1).deterministic())
    env.reset_all()
    for _ in range(len(sliding) - 1):
        env.step(torch.zeros(1, 12))
        if env.last_terminated.any():
            break
    assert env.last_terms["Termination/anchor_position"].item() == 1.0


def test_the_motors_torque_speed_envelope_bounds_every_physics_step(go2, standing):
    from pipeline.robot.motors import torque_bounds

    motors = go2.description.motors
    peak, limit = torch.tensor([45.0]), torch.tensor([15.7])
    lo, hi = torque_bounds(peak, torch.tensor([0.0, 7.85, 11.8, 15.7, 20.0, -15.7]), limit, motors)
    assert hi.tolist() == pytest.approx([45.0, 45.0, 22.4, 0.0, 0.0, 45.0], abs=0.1)  # drive falls to 0 at the limit
    assert lo.tolist() == pytest.approx([-45.0, -45.0, -45.0, -45.0, -45.0, 0.0], abs=0.1)  # braking stays whole
    env = TrackingEnv(go2, [standing], EnvConfig(envs_per_motion=2).deterministic(2))
    env.sim.qvel[:, env.sim.dof_adr] = torch.tensor([[31.0] * 12, [-31.0] * 12])  # every joint past its limit
    env.sim.apply_motor_envelope()  # as before each physics step
    rng = env.sim.forcerange[:, env.sim.ctrl_index]
    assert (rng[0, :, 1] == 0).all() and (rng[1, :, 0] == 0).all()  # no torque left to drive them further
    assert torch.allclose(rng[0, :, 0], -env.sim.torque_max) and torch.allclose(rng[1, :, 1], env.sim.torque_max)


def test_only_the_envs_that_end_are_reset(go2, standing):
    high = standing.states.copy()
    high[1:, 2] += 1.0  # from frame 1 on, a metre up: its env terminates on the first step
    env = TrackingEnv(go2, [Motion(high, 50.0, name="high"), standing], EnvConfig(envs_per_motion=1).evaluation(1))
    env.frame[1] = 10  # the standing env is mid-episode
    env.sim.qpos[1, 0] += 0.01
    x_before = float(env.sim.qpos[1, 0])
    _, _, dones, _ = env.step(torch.zeros(2, 12))
    assert dones.tolist() == [True, False]
    assert env.frame.tolist() == [0, 11] and env.episode_length_buf.tolist() == [0, 1]
    assert abs(float(env.sim.qpos[1, 0]) - x_before) < 0.01  # kept its own state, not the reference's
    assert abs(float(env.sim.qpos[0, 2]) - standing.states[0, 2]) < 1e-6  # restarted at frame 0


def test_training_resets_are_randomised_and_start_anywhere(go2, standing):
    env = TrackingEnv(go2, [standing], EnvConfig(envs_per_motion=8), seed=3)
    assert len(set(env.frame.tolist())) > 1
    spread = env.sim.qpos[:, :2].std(0)
    assert (spread > 1e-3).all()
    friction = env.sim.geom_friction[:, 0, 0]
    assert friction.min() >= 0.3 and friction.max() <= 1.6 and friction.std() > 0.01


def test_pushes_kick_only_the_envs_that_are_due_and_rearm_their_timers(go2, standing):
    from dataclasses import replace

    env = TrackingEnv(go2, [standing], replace(EnvConfig(envs_per_motion=4), push_interval_s=(1.0, 2.0)), seed=1)
    env.push_timer[:] = torch.tensor([0.01, 5.0, 0.01, 5.0])  # envs 0 and 2 are due this step
    before = env.sim.qvel[:, :2].clone()
    env._push()
    kicked = (env.sim.qvel[:, :2] - before).norm(dim=1)
    assert (kicked[[0, 2]] > 0).all() and (kicked[[1, 3]] == 0).all()
    assert (kicked <= 0.5 * 2**0.5 + 1e-6).all()  # within push_velocity per axis
    assert ((env.push_timer[[0, 2]] >= 1.0) & (env.push_timer[[0, 2]] <= 2.0)).all()
    assert torch.allclose(env.push_timer[[1, 3]], torch.tensor([5.0 - env.dt] * 2))
    calm = TrackingEnv(go2, [standing], EnvConfig(envs_per_motion=2).evaluation(2))
    calm.push_timer[:] = 0.0
    before = calm.sim.qvel.clone()
    calm._push()
    assert torch.equal(calm.sim.qvel, before)  # evaluation: no pushes ...
    assert calm.cfg.randomise_physics and calm.cfg.noise  # ... but randomised friction and mass, and noise


def test_adaptive_sampling_starts_more_often_before_failures():
    sampler = AdaptiveSampler(torch.tensor([500]), frames_per_bin=50, uniform_share=0.1, decay=0.5)
    motion = torch.zeros(200, dtype=torch.long)
    for _ in range(5):
        sampler.record(motion, torch.full((200,), 310), torch.ones(200, dtype=torch.bool))  # failures in bin 6
    p = sampler.probabilities()[0]
    assert p.argmax() == 6 and p[5] > p[2] and p[4] > p[2]  # the bin of failure, then those just before
    assert p.min() > 0 and torch.isclose(p.sum(), torch.tensor(1.0))
    frames = sampler.sample(torch.zeros(1000, dtype=torch.long), torch.Generator().manual_seed(0))
    share = ((frames >= 200) & (frames < 350)).float().mean()
    assert share > 0.6 and frames.max() <= 498
    bins = sampler.sample(torch.zeros(20000, dtype=torch.long), torch.Generator().manual_seed(1)) // 50
    drawn = torch.bincount(bins, minlength=10).float() / len(bins)
    assert torch.allclose(drawn, p, atol=0.015)  # draws follow the probabilities, bin by bin


def _held_tensors(env: TrackingEnv) -> dict[str, int]:
    held = {}
    for owner, name in ((env, "env"), (env.sim, "sim"), (env.sampler, "sampler"), (env.ref, "ref")):
        for attr, value in vars(owner).items():
            if isinstance(value, torch.Tensor) and not attr.startswith("last_"):
                held[f"{name}.{attr}"] = value.data_ptr()
    return held


def test_a_step_works_in_place_so_that_one_cuda_graph_can_replay_it(go2, standing):
    # A captured step reads and writes the buffers it saw when captured: a step that rebound one
    # (``self.x = ...`` instead of ``self.x.copy_(...)``) would leave the graph on a stale copy.
    high = standing.states.copy()
    high[5:, 2] += 1.0  # every env terminates and resets within a few steps
    env = TrackingEnv(go2, [Motion(high, 50.0, name="high")], EnvConfig(envs_per_motion=4), seed=1)
    before = _held_tensors(env)
    resets = 0
    for _ in range(12):
        _, _, dones, _ = env.step(torch.randn(4, 12) * 0.3)
        resets += int(dones.sum())
    assert resets > 0
    assert _held_tensors(env) == before


def test_a_compiled_step_matches_the_op_by_op_step(go2, standing):
    # torch.compile fuses the rewards, terminations, metrics and observations; the draws and resets stay
    # eager, so with one seed both envs see the same randomisation and must agree step for step.
    high = standing.states.copy()
    high[8:, 2] += 1.0  # terminations and resets within the compared steps
    motion = Motion(high, 50.0, name="high")
    fused, eager = (
        TrackingEnv(go2, [motion], EnvConfig(envs_per_motion=4, compile=on), seed=3) for on in (True, False)
    )
    assert fused._judge is not fused._judge_eager and eager._judge == eager._judge_eager
    g = torch.Generator().manual_seed(0)
    resets = 0
    for _ in range(14):
        actions = torch.randn(4, 12, generator=g) * 0.3
        (obs_f, rew_f, done_f, extras_f), (obs_e, rew_e, done_e, extras_e) = fused.step(actions), eager.step(actions)
        torch.testing.assert_close(obs_f["critic"], obs_e["critic"], atol=1e-4, rtol=1e-4)
        torch.testing.assert_close(obs_f["policy"], obs_e["policy"], atol=1e-4, rtol=1e-4)
        torch.testing.assert_close(rew_f, rew_e, atol=1e-5, rtol=1e-4)
        assert torch.equal(done_f, done_e) and torch.equal(extras_f["time_outs"], extras_e["time_outs"])
        for key in eager.last_metrics:
            torch.testing.assert_close(fused.last_metrics[key], eager.last_metrics[key], atol=1e-5, rtol=1e-4)
        resets += int(done_e.sum())
    assert resets > 0
