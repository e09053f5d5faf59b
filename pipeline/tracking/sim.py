"""N worlds of the robot on mujoco_warp, PD position-controlled, with torch views of the state.

The robot's actuators become position servos about a target (kp, kd from the description), within the
motors' torque-speed envelope (``pipeline.robot.motors``): each policy step, every world's actuator force
range is set from its joints' speeds, so no joint is driven past its motor's speed limit. The same code runs
on a CUDA device and on warp's CPU device; on both, each physics step and the kinematics pass are warp
graphs (on CUDA, unless the env captures its whole step).
"""

from __future__ import annotations

import contextlib
import warnings
from collections.abc import Callable

import mujoco
import numpy as np
import torch
import warp as wp

from pipeline.robot.model import Robot
from pipeline.robot.motors import torque_bounds


def pd_model(
    robot: Robot, sim_dt: float, iterations: int | None = None, ls_iterations: int | None = None
) -> mujoco.MjModel:
    spec = robot.spec.copy()  # already a scene: floor included
    kp, kd = robot.description.kp, robot.description.kd
    by_joint = {a.target: a for a in spec.actuators}
    if set(by_joint) != set(robot.description.joints):
        raise ValueError("tracking needs one actuator per joint of the description")
    for i, joint in enumerate(robot.description.joints):
        act = by_joint[joint]
        torque = np.array(act.ctrlrange if act.ctrllimited else act.forcerange, dtype=float)
        act.gaintype = mujoco.mjtGain.mjGAIN_FIXED
        act.gainprm[0] = kp[i]
        act.biastype = mujoco.mjtBias.mjBIAS_AFFINE
        act.biasprm[:3] = [0.0, -kp[i], -kd[i]]
        if np.any(torque != 0):
            act.forcerange, act.forcelimited = torque, True
        act.ctrllimited = False
    spec.option.timestep = sim_dt
    if iterations is not None:
        spec.option.iterations = iterations
    if ls_iterations is not None:
        spec.option.ls_iterations = ls_iterations
    return spec.compile()


def standing_trim(robot: Robot, sim_dt: float = 0.005, settle_s: float = 1.5, rounds: int = 4) -> np.ndarray:
    """Per joint, the PD target offset at which the robot, standing on the floor under gravity, holds its
    default pose: PD sags under load (kp 40 lets a Go2 sink ~5 cm), so targets are trimmed by what it sags.
    Found by settling in plain MuJoCo a few times, each time trimmed by the sag that is left."""
    model = pd_model(robot, sim_dt)
    data = mujoco.MjData(model)
    actuator_joint = [model.joint(int(model.actuator_trnid[a, 0])).name for a in range(model.nu)]
    column = [actuator_joint.index(j) for j in robot.description.joints]
    default = robot.default_state()
    trim = np.zeros(len(column))
    for _ in range(rounds):
        mujoco.mj_resetData(model, data)
        data.qpos[:] = robot.state_to_qpos(default)
        data.ctrl[column] = default[7:] + trim
        for _ in range(round(settle_s / sim_dt)):
            mujoco.mj_step(model, data)
        trim += default[7:] - data.qpos[robot.joint_qpos_adr]
    return trim


def device_name(device: str) -> str:
    """torch device → warp device ("cuda" → "cuda:0")."""
    return "cuda:0" if device == "cuda" else device


class TrackingSim:
    def __init__(
        self,
        robot: Robot,
        num_envs: int,
        sim_dt: float,
        decimation: int,
        device: str = "cpu",
        solver: tuple[int | None, int | None] = (None, None),
    ):
        """``solver``: (iterations, line-search iterations) caps; None keeps the model's."""
        import mujoco_warp as mjw

        self.mjw = mjw
        self.robot, self.num_envs, self.decimation = robot, num_envs, decimation
        self.device = torch.device(device)
        self.wp_device = device_name(device)
        self.mj_model = pd_model(robot, sim_dt, *solver)
        data = mujoco.MjData(self.mj_model)
        data.qpos[:] = robot.state_to_qpos(robot.default_state())
        mujoco.mj_forward(self.mj_model, data)
        with wp.ScopedDevice(self.wp_device):
            batched = {"geom_friction": num_envs, "body_mass": num_envs, "actuator_forcerange": num_envs}
            self.model = mjw.put_model(self.mj_model, batch_sizes=batched)
            self.data = mjw.put_data(self.mj_model, data, nworld=num_envs, nconmax=64, njmax=320)
        # A chosen cap is meant to be reached: no device printf each time a world stops at it. A model's own
        # limit keeps its warning.
        kinds = (mjw.OverflowType.ITERATIONS, mjw.OverflowType.LS_ITERATIONS)
        capped = sum(int(kind) for kind, cap in zip(kinds, solver, strict=True) if cap is not None)
        self.model.opt.warn_overflow = int(self.model.opt.warn_overflow) & ~capped
        t = wp.to_torch
        self.qpos, self.qvel, self.ctrl = t(self.data.qpos), t(self.data.qvel), t(self.data.ctrl)
        self.xpos, self.xquat = t(self.data.xpos), t(self.data.xquat)
        self.geom_friction, self.body_mass = t(self.model.geom_friction), t(self.model.body_mass)
        self.forcerange = t(self.model.actuator_forcerange)  # (N, nu, 2)
        self.nominal_friction = self.geom_friction.clone()
        self.nominal_mass = self.body_mass.clone()
        self.contact_geom, self.contact_world = t(self.data.contact.geom), t(self.data.contact.worldid)
        self.contact_dist, self.ncontact = t(self.data.contact.dist), t(self.data.nacon)
        m = self.mj_model
        # ctrl columns in the description's joint order (actuators may be declared in any order).
        actuator_joint = [m.joint(int(m.actuator_trnid[a, 0])).name for a in range(m.nu)]
        self.ctrl_index = torch.tensor([actuator_joint.index(j) for j in robot.description.joints], device=self.device)
        # Per joint of the description: the motor's peak torque and speed limit.
        self.torque_max = self.forcerange[0, self.ctrl_index, 1].clone()
        self.speed_limit = torch.tensor(robot.description.motors.velocity_limits, device=self.device)
        self.qpos_adr = torch.as_tensor(robot.joint_qpos_adr, device=self.device)
        self.dof_adr = torch.as_tensor(robot.joint_dof_adr, device=self.device)
        self.root = robot.root_qpos_adr
        self.body_ids = torch.as_tensor(robot.body_ids, device=self.device)
        self.robot_geom = torch.as_tensor(np.isin(m.geom_bodyid, robot.body_ids), device=self.device)
        # Geoms of one body or of a parent and child touch by construction; the rest is self-collision.
        parent = m.body_parentid[m.geom_bodyid]
        self._geom_body = torch.as_tensor(m.geom_bodyid, device=self.device)
        self._geom_parent = torch.as_tensor(parent, device=self.device)
        self._graphs: dict[str, object] = {}  # name → warp graph (False: capture failed)

    # --- state ------------------------------------------------------------------------------------
    def set_state(
        self,
        envs: torch.Tensor,
        states: torch.Tensor,
        root_lin_vel: torch.Tensor,
        root_ang_vel_body: torch.Tensor,
        joint_vel: torch.Tensor,
    ) -> None:
        """Write the state of the worlds where the (N,) mask ``envs`` is set (all rows are given)."""
        r, m = self.root, envs.unsqueeze(1)

        def put(array: torch.Tensor, columns, values: torch.Tensor) -> None:
            array[:, columns] = torch.where(m, values, array[:, columns])

        put(self.qpos, slice(r, r + 7), states[:, :7])
        put(self.qpos, self.qpos_adr, states[:, 7:])
        put(self.qvel, slice(None), torch.zeros_like(self.qvel))
        put(self.qvel, slice(r, r + 3), root_lin_vel)
        put(self.qvel, slice(r + 3, r + 6), root_ang_vel_body)
        put(self.qvel, self.dof_adr, joint_vel)
        put(self.ctrl, self.ctrl_index, states[:, 7:])

    def forward(self) -> None:
        """Recompute positions after states were written (kinematics for all worlds)."""
        self._launch("kinematics", lambda: self.mjw.kinematics(self.model, self.data))

    def step(self, targets: torch.Tensor) -> None:
        """Hold the PD targets for `decimation` physics steps; before each, every motor's force range is set
        from its joint's speed (the torque-speed envelope acts at the simulator's rate, as back-EMF does)."""
        self.ctrl[:, self.ctrl_index] = targets
        for _ in range(self.decimation):
            self.apply_motor_envelope()
            self._launch("step", lambda: self.mjw.step(self.model, self.data))

    def apply_motor_envelope(self) -> None:
        """Every world's actuator force ranges: what its motors can give at their joints' present speeds."""
        lo, hi = torque_bounds(self.torque_max, self.joint_vel(), self.speed_limit, self.robot.description.motors)
        self.forcerange[:, self.ctrl_index] = torch.stack([lo, hi], dim=-1)

    def _launch(self, name: str, work: Callable[[], None]) -> None:
        """Run warp ``work`` as a graph: run once (kernels compile), captured, then replayed. Warp graphs
        exist on the CPU too, where replaying from C++ is ~6× faster than launching from Python.
        Inside the env's CUDA capture of its whole step, the kernels join that capture instead."""
        # On CUDA warp works on torch's stream, so tensor writes before and after land in order.
        with wp.ScopedDevice(self.wp_device), self._torch_stream():
            if self.device.type == "cuda" and torch.cuda.is_current_stream_capturing():
                work()
                return
            graph = self._graphs.get(name)
            if graph is None:
                work()
                self._graphs[name] = self._capture(work)
            elif graph:
                wp.capture_launch(graph)
            else:
                work()

    def _capture(self, work: Callable[[], None]):
        # CUDA cannot capture on torch's (legacy) default stream: capture on a side stream, then launch
        # the graph on torch's stream, in order with the tensor writes around it.
        side = wp.Stream(self.wp_device) if self.device.type == "cuda" else None
        if side is not None:
            side.wait_stream(wp.get_stream(self.wp_device))
        try:
            with contextlib.ExitStack() as scope:
                if side is not None:
                    scope.enter_context(wp.ScopedStream(side))
                capture = scope.enter_context(wp.ScopedCapture(device=self.wp_device, stream=side))
                work()
            return capture.graph
        except RuntimeError as exc:  # still correct without the graph, only slower
            warnings.warn(f"graph capture failed ({exc}); launching kernel by kernel", RuntimeWarning, stacklevel=3)
            return False

    def _torch_stream(self):
        if self.device.type != "cuda":
            return contextlib.nullcontext()
        current = torch.cuda.current_stream(self.device)
        if wp.get_stream(self.wp_device).cuda_stream == current.cuda_stream:
            # Already on torch's stream, e.g. inside the env's whole-step capture (``capture.py``). Keep
            # that very wp.Stream: warp finds its open capture by the object (``capture_while``), and a
            # new wrapper of the same handle would run the solver loop on the host, breaking the capture.
            return contextlib.nullcontext()
        return wp.ScopedStream(wp.stream_from_torch(current))

    # --- views ------------------------------------------------------------------------------------
    def joint_pos(self) -> torch.Tensor:
        return self.qpos[:, self.qpos_adr]

    def joint_vel(self) -> torch.Tensor:
        return self.qvel[:, self.dof_adr]

    def root_lin_vel_world(self) -> torch.Tensor:
        return self.qvel[:, self.root : self.root + 3]

    def root_ang_vel_body(self) -> torch.Tensor:
        return self.qvel[:, self.root + 3 : self.root + 6]

    def body_pos(self) -> torch.Tensor:
        return self.xpos[:, self.body_ids]

    def body_quat(self) -> torch.Tensor:
        return self.xquat[:, self.body_ids]

    def self_contacts(self) -> torch.Tensor:
        """(N,) number of touching robot-robot geom pairs that are not one body or a parent and child."""
        n = self.contact_geom.shape[0]
        active = torch.arange(n, device=self.device) < self.ncontact[0]
        g1, g2 = self.contact_geom[:, 0].long(), self.contact_geom[:, 1].long()
        valid = active & (g1 >= 0) & (g2 >= 0)
        g1, g2 = g1.clamp_min(0), g2.clamp_min(0)
        b1, b2 = self._geom_body[g1], self._geom_body[g2]
        related = (b1 == b2) | (self._geom_parent[g1] == b2) | (self._geom_parent[g2] == b1)
        hit = valid & self.robot_geom[g1] & self.robot_geom[g2] & ~related & (self.contact_dist < 0)
        counts = torch.zeros(self.num_envs, device=self.device)
        return counts.index_add_(0, self.contact_world.long().clamp_min(0), hit.float())

    # --- randomisation ----------------------------------------------------------------------------
    def randomise_physics(
        self,
        envs: torch.Tensor,
        friction: tuple[float, float],
        base_mass: tuple[float, float],
        generator: torch.Generator,
    ) -> None:
        """New friction and base mass for the worlds where the (N,) mask ``envs`` is set."""
        n = self.num_envs
        scale = torch.empty(n, 1, device=self.device).uniform_(*friction, generator=generator)
        self.geom_friction[:, :, 0] = torch.where(envs.unsqueeze(1), scale, self.geom_friction[:, :, 0])
        base = int(self.robot.body_ids[self.robot.anchor_index])
        mass = torch.empty(n, device=self.device).uniform_(*base_mass, generator=generator)
        self.body_mass[:, base] = torch.where(envs, self.nominal_mass[0, base] * mass, self.body_mass[:, base])
