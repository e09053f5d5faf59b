"""The batched tracking environment (rsl-rl-lib's VecEnv): several motions share one simulator.

Env ``i`` tracks motion ``motion_of[i]``; envs of one motion are contiguous, so each motion's policy
sees its own slice (``slices``). With ``worlds`` instead, one policy (the universal tracker) acts in every
world and each episode draws its motion anew, more often the motions where episodes fail
(``AdaptiveSampler.sample_motions``). One ``step`` advances every world by one 50 Hz policy step. On a GPU
the whole step can be one CUDA graph (``EnvConfig.cuda_graph``, ``capture``): every buffer the step
touches is persistent and updated in place, and nothing in it waits on the GPU.
"""

from __future__ import annotations

import torch
from tensordict import TensorDict

from pipeline import rotations as rot
from pipeline.motion import Motion
from pipeline.robot.model import Robot
from pipeline.tracking import terms
from pipeline.tracking.capture import CapturedStep
from pipeline.tracking.config import EnvConfig
from pipeline.tracking.reference import POLICY_FPS, ReferenceMotions
from pipeline.tracking.sampling import AdaptiveSampler
from pipeline.tracking.sim import TrackingSim, standing_trim

OBSERVATION_LAYOUT = (
    ("reference_joint_pos", "J"),
    ("reference_joint_vel", "J"),
    ("reference_anchor_pos_b", 3),
    ("reference_anchor_ori_b", 6),
    ("base_lin_vel_b", 3),
    ("base_ang_vel_b", 3),
    ("joint_pos_rel", "J"),
    ("joint_vel", "J"),
    ("last_action", "J"),
)


def future_term(steps_ahead: int) -> str:
    """The observation term of the reference ``steps_ahead`` policy steps ahead (``terms.reference_ahead``)."""
    return f"reference_ahead_{steps_ahead}"


class TrackingEnv:
    def __init__(
        self,
        robot: Robot,
        motions: list[Motion],
        config: EnvConfig,
        device: str = "cpu",
        seed: int = 0,
        worlds: int | None = None,
    ):
        if config.envs_per_motion < 1 or not motions or (worlds is not None and worlds < 1):
            raise ValueError("a tracking env needs at least one motion and one env per motion")
        if abs(config.sim_dt * config.decimation * POLICY_FPS - 1) > 1e-6:
            raise ValueError("sim_dt × decimation must be the 50 Hz policy step")
        self.robot, self.cfg = robot, config
        self.device = torch.device(device)
        per = config.envs_per_motion
        self.universal = worlds is not None
        self.num_envs = worlds if worlds is not None else per * len(motions)
        self.num_actions = len(robot.description.joints)
        self.generator = torch.Generator(device=self.device).manual_seed(seed)
        solver = (config.solver_iterations, config.solver_ls_iterations)
        self.sim = TrackingSim(robot, self.num_envs, config.sim_dt, config.decimation, device, solver)
        self.ref = ReferenceMotions.build(robot, motions, self.device)
        if self.universal:
            self.envs_per_motion = 0  # none fixed: each episode draws its motion
            self.motion_of = torch.zeros(self.num_envs, dtype=torch.long, device=self.device)
            self.slices = [slice(0, self.num_envs)]
        else:
            self.envs_per_motion = per
            self.motion_of = torch.arange(len(motions), device=self.device).repeat_interleave(per)
            self.slices = [slice(m * per, (m + 1) * per) for m in range(len(motions))]
        self.max_episode_length = int(self.ref.length.max())
        self.episode_length_buf = torch.zeros(self.num_envs, dtype=torch.long, device=self.device)
        self.frame = torch.zeros(self.num_envs, dtype=torch.long, device=self.device)
        self.dt = config.sim_dt * config.decimation
        self.sampler = AdaptiveSampler(
            self.ref.length,
            round(config.sampling_bin_s * POLICY_FPS),
            config.sampling_uniform_share,
            config.sampling_decay,
        )
        d = robot.description
        self.default_joint_pos = torch.tensor(d.default_pose.joints, dtype=torch.float32, device=self.device)
        self.action_scale = d.tracking.action_scale
        self.limits = config.termination_limits(d.terminations)
        # Every PD target carries the standing trim, so that action 0 holds a pose instead of sagging under it.
        self.trim = torch.tensor(standing_trim(robot, config.sim_dt), dtype=torch.float32, device=self.device)
        self.joint_limits = torch.as_tensor(robot.joint_limits, dtype=torch.float32, device=self.device)
        self.anchor = robot.anchor_index
        foot_body, foot_offset = robot.point_indices(d.feet)
        self.foot_body = torch.as_tensor(foot_body, device=self.device)
        self.foot_offset = torch.as_tensor(foot_offset, dtype=torch.float32, device=self.device)
        self.end_bodies = self.foot_body  # the calves carry the feet
        self.actions = torch.zeros(self.num_envs, self.num_actions, device=self.device)
        self.last_actions = torch.zeros_like(self.actions)
        self._action_in = torch.zeros_like(self.actions)  # the step's input, copied in before each step
        self.push_timer = torch.zeros(self.num_envs, device=self.device)
        self._prev_pos, self._prev_quat = self.sim.body_pos().clone(), self.sim.body_quat().clone()
        c = self.cfg  # the actor's observation noise half-widths, per column of the layout
        scales = {"reference_anchor_pos_b": c.noise_anchor_pos, "reference_anchor_ori_b": c.noise_anchor_ori,
                  "base_lin_vel_b": c.noise_lin_vel, "base_ang_vel_b": c.noise_ang_vel,
                  "joint_pos_rel": c.noise_joint_pos, "joint_vel": c.noise_joint_vel}  # fmt: skip
        self._noise_width = torch.cat(
            [torch.full((size,), scales.get(name, 0.0)) for name, size in self.observation_sizes().items()]
        ).to(self.device)
        # The step's deterministic arithmetic (≈ 600 of its ≈ 800 kernels) fused by inductor; the draws from
        # our generator, the resets and the physics stay as they are.
        fuse = (lambda fn: torch.compile(fn, dynamic=False)) if config.compile else (lambda fn: fn)
        self._judge, self._clean_observations = fuse(self._judge_eager), fuse(self._clean_observations_eager)
        self._step = CapturedStep(self._advance, self.device, (self.generator,), enabled=config.cuda_graph)
        self.reset_all()

    # --- reference and robot bodies -----------------------------------------------------------
    def _ref_bodies(self, velocities: bool = True) -> terms.Bodies:
        idx = self.ref.index(self.motion_of, self.frame)
        r = self.ref
        if not velocities:
            return terms.Bodies(r.body_pos[idx], r.body_quat[idx])
        return terms.Bodies(r.body_pos[idx], r.body_quat[idx], r.body_lin_vel[idx], r.body_ang_vel[idx])

    def _robot_bodies(self, velocities: bool = True) -> terms.Bodies:
        pos, quat = self.sim.body_pos(), self.sim.body_quat()
        if not velocities:
            return terms.Bodies(pos, quat)
        # Body velocities by finite difference over the policy step (reset envs start from rest).
        lin = (pos - self._prev_pos) / self.dt
        ang = rot.log(rot.multiply(quat, rot.conjugate(self._prev_quat))) / self.dt
        return terms.Bodies(pos, quat, lin, ang)

    def _feet(self, bodies: terms.Bodies) -> torch.Tensor:
        q = bodies.quat[:, self.foot_body]
        return bodies.pos[:, self.foot_body] + rot.rotate(q, self.foot_offset.expand(len(q), -1, -1))

    # --- resets ---------------------------------------------------------------------------------
    def reset_all(self) -> None:
        self._reset(torch.ones(self.num_envs, dtype=torch.bool, device=self.device))

    def _reset(self, envs: torch.Tensor) -> None:
        """Reset the envs where the (N,) mask ``envs`` is set. Masked, not indexed: new starts are drawn
        for every env and kept where due, so the step never waits for the GPU to say which envs ended."""
        cfg, g, n = self.cfg, self.generator, self.num_envs
        mask, column = envs, envs.unsqueeze(1)
        if self.universal:
            self.motion_of.copy_(torch.where(mask, self.sampler.sample_motions(n, g), self.motion_of))
        motion = self.motion_of
        frame = self.sampler.sample(motion, g) if cfg.randomise else torch.zeros_like(motion)
        frame = torch.where(mask, frame, self.frame)
        self.frame.copy_(frame)  # in place: runners hold views of the env's buffers
        idx = self.ref.index(motion, frame)
        state = self.ref.root_state[idx].clone()
        lin_vel = self.ref.body_lin_vel[idx, self.anchor].clone()
        ang_vel_w = self.ref.body_ang_vel[idx, self.anchor].clone()
        joint_vel = self.ref.joint_vel[idx].clone()
        if cfg.randomise:
            noise = self._uniform
            state[:, :2] += noise(n, 2, scale=cfg.reset_pos)
            state[:, 2] += noise(n, scale=cfg.reset_pos / 5)
            rpy = torch.stack(
                [noise(n, scale=cfg.reset_rot), noise(n, scale=cfg.reset_rot), noise(n, scale=2 * cfg.reset_rot)], -1
            )
            state[:, 3:7] = rot.normalize(rot.multiply(rot.exp(rpy), state[:, 3:7]))
            state[:, 7:] = torch.clamp(
                state[:, 7:] + noise(n, self.num_actions, scale=cfg.reset_joint), *self.joint_limits.T
            )
            lin_vel += noise(n, 3, scale=cfg.reset_lin_vel)
            ang_vel_w += noise(n, 3, scale=cfg.reset_ang_vel)
            self._rearm_push(mask)
        if cfg.randomise_physics:
            self.sim.randomise_physics(mask, cfg.friction_range, cfg.base_mass_scale, g)
        self.sim.set_state(mask, state, lin_vel, rot.rotate_inverse(state[:, 3:7], ang_vel_w), joint_vel)
        self.episode_length_buf.masked_fill_(mask, 0)
        self.actions.masked_fill_(column, 0.0)
        self.last_actions.masked_fill_(column, 0.0)
        self.sim.forward()
        pos, quat = self.sim.body_pos(), self.sim.body_quat()
        # Start from the reference's velocity, so that the first finite difference is not a jolt.
        bodies = column.unsqueeze(2)
        self._prev_pos.copy_(torch.where(bodies, pos - self.ref.body_lin_vel[idx] * self.dt, self._prev_pos))
        self._prev_quat.copy_(torch.where(bodies, quat, self._prev_quat))

    def _push(self) -> None:
        if not self.cfg.randomise:
            return
        # Masked rather than indexed: no host round trip (a GPU sync) to learn which envs are due.
        self.push_timer -= self.dt
        due = self.push_timer <= 0
        kick = self._uniform(self.num_envs, 2, scale=self.cfg.push_velocity)
        r = self.sim.root
        self.sim.qvel[:, r : r + 2] += kick * due.unsqueeze(1)
        self._rearm_push(due)

    def _rearm_push(self, envs: torch.Tensor) -> None:
        """A fresh push interval for the envs where the (N,) mask is set."""
        lo, hi = self.cfg.push_interval_s
        fresh = lo + torch.rand(self.num_envs, device=self.device, generator=self.generator) * (hi - lo)
        self.push_timer.copy_(torch.where(envs, fresh, self.push_timer))

    def _uniform(self, *shape: int, scale) -> torch.Tensor:
        """Uniform noise in [-scale, scale] (a float or a tensor broadcast over ``shape``)."""
        return (torch.rand(*shape, device=self.device, generator=self.generator) * 2 - 1) * scale

    # --- VecEnv -----------------------------------------------------------------------------------
    def get_observations(self) -> TensorDict:
        clean, critic = self._clean_observations()
        policy = clean + self._uniform(*clean.shape, scale=self._noise_width) if self.cfg.noise else clean
        return TensorDict({"policy": policy, "critic": critic}, batch_size=[self.num_envs])

    def _clean_observations_eager(self) -> tuple[torch.Tensor, torch.Tensor]:
        """The actor's observations before noise, and the critic's."""
        robot, ref = self._robot_bodies(velocities=False), self._ref_bodies(velocities=False)
        idx = self.ref.index(self.motion_of, self.frame)
        anchor_pos, anchor_ori = terms.anchor_in_robot_frame(robot, ref, self.anchor)
        root_q = robot.quat[:, self.anchor]
        parts = [
            self.ref.joint_pos[idx],
            self.ref.joint_vel[idx],
            anchor_pos,
            anchor_ori,
            rot.rotate_inverse(root_q, self.sim.root_lin_vel_world()),
            self.sim.root_ang_vel_body(),
            self.sim.joint_pos() - self.default_joint_pos,
            self.sim.joint_vel(),
            self.actions,
        ]
        for k in self.cfg.future_frames:
            ahead = self.ref.index(self.motion_of, self.frame + k)
            ref_ahead = terms.Bodies(self.ref.body_pos[ahead], self.ref.body_quat[ahead])
            parts.append(terms.reference_ahead(robot, ref_ahead, self.ref.joint_pos[ahead], self.anchor))
        clean = torch.cat(parts, dim=-1)
        body_pos, body_ori = terms.bodies_in_anchor_frame(robot, self.anchor)
        return clean, torch.cat([clean, body_pos, body_ori], dim=-1)

    def step(self, actions: torch.Tensor) -> tuple[TensorDict, torch.Tensor, torch.Tensor, dict]:
        self._action_in.copy_(actions.detach())
        obs, reward, dones, time_outs, log = self._step()
        # Copies for the caller: runners keep this step's observations while the next step is written.
        extras = {"time_outs": time_outs.clone(), "log": {k: v.clone() for k, v in log.items()}}
        return obs.clone(), reward.clone(), dones.clone(), extras

    @property
    def captured(self) -> bool:
        """Whether steps now replay one CUDA graph."""
        return self._step.captured

    def _advance(self) -> tuple[TensorDict, torch.Tensor, torch.Tensor, torch.Tensor, dict]:
        """One policy step from ``_action_in``, in place (see ``CapturedStep``). The per-env terms and
        metrics it leaves in ``last_*`` are rewritten by the next step."""
        self.last_actions.copy_(self.actions)
        self.actions.copy_(self._action_in)
        self._prev_pos.copy_(self.sim.body_pos())
        self._prev_quat.copy_(self.sim.body_quat())
        self.sim.step(self._offset() + self.action_scale * self.actions)
        self.frame += 1
        self.episode_length_buf += 1
        reward, self.last_terms, self.last_metrics, terminated, time_out, log = self._judge()
        dones = terminated | time_out
        self.last_terminated, self.last_time_out = terminated, time_out & ~terminated
        self.sampler.record(self.motion_of, self.frame, terminated, ended=dones)
        self._reset(dones)
        self._push()
        return self.get_observations(), reward, dones, self.last_time_out, log

    def _offset(self) -> torch.Tensor:
        """What action 0 holds: the reference's joints where the robot should be after this step, or the
        default pose (``EnvConfig.action_offset``); trimmed for the sag of PD under the robot's weight."""
        if self.cfg.action_offset == "default":
            return self.default_joint_pos + self.trim
        return self.ref.joint_pos[self.ref.index(self.motion_of, self.frame + 1)] + self.trim

    def _judge_eager(self) -> tuple[torch.Tensor, dict, dict, torch.Tensor, torch.Tensor, dict]:
        """The physics' outcome against the reference: reward, per-env terms (runners slice them per
        motion) and metrics, terminations, time-outs, and the terms' means for the log."""
        robot, ref = self._robot_bodies(), self._ref_bodies()
        relative = terms.relative_targets(robot, ref, self.anchor)
        errors = terms.tracking_errors(robot, ref, self.anchor, relative)
        reward, parts = self._rewards(errors)
        reasons = terms.terminations(robot, ref, self.anchor, self._feet(robot), self._feet(ref), self.end_bodies,
                                     self.limits)  # fmt: skip
        terminated = torch.stack(list(reasons.values())).any(0)
        time_out = self.frame >= self.ref.length[self.motion_of] - 1
        per_env = {f"Episode_Reward/{k}": v for k, v in parts.items()}
        per_env.update({f"Termination/{k}": v.float() for k, v in reasons.items()})
        log = {k: v.mean() for k, v in per_env.items()}
        return reward, per_env, self._metrics(robot, relative, errors), terminated, time_out, log

    def _rewards(self, errors: dict[str, torch.Tensor]) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
        w, s = self.cfg.weights, self.cfg.stds
        parts = {name: getattr(w, name) * terms.kernel(err, getattr(s, name)) for name, err in errors.items()}
        parts["action_rate"] = w.action_rate * ((self.actions - self.last_actions) ** 2).sum(-1)
        parts["joint_limit"] = w.joint_limit * terms.joint_limit_violation(
            self.sim.joint_pos(), self.joint_limits, self.cfg.soft_joint_limit
        )
        parts["self_collision"] = w.self_collision * self.sim.self_contacts()
        total = torch.stack(list(parts.values())).sum(0) * self.dt
        return total, parts

    def _metrics(
        self, robot: terms.Bodies, relative: tuple[torch.Tensor, torch.Tensor], errors: dict[str, torch.Tensor]
    ) -> dict[str, torch.Tensor]:
        """Per-env tracking errors: joints (rad), bodies and feet re-anchored (m), root position (m) and
        orientation (rad); the root's are the square roots of the reward's squared errors."""
        idx = self.ref.index(self.motion_of, self.frame)
        rel_pos, rel_quat = relative
        target_feet = self._feet(terms.Bodies(rel_pos, rel_quat))
        return {
            "joint": (self.ref.joint_pos[idx] - self.sim.joint_pos()).abs().mean(-1),
            "body_pos": (rel_pos - robot.pos).norm(dim=-1).mean(-1),
            "foot_pos": (target_feet - self._feet(robot)).norm(dim=-1).mean(-1),
            "root_pos": errors["anchor_pos"].sqrt(),
            "root_ori": errors["anchor_ori"].sqrt(),
        }

    # --- views for several policies ---------------------------------------------------------------
    def observation_sizes(self) -> dict[str, int]:
        j = self.num_actions
        sizes = {name: (j if size == "J" else size) for name, size in OBSERVATION_LAYOUT}
        return sizes | {future_term(k): j + 9 for k in self.cfg.future_frames}

    def __repr__(self) -> str:
        return f"TrackingEnv({self.num_envs} envs, {len(self.ref.names)} motions, {self.device})"
