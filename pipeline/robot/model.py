"""A loaded robot: its description, its compiled MuJoCo scene and the index maps the pipeline uses.

State layout (the project-wide convention): 19 floats — root position (3), root quaternion w x y z
(4), then the 12 joints in the description's order (FL, FR, RL, RR × hip, thigh, calf). For models
whose qpos lists those joints in another order, :meth:`Robot.state_to_qpos` maps between the two.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from functools import cached_property
from pathlib import Path

import mujoco
import numpy as np

from pipeline.robot import scene
from pipeline.robot.camera import Camera
from pipeline.robot.description import (
    NUM_JOINTS,
    Appearance,
    BodyPoint,
    DescriptionError,
    RobotDescription,
    load_description,
)
from pipeline.robot.go2 import build_go2_spec

STATE_DIM = 7 + NUM_JOINTS

_BUILTIN_MODELS = {"go2": build_go2_spec}


def _builtin_spec(name: str, appearance: Appearance) -> mujoco.MjSpec:
    if name not in _BUILTIN_MODELS:
        raise DescriptionError(f"unknown built-in model {name!r}; known: {sorted(_BUILTIN_MODELS)}")
    return _BUILTIN_MODELS[name](appearance)


def _ensure_free_root(spec: mujoco.MjSpec, anchor: str) -> None:
    """URDFs (and some MJCFs) fix the root to the world; the pipeline needs a floating base."""
    body = spec.body(anchor)
    if body is None:
        raise DescriptionError(f"anchor body {anchor!r} is not in the model")
    joints = list(body.joints)
    if any(j.type == mujoco.mjtJoint.mjJNT_FREE for j in joints):
        return
    if joints:
        raise DescriptionError(f"anchor body {anchor!r} has joints but no free joint")
    if body.parent.name != "world" and body.parent.name != "":
        raise DescriptionError(f"anchor body {anchor!r} must be a child of the world body")
    body.add_freejoint(name="root")


def load_spec(description: RobotDescription) -> mujoco.MjSpec:
    """The robot's MJCF/URDF (or built-in model) as a spec, with a floating base."""
    path = description.model_path()
    if path is None:
        spec = _builtin_spec(description.model.removeprefix("builtin:"), description.appearance)
    else:
        if not path.exists():
            raise DescriptionError(f"robot model {path} does not exist")
        try:
            spec = mujoco.MjSpec.from_file(str(path))
        except Exception as exc:  # MuJoCo raises plain ValueError with the parser's message
            raise DescriptionError(f"cannot load robot model {path}: {exc}") from exc
    _ensure_free_root(spec, description.anchor_body)
    return spec


@dataclass
class Robot:
    description: RobotDescription
    spec: mujoco.MjSpec
    model: mujoco.MjModel = field(init=False)

    def __post_init__(self) -> None:
        self.model = self.spec.compile()
        d = self.description
        m = self.model
        anchor = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, d.anchor_body)
        free = [j for j in range(m.njnt) if m.jnt_type[j] == mujoco.mjtJoint.mjJNT_FREE and m.jnt_bodyid[j] == anchor]
        if not free:
            raise DescriptionError(f"anchor body {d.anchor_body!r} has no free joint")
        self.root_qpos_adr = int(m.jnt_qposadr[free[0]])
        ids = []
        for name in d.joints:
            jid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, name)
            if jid < 0:
                raise DescriptionError(f"joint {name!r} of the description is not in the model")
            if m.jnt_type[jid] != mujoco.mjtJoint.mjJNT_HINGE:
                raise DescriptionError(f"joint {name!r} is not a hinge")
            ids.append(jid)
        self.joint_ids = np.array(ids)
        self.joint_qpos_adr = m.jnt_qposadr[self.joint_ids].copy()
        self.joint_dof_adr = m.jnt_dofadr[self.joint_ids].copy()
        limited = m.jnt_limited[self.joint_ids].astype(bool)
        self.joint_limits = np.where(limited[:, None], m.jnt_range[self.joint_ids], [[-np.pi, np.pi]])
        # The robot's bodies: the anchor's subtree, in MuJoCo order (parents before children).
        subtree = [b for b in range(m.nbody) if self._in_subtree(b, anchor)]
        self.body_ids = np.array(subtree)
        self.body_names = tuple(m.body(b).name for b in subtree)
        self.anchor_index = self.body_names.index(d.anchor_body)
        for point in (*d.landmarks, *d.feet):
            if point.body not in self.body_names:
                raise DescriptionError(f"{point.name!r} is defined on body {point.body!r}, not in the robot")
        extra = [m.joint(j).name for j in range(m.njnt) if m.jnt_bodyid[j] in subtree and j not in ids and j != free[0]]
        if extra:
            raise DescriptionError(f"model has joints the description does not list: {extra}")

    def _in_subtree(self, body: int, root: int) -> bool:
        while body > 0:
            if body == root:
                return True
            body = int(self.model.body_parentid[body])
        return body == root

    def __reduce__(self):
        """A robot travels to another process as its description (MuJoCo models do not pickle)."""
        return (_build, (self.description,))

    @property
    def builtin(self) -> bool:
        return self.description.model.startswith("builtin:")

    def with_appearance(self, appearance: Appearance) -> Robot:
        """The same robot in another look (a built-in model's; the physics is the same)."""
        if appearance == self.description.appearance:
            return self
        try:
            description = replace(self.description, appearance=appearance)
        except ValueError as exc:
            raise DescriptionError(str(exc)) from exc
        return _build(description)

    # --- state ↔ qpos --------------------------------------------------------------------------
    def state_to_qpos(self, state: np.ndarray) -> np.ndarray:
        state = np.asarray(state, dtype=np.float64)
        qpos = np.broadcast_to(self.model.qpos0, (*state.shape[:-1], self.model.nq)).copy()
        qpos[..., self.root_qpos_adr : self.root_qpos_adr + 7] = state[..., :7]
        qpos[..., self.joint_qpos_adr] = state[..., 7:]
        return qpos

    def qpos_to_state(self, qpos: np.ndarray) -> np.ndarray:
        qpos = np.asarray(qpos, dtype=np.float64)
        return np.concatenate(
            [qpos[..., self.root_qpos_adr : self.root_qpos_adr + 7], qpos[..., self.joint_qpos_adr]], axis=-1
        )

    def default_state(self) -> np.ndarray:
        d = self.description.default_pose
        return np.array([0.0, 0.0, d.root_height, 1.0, 0.0, 0.0, 0.0, *d.joints])

    # --- description helpers -----------------------------------------------------------------
    def point_indices(self, points: tuple[BodyPoint, ...]) -> tuple[np.ndarray, np.ndarray]:
        """Body indices (into body_names) and offsets (K, 3) of body-fixed points."""
        idx = np.array([self.body_names.index(p.body) for p in points])
        offsets = np.array([p.offset for p in points], dtype=np.float64)
        return idx, offsets

    @cached_property
    def canonical_camera(self) -> Camera:
        return Camera.from_spec(self.description.camera)

    def new_data(self, state: np.ndarray | None = None) -> mujoco.MjData:
        data = mujoco.MjData(self.model)
        data.qpos[:] = self.state_to_qpos(self.default_state() if state is None else state)
        mujoco.mj_kinematics(self.model, data)
        mujoco.mj_camlight(self.model, data)  # cameras and lights, which mj_kinematics leaves out
        return data


def load_robot(
    name_or_path: str | Path = "go2", model_path: str | Path | None = None, appearance: Appearance | None = None
) -> Robot:
    """Load a robot: a built-in name (``go2``) or a description YAML, optionally with another model or, for a
    built-in model, another look than its description's.

    ``load_robot("go2", model_path="../shared/assets/unitree_go2/scene.xml")`` loads Menagerie's Go2
    with the built-in description; ``load_robot("go2", appearance="primitive")`` the primitive-geometry Go2.
    """
    description = load_description(name_or_path)
    changes: dict[str, str] = {}
    if model_path is not None:  # the description then names the model it is used with
        changes["model"] = str(Path(model_path).resolve())
    if appearance is not None:
        changes["appearance"] = appearance
    if changes:
        try:
            description = replace(description, **changes)
        except ValueError as exc:
            raise DescriptionError(str(exc)) from exc
    return _build(description)


def _build(description: RobotDescription) -> Robot:
    spec = load_spec(description)
    scene.decorate(spec, description)
    return Robot(description, spec)
