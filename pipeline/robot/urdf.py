"""Export a robot (its compiled MuJoCo model) as URDF, for tools that only read URDF.

Links carry the bodies' inertials and primitive collision geometry (boxes, spheres, cylinders;
capsules become cylinders); revolute joints carry axes and limits. The floating base is left out
(URDF has none): loaders add it back, as :func:`pipeline.robot.model.load_spec` does.
"""

from __future__ import annotations

import warnings
import xml.etree.ElementTree as ET

import mujoco
import numpy as np
from scipy.spatial.transform import Rotation

from pipeline.robot.model import Robot


def _fmt(values: np.ndarray) -> str:
    return " ".join(f"{v:.9g}" for v in np.asarray(values, dtype=float).ravel())


def _rpy(quat_wxyz: np.ndarray) -> str:
    w, x, y, z = quat_wxyz
    with warnings.catch_warnings():  # at ±90° pitch scipy warns, yet its angles still give the rotation
        warnings.simplefilter("ignore", UserWarning)
        return _fmt(Rotation.from_quat([x, y, z, w]).as_euler("xyz"))  # URDF rpy = extrinsic x-y-z


def _origin(parent: ET.Element, pos: np.ndarray, quat: np.ndarray) -> None:
    ET.SubElement(parent, "origin", xyz=_fmt(pos), rpy=_rpy(quat))


def _geometry(parent: ET.Element, geom_type: int, size: np.ndarray) -> bool:
    geometry = ET.SubElement(parent, "geometry")
    if geom_type == mujoco.mjtGeom.mjGEOM_BOX:
        ET.SubElement(geometry, "box", size=_fmt(2 * size))
    elif geom_type == mujoco.mjtGeom.mjGEOM_SPHERE:
        ET.SubElement(geometry, "sphere", radius=f"{size[0]:.9g}")
    elif geom_type in (mujoco.mjtGeom.mjGEOM_CYLINDER, mujoco.mjtGeom.mjGEOM_CAPSULE):
        ET.SubElement(geometry, "cylinder", radius=f"{size[0]:.9g}", length=f"{2 * size[1]:.9g}")
    else:
        return False
    return True


def to_urdf(robot: Robot) -> str:
    m = robot.model
    root = ET.Element("robot", name=robot.description.name)
    names = {int(b): m.body(b).name for b in robot.body_ids}
    for b in robot.body_ids:
        link = ET.SubElement(root, "link", name=names[int(b)])
        inertial = ET.SubElement(link, "inertial")
        _origin(inertial, m.body_ipos[b], m.body_iquat[b])
        ET.SubElement(inertial, "mass", value=f"{m.body_mass[b]:.9g}")
        ixx, iyy, izz = m.body_inertia[b]
        ET.SubElement(
            inertial, "inertia", ixx=f"{ixx:.9g}", iyy=f"{iyy:.9g}", izz=f"{izz:.9g}", ixy="0", ixz="0", iyz="0"
        )
        for g in range(m.body_geomadr[b], m.body_geomadr[b] + m.body_geomnum[b]):
            if m.geom_contype[g] == 0 and m.geom_conaffinity[g] == 0:
                continue  # visual only
            collision = ET.Element("collision")
            _origin(collision, m.geom_pos[g], m.geom_quat[g])
            if _geometry(collision, int(m.geom_type[g]), m.geom_size[g]):
                link.append(collision)
    for k, j in enumerate(robot.joint_ids):
        b = int(m.jnt_bodyid[j])
        if np.linalg.norm(m.jnt_pos[j]) > 1e-9:
            raise ValueError(f"joint {m.joint(j).name!r} is offset from its body frame; URDF cannot say that")
        joint = ET.SubElement(root, "joint", name=robot.description.joints[k], type="revolute")
        ET.SubElement(joint, "parent", link=names[int(m.body_parentid[b])])
        ET.SubElement(joint, "child", link=names[b])
        _origin(joint, m.body_pos[b], m.body_quat[b])
        ET.SubElement(joint, "axis", xyz=_fmt(m.jnt_axis[j]))
        lo, hi = robot.joint_limits[k]
        effort = 0.0
        for a in range(m.nu):
            if m.actuator_trnid[a, 0] == j:
                effort = float(np.abs(m.actuator_ctrlrange[a]).max())
        ET.SubElement(joint, "limit", lower=f"{lo:.9g}", upper=f"{hi:.9g}", effort=f"{effort:.9g}", velocity="30")
        ET.SubElement(
            joint,
            "dynamics",
            damping=f"{m.dof_damping[m.jnt_dofadr[j]]:.9g}",
            friction=f"{m.dof_frictionloss[m.jnt_dofadr[j]]:.9g}",
        )
    ET.indent(root)
    return ET.tostring(root, encoding="unicode")
