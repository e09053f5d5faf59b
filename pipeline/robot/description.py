"""Robot description: what the pipeline needs to know about a quadruped beyond its MJCF/URDF.

A description names the 12 actuated joints in qpos order (FL, FR, RL, RR × hip, thigh, calf), the
anchor (root) body, the feet, the default standing pose, tracking PD gains, the 2D-keypoint
landmarks, the canonical camera and, for a built-in model, its look (``appearance``: ``mesh``, the real
robot's visual meshes, or ``primitive``; models loaded from MJCF/URDF render their own meshes). It is a
small YAML file; the built-in ones live beside this module. Joint limits are read from the model itself
(see :mod:`pipeline.robot.model`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import pydantic
import yaml
from pydantic import ConfigDict

DESCRIPTIONS_DIR = Path(__file__).parent / "descriptions"
NUM_JOINTS = 12
LEG_ORDER = ("FL", "FR", "RL", "RR")
Appearance = Literal["mesh", "primitive"]
APPEARANCES: tuple[Appearance, ...] = ("mesh", "primitive")


class DescriptionError(ValueError):
    """A robot description file is missing, malformed or inconsistent with its model."""


@dataclass(frozen=True)
class BodyPoint:
    """A point fixed on a body: offset in the body's frame (m)."""

    name: str
    body: str
    offset: tuple[float, float, float] = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class DefaultPose:
    root_height: float
    joints: tuple[float, ...]

    def __post_init__(self) -> None:
        if len(self.joints) != NUM_JOINTS:
            raise ValueError(f"default_pose.joints needs {NUM_JOINTS} values, got {len(self.joints)}")


@dataclass(frozen=True)
class TrackingGains:
    """PD gains per (hip, thigh, calf) or per joint; action_scale maps policy output to radians."""

    kp: tuple[float, ...]
    kd: tuple[float, ...]
    action_scale: float = 0.25

    def __post_init__(self) -> None:
        for name, gains in (("kp", self.kp), ("kd", self.kd)):
            if len(gains) not in (3, NUM_JOINTS):
                raise ValueError(f"tracking.{name} needs 3 (per joint kind) or {NUM_JOINTS} values")
            if any(g < 0 for g in gains):
                raise ValueError(f"tracking.{name} must be non-negative")

    def per_joint(self, gains: tuple[float, ...]) -> tuple[float, ...]:
        return gains * (NUM_JOINTS // len(gains))


@dataclass(frozen=True)
class MotorLimits:
    """What the motors can do beyond their torque (the model's actuator ranges): speed, and the highest jump
    they can throw the robot into (both checked on references before tracking; speed also simulated)."""

    joint_velocity: tuple[float, ...]  # rad/s, per (hip, thigh, calf) or per joint
    max_jump_height_m: float  # highest rise of the root above its standing height in a flight phase
    # Torque in the direction of motion is full up to this share of the speed limit, then falls linearly to
    # zero at the limit (a motor's torque-speed curve; beyond the limit it can only brake).
    full_torque_speed_share: float = 0.5

    def __post_init__(self) -> None:
        if len(self.joint_velocity) not in (3, NUM_JOINTS) or min(self.joint_velocity) <= 0:
            raise ValueError(f"motors.joint_velocity needs 3 (per joint kind) or {NUM_JOINTS} positive values")
        if self.max_jump_height_m <= 0 or not 0 <= self.full_torque_speed_share < 1:
            raise ValueError("motors.max_jump_height_m must be positive and full_torque_speed_share in [0, 1)")

    @property
    def velocity_limits(self) -> tuple[float, ...]:
        return self.joint_velocity * (NUM_JOINTS // len(self.joint_velocity))


@dataclass(frozen=True)
class TerminationLimits:
    """When a tracking episode ends: the robot has left its reference beyond recovery. Sized per robot (a
    humanoid's 0.25 m of anchor height is most of a Go2's standing height); measured by bench/terminations.py."""

    __pydantic_config__ = ConfigDict(extra="forbid")

    anchor_height_m: float  # |anchor height - reference's|
    gravity: float  # |projected gravity z - reference's|: a tilt the robot cannot come back from
    end_effector_height_m: float  # |foot or calf height - reference's|
    anchor_position_m: float = math.inf  # distance of the anchor from the reference's: the robot is lost

    def __post_init__(self) -> None:
        if min(self.anchor_height_m, self.gravity, self.end_effector_height_m, self.anchor_position_m) <= 0:
            raise ValueError("termination limits must be positive")


# BeyondMimic's humanoid terminations (no anchor position limit), selectable as "beyondmimic".
BEYONDMIMIC_TERMINATIONS = TerminationLimits(anchor_height_m=0.25, gravity=0.8, end_effector_height_m=0.25)
# None: for measuring a baseline (standing still) through the whole clip, however far it leaves the reference.
NEVER_TERMINATE = TerminationLimits(anchor_height_m=math.inf, gravity=math.inf, end_effector_height_m=math.inf)


@dataclass(frozen=True)
class CameraSpec:
    """The canonical camera, MuJoCo free-camera style: it looks at `lookat` from `distance`."""

    lookat: tuple[float, float, float]
    distance: float
    azimuth: float  # degrees
    elevation: float  # degrees
    fovy: float = 45.0  # degrees, vertical
    width: int = 832
    height: int = 480

    def __post_init__(self) -> None:
        if not 0 < self.fovy < 180:
            raise ValueError("camera.fovy must be in (0, 180) degrees")
        if self.width <= 0 or self.height <= 0 or self.distance <= 0:
            raise ValueError("camera width, height and distance must be positive")

    def position(self) -> tuple[float, float, float]:
        az, el = math.radians(self.azimuth), math.radians(self.elevation)
        forward = (math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el))
        return tuple(c - self.distance * f for c, f in zip(self.lookat, forward, strict=True))  # type: ignore[return-value]


@dataclass(frozen=True)
class RobotDescription:
    name: str
    model: str
    anchor_body: str
    joints: tuple[str, ...]
    default_pose: DefaultPose
    feet: tuple[BodyPoint, ...]
    tracking: TrackingGains
    landmarks: tuple[BodyPoint, ...]
    camera: CameraSpec
    motors: MotorLimits
    terminations: TerminationLimits
    foot_radius: float = 0.0
    appearance: Appearance = "mesh"  # a built-in model's look
    # Directory the description was read from; relative model paths resolve against it.
    base_dir: str = field(default="", compare=False)

    def __post_init__(self) -> None:
        if len(self.joints) != NUM_JOINTS:
            raise ValueError(f"joints needs {NUM_JOINTS} names in qpos order, got {len(self.joints)}")
        if len(set(self.joints)) != NUM_JOINTS:
            raise ValueError("joint names must be unique")
        if len(self.feet) != len(LEG_ORDER):
            raise ValueError("feet needs 4 entries in FL, FR, RL, RR order")
        names = [lm.name for lm in self.landmarks]
        if len(set(names)) != len(names):
            raise ValueError("landmark names must be unique")
        if len(self.landmarks) < 4:
            raise ValueError("at least 4 landmarks are needed")
        if self.appearance != "mesh" and not self.model.startswith("builtin:"):
            raise ValueError(
                f"appearance {self.appearance!r} is a built-in model's; {self.model} renders its own meshes"
            )

    @property
    def landmark_names(self) -> tuple[str, ...]:
        return tuple(lm.name for lm in self.landmarks)

    @property
    def kp(self) -> tuple[float, ...]:
        return self.tracking.per_joint(self.tracking.kp)

    @property
    def kd(self) -> tuple[float, ...]:
        return self.tracking.per_joint(self.tracking.kd)

    def model_path(self) -> Path | None:
        """Path of the MJCF/URDF this description points at, or None for a built-in model."""
        if self.model.startswith("builtin:"):
            return None
        path = Path(self.model)
        return path if path.is_absolute() else Path(self.base_dir) / path


def mirror_pairs(names: tuple[str, ...]) -> list[tuple[int, int]]:
    """Index pairs of left/right landmarks by the legs' naming (``FL_foot`` ↔ ``FR_foot``, ``RL_hip`` ↔ ``RR_hip``);
    the other landmarks are taken to lie on the body's midline."""
    index = {n: i for i, n in enumerate(names)}
    pairs = []
    for name, i in index.items():
        if len(name) > 3 and name[0] in "FR" and name[1] == "L" and name[2] == "_":
            partner = index.get(f"{name[0]}R{name[2:]}")
            if partner is not None:
                pairs.append((i, partner))
    return pairs


_ADAPTER = pydantic.TypeAdapter(RobotDescription)


def parse_description(data: dict, base_dir: str | Path = "") -> RobotDescription:
    """Validate a description mapping (as read from YAML)."""
    if not isinstance(data, dict):
        raise DescriptionError("a robot description must be a mapping")
    try:
        return _ADAPTER.validate_python({**data, "base_dir": str(base_dir)})
    except pydantic.ValidationError as exc:
        raise DescriptionError(f"invalid robot description: {exc}") from exc


def load_description(name_or_path: str | Path) -> RobotDescription:
    """A built-in description by name (e.g. ``go2``) or a YAML file by path."""
    path = Path(name_or_path)
    if path.suffix not in (".yaml", ".yml"):
        builtin = DESCRIPTIONS_DIR / f"{name_or_path}.yaml"
        if not builtin.exists():
            known = sorted(p.stem for p in DESCRIPTIONS_DIR.glob("*.yaml"))
            raise DescriptionError(f"unknown robot {name_or_path!r}; built-in: {known}, or pass a .yaml path")
        path = builtin
    if not path.exists():
        raise DescriptionError(f"robot description {path} does not exist")
    try:
        data = yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        raise DescriptionError(f"{path}: not valid YAML: {exc}") from exc
    return parse_description(data, base_dir=path.parent)
