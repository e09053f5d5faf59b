"""The built-in Unitree Go2: an MJCF generated from a table of the robot's published kinematics.

The numbers are the Go2's published link offsets, joint ranges, motor limits and link masses and
inertias (Unitree's Go2 description), written out here so that the project needs no file outside
the repository. Collision geometry is the primitives of MuJoCo Menagerie's Go2. What a camera sees is the
``appearance``:

- ``mesh``: the real robot's look, Menagerie's decimated visual meshes (``meshes/go2``, BSD-3, with its
  LICENSE and NOTICE) in its grey, white and black;
- ``primitive``: boxes, capsules and spheres, a silver body with dark accents.

Right legs mirror left legs in y; rear hips mirror front hips in x.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import mujoco

from pipeline.robot.description import APPEARANCES, Appearance

LEGS = ("FL", "FR", "RL", "RR")


@dataclass(frozen=True)
class Inertial:
    mass: float
    com: tuple[float, float, float]
    # ixx, iyy, izz, ixy, ixz, iyz about the centre of mass, in the body frame.
    inertia: tuple[float, float, float, float, float, float]

    def mirrored(self, flip_x: bool, flip_y: bool) -> Inertial:
        sx = -1.0 if flip_x else 1.0
        sy = -1.0 if flip_y else 1.0
        ixx, iyy, izz, ixy, ixz, iyz = self.inertia
        return Inertial(
            self.mass,
            (sx * self.com[0], sy * self.com[1], self.com[2]),
            (ixx, iyy, izz, sx * sy * ixy, sx * ixz, sy * iyz),
        )


# --- The parameter table (SI units, radians) --------------------------------------------------
HIP_OFFSET = (0.1934, 0.0465, 0.0)  # base origin → hip abduction axis (FL; signs mirror)
THIGH_OFFSET = (0.0, 0.0955, 0.0)  # hip → thigh pitch axis
CALF_OFFSET = (0.0, 0.0, -0.213)  # thigh → knee axis (thigh length)
FOOT_OFFSET = (-0.002, 0.0, -0.213)  # knee → foot sphere centre (calf length)
FOOT_RADIUS = 0.022

ABDUCTION_RANGE = (-1.0472, 1.0472)
FRONT_THIGH_RANGE = (-1.5708, 3.4907)
REAR_THIGH_RANGE = (-0.5236, 4.5379)
CALF_RANGE = (-2.7227, -0.83776)
HIP_TORQUE = 23.7  # N·m, abduction and thigh motors
KNEE_TORQUE = 45.43  # N·m, knee motor (geared)
JOINT_DAMPING = 2.0
JOINT_ARMATURE = 0.01
JOINT_FRICTIONLOSS = 0.2

BASE = Inertial(6.921, (0.021112, 0.0, -0.005366), (0.02448, 0.098077, 0.107, 0.00012166, 0.0014849, -3.12e-05))
HIP_FL = Inertial(0.678, (-0.0054, 0.00194, -0.000105), (0.00048, 0.000884, 0.000596, -3.01e-06, 1.11e-06, -1.42e-06))
THIGH_L = Inertial(1.152, (-0.00374, -0.0223, -0.0327), (0.00584, 0.0058, 0.00103, 8.72e-05, -0.000289, 0.000808))
# Calf and foot are one rigid body in simulation: their combined mass and inertia.
CALF_L = Inertial(0.241352, (0.00629595, -0.000622121, -0.141417), (0.0014901, 0.00146356, 5.31397e-05, 0.0, 0.0, 0.0))

# Upper-calf collision cylinder (radius, x offset, orientation); Menagerie's FL calf is slimmer.
CALF_UPPER_COLLISION = {
    "default": (0.013, 0.01, [0.995004, 0, -0.0998334, 0]),
    "FL": (0.012, 0.008, [0.994493, 0, -0.104807, 0]),
}


# --- Appearance ---------------------------------------------------------------------------------
SILVER = (0.78, 0.80, 0.84, 1.0)
DARK = (0.08, 0.08, 0.09, 1.0)
ACCENT = (0.35, 0.37, 0.42, 1.0)

MESH_DIR = Path(__file__).parent / "meshes" / "go2"
# Menagerie's materials for its meshes.
MESH_MATERIALS = {
    "metal": (0.9, 0.95, 0.95, 1.0),
    "black": (0.0, 0.0, 0.0, 1.0),
    "white": (1.0, 1.0, 1.0, 1.0),
    "gray": (0.671705, 0.692426, 0.774270, 1.0),
}
BASE_MESHES = (("base_0", "black"), ("base_1", "black"), ("base_2", "black"), ("base_3", "white"), ("base_4", "gray"))
# The hip meshes are FL's; the other hips turn them half a turn about x (FR), y (RL) or z (RR).
HIP_MESH_QUAT = {"FL": [1, 0, 0, 0], "FR": [0, 1, 0, 0], "RL": [0, 0, 1, 0], "RR": [0, 0, 0, 1]}


def _mirror(v: tuple[float, float, float], flip_x: bool, flip_y: bool) -> list[float]:
    return [(-1 if flip_x else 1) * v[0], (-1 if flip_y else 1) * v[1], v[2]]


def _set_inertial(body: mujoco.MjsBody, inertial: Inertial) -> None:
    ixx, iyy, izz, ixy, ixz, iyz = inertial.inertia
    body.explicitinertial = True
    body.mass = inertial.mass
    body.ipos = list(inertial.com)
    body.fullinertia = [ixx, iyy, izz, ixy, ixz, iyz]


def _collision(body: mujoco.MjsBody, **kwargs: object) -> mujoco.MjsGeom:
    geom = body.add_geom(group=3, friction=[0.6, 0.005, 0.0001], margin=0.001, condim=1, **kwargs)
    return geom


def _visual(body: mujoco.MjsBody, material: str, **kwargs: object) -> mujoco.MjsGeom:
    return body.add_geom(group=2, contype=0, conaffinity=0, material=material, **kwargs)


def _hinge(body: mujoco.MjsBody, name: str, axis: list[int], limits: tuple[float, float]) -> None:
    body.add_joint(
        name=name,
        type=mujoco.mjtJoint.mjJNT_HINGE,
        axis=axis,
        range=list(limits),
        damping=JOINT_DAMPING,
        armature=JOINT_ARMATURE,
        frictionloss=JOINT_FRICTIONLOSS,
    )


_Y_CYLINDER = [0.707107, 0.707107, 0.0, 0.0]  # cylinder axis along y
_X_CYLINDER = [0.707107, 0.0, 0.707107, 0.0]  # cylinder axis along x


class _PrimitiveLook:
    """Boxes, capsules and spheres: a silver trunk with a dark belly, back plate and head (front, back,
    left and right read apart on camera), dark joint caps and feet."""

    def __init__(self, spec: mujoco.MjSpec):
        spec.add_material(name="silver", rgba=list(SILVER), specular=0.9, shininess=0.8, reflectance=0.15)
        spec.add_material(name="dark", rgba=list(DARK), specular=0.3, shininess=0.3)
        spec.add_material(name="accent", rgba=list(ACCENT), specular=0.6, shininess=0.6)

    def base(self, base: mujoco.MjsBody) -> None:
        box, cylinder, sphere = mujoco.mjtGeom.mjGEOM_BOX, mujoco.mjtGeom.mjGEOM_CYLINDER, mujoco.mjtGeom.mjGEOM_SPHERE
        _visual(base, "silver", type=box, size=[0.19, 0.05, 0.045], pos=[0, 0, 0.012])
        _visual(base, "dark", type=box, size=[0.17, 0.047, 0.014], pos=[0, 0, -0.045])
        _visual(base, "accent", type=box, size=[0.08, 0.03, 0.006], pos=[-0.06, 0, 0.058])
        _visual(base, "dark", type=cylinder, size=[0.05, 0.045, 0], pos=[0.262, 0, 0.01], quat=_X_CYLINDER)
        _visual(base, "silver", type=cylinder, size=[0.035, 0.004, 0], pos=[0.31, 0, 0.012], quat=_X_CYLINDER)
        _visual(base, "dark", type=sphere, size=[0.045, 0, 0], pos=[0.27, 0, -0.045])

    def hip(self, hip: mujoco.MjsBody, leg: str) -> None:
        side = -1.0 if leg[1] == "R" else 1.0
        cylinder = mujoco.mjtGeom.mjGEOM_CYLINDER
        _visual(hip, "silver", type=cylinder, size=[0.046, 0.025, 0], pos=[0, side * 0.075, 0], quat=_Y_CYLINDER)
        _visual(hip, "dark", type=cylinder, size=[0.03, 0.026, 0], pos=[0, side * 0.0755, 0], quat=_Y_CYLINDER)

    def thigh(self, thigh: mujoco.MjsBody, leg: str) -> None:
        _visual(thigh, "silver", type=mujoco.mjtGeom.mjGEOM_CAPSULE, size=[0.024, 0, 0], fromto=[0, 0, 0, 0, 0, -0.2])
        _visual(thigh, "accent", type=mujoco.mjtGeom.mjGEOM_BOX, size=[0.012, 0.026, 0.05], pos=[0.0, 0, -0.1])

    def calf(self, calf: mujoco.MjsBody, leg: str) -> None:
        capsule, sphere = mujoco.mjtGeom.mjGEOM_CAPSULE, mujoco.mjtGeom.mjGEOM_SPHERE
        _visual(calf, "dark", type=sphere, size=[0.026, 0, 0])
        _visual(
            calf, "silver", type=capsule, size=[0.014, 0, 0], fromto=[0, 0, 0, FOOT_OFFSET[0], 0, FOOT_OFFSET[2] + 0.02]
        )
        _visual(calf, "dark", type=sphere, size=[FOOT_RADIUS, 0, 0], pos=list(FOOT_OFFSET))


class _MeshLook:
    """The real robot's look: Menagerie's visual meshes and materials, placed as in its go2.xml."""

    def __init__(self, spec: mujoco.MjSpec):
        spec.meshdir = str(MESH_DIR)
        for path in sorted(MESH_DIR.glob("*.stl")):
            spec.add_mesh(name=path.stem, file=path.name)
        for name, rgba in MESH_MATERIALS.items():
            spec.add_material(name=name, rgba=list(rgba))

    def _mesh(self, body: mujoco.MjsBody, mesh: str, material: str, **kwargs: object) -> None:
        _visual(body, material, type=mujoco.mjtGeom.mjGEOM_MESH, meshname=mesh, **kwargs)

    def base(self, base: mujoco.MjsBody) -> None:
        for mesh, material in BASE_MESHES:
            self._mesh(base, mesh, material)

    def hip(self, hip: mujoco.MjsBody, leg: str) -> None:
        self._mesh(hip, "hip_0", "metal", quat=HIP_MESH_QUAT[leg])
        self._mesh(hip, "hip_1", "gray", quat=HIP_MESH_QUAT[leg])

    def thigh(self, thigh: mujoco.MjsBody, leg: str) -> None:
        mirror = "_mirror" if leg[1] == "R" else ""
        self._mesh(thigh, f"thigh{mirror}_0", "metal")
        self._mesh(thigh, f"thigh{mirror}_1", "gray")

    def calf(self, calf: mujoco.MjsBody, leg: str) -> None:
        mirror = "_mirror" if leg[1] == "R" else ""
        self._mesh(calf, f"calf{mirror}_0", "gray")
        self._mesh(calf, f"calf{mirror}_1", "black")
        self._mesh(calf, "foot", "black", pos=[0, 0, CALF_OFFSET[2]])


_LOOKS = {"mesh": _MeshLook, "primitive": _PrimitiveLook}


def build_go2_spec(appearance: Appearance = "mesh") -> mujoco.MjSpec:
    """The Go2 (robot only, no floor or camera) as an editable MuJoCo spec, in the given look."""
    if appearance not in _LOOKS:
        raise ValueError(f"unknown appearance {appearance!r}; known: {list(APPEARANCES)}")
    spec = mujoco.MjSpec()
    spec.modelname = "go2_builtin"
    spec.compiler.degree = False  # the table is in radians
    spec.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    spec.option.impratio = 100
    look = _LOOKS[appearance](spec)

    base = spec.worldbody.add_body(name="base", pos=[0, 0, 0.445])
    base.add_freejoint(name="root")
    _set_inertial(base, BASE)
    # Collision primitives as in MuJoCo Menagerie's Go2.
    _collision(base, type=mujoco.mjtGeom.mjGEOM_BOX, size=[0.1881, 0.04675, 0.057])
    _collision(base, type=mujoco.mjtGeom.mjGEOM_CYLINDER, size=[0.05, 0.045, 0], pos=[0.285, 0, 0.01])
    _collision(base, type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[0.047, 0, 0], pos=[0.293, 0, -0.06])
    look.base(base)
    base.add_site(name="imu", pos=[-0.02557, 0, 0.04232])

    for leg in LEGS:
        rear = leg[0] == "R"
        right = leg[1] == "R"
        hip = base.add_body(name=f"{leg}_hip", pos=_mirror(HIP_OFFSET, rear, right))
        _set_inertial(hip, HIP_FL.mirrored(rear, right))
        _hinge(hip, f"{leg}_hip_joint", [1, 0, 0], ABDUCTION_RANGE)
        side = -1.0 if right else 1.0
        _collision(
            hip, type=mujoco.mjtGeom.mjGEOM_CYLINDER, size=[0.046, 0.02, 0], pos=[0, side * 0.08, 0], quat=_Y_CYLINDER
        )
        look.hip(hip, leg)

        thigh = hip.add_body(name=f"{leg}_thigh", pos=_mirror(THIGH_OFFSET, False, right))
        _set_inertial(thigh, THIGH_L.mirrored(False, right))
        _hinge(thigh, f"{leg}_thigh_joint", [0, 1, 0], REAR_THIGH_RANGE if rear else FRONT_THIGH_RANGE)
        _collision(
            thigh,
            type=mujoco.mjtGeom.mjGEOM_BOX,
            size=[0.1065, 0.01225, 0.017],
            pos=[0, 0, -0.1065],
            quat=[0.707107, 0, 0.707107, 0],
        )
        look.thigh(thigh, leg)

        calf = thigh.add_body(name=f"{leg}_calf", pos=list(CALF_OFFSET))
        _set_inertial(calf, CALF_L.mirrored(False, right))
        _hinge(calf, f"{leg}_calf_joint", [0, 1, 0], CALF_RANGE)
        radius, x, quat = CALF_UPPER_COLLISION.get(leg, CALF_UPPER_COLLISION["default"])
        _collision(calf, type=mujoco.mjtGeom.mjGEOM_CYLINDER, size=[radius, 0.06, 0], pos=[x, 0, -0.06], quat=quat)
        _collision(
            calf,
            type=mujoco.mjtGeom.mjGEOM_CYLINDER,
            size=[0.011, 0.0325, 0],
            pos=[0.02, 0, -0.148],
            quat=[0.999688, 0, 0.0249974, 0],
        )
        look.calf(calf, leg)
        foot = calf.add_geom(
            name=leg,
            type=mujoco.mjtGeom.mjGEOM_SPHERE,
            size=[FOOT_RADIUS, 0, 0],
            pos=list(FOOT_OFFSET),
            group=3,
            priority=1,
            condim=6,
            friction=[0.8, 0.02, 0.01],
            margin=0.001,
        )
        foot.solimp[:3] = [0.015, 1, 0.022]

    for leg in LEGS:
        for joint, limit in (("hip", HIP_TORQUE), ("thigh", HIP_TORQUE), ("calf", KNEE_TORQUE)):
            spec.add_actuator(
                name=f"{leg}_{joint}",
                target=f"{leg}_{joint}_joint",
                trntype=mujoco.mjtTrn.mjTRN_JOINT,
                ctrlrange=[-limit, limit],
                ctrllimited=True,
            )
    return spec
