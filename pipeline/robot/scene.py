"""Turn a robot spec into a scene: floor, lights and the canonical camera, for any robot model.

Models that already bring a floor (Menagerie's scene.xml) keep theirs; lights are added only when the
model has none. Shadows are off: they cost ~10× render time offscreen and the pipeline's cameras are
fixed, so they add nothing the keypoint model needs.
"""

from __future__ import annotations

import mujoco
import numpy as np

from pipeline.robot.camera import Camera
from pipeline.robot.description import RobotDescription

CANONICAL_CAMERA = "canonical"


def _has_floor(spec: mujoco.MjSpec) -> bool:
    return any(g.type == mujoco.mjtGeom.mjGEOM_PLANE for g in spec.worldbody.geoms)


def add_floor(spec: mujoco.MjSpec) -> None:
    spec.add_texture(
        name="unimo_floor",
        type=mujoco.mjtTexture.mjTEXTURE_2D,
        builtin=mujoco.mjtBuiltin.mjBUILTIN_CHECKER,
        width=256,
        height=256,
        rgb1=[0.40, 0.43, 0.47],  # mid grey: black feet and the silver body both stand out
        rgb2=[0.33, 0.36, 0.40],
        mark=mujoco.mjtMark.mjMARK_EDGE,
        markrgb=[0.50, 0.53, 0.57],
    )
    material = spec.add_material(name="unimo_floor", reflectance=0.25, texrepeat=[6, 6], texuniform=True)
    material.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = "unimo_floor"
    spec.worldbody.add_geom(
        name="floor",
        type=mujoco.mjtGeom.mjGEOM_PLANE,
        size=[0, 0, 0.05],
        material="unimo_floor",
        condim=3,
        friction=[1.0, 0.005, 0.0001],
    )


def add_sky(spec: mujoco.MjSpec) -> None:
    spec.add_texture(
        name="unimo_sky",
        type=mujoco.mjtTexture.mjTEXTURE_SKYBOX,
        builtin=mujoco.mjtBuiltin.mjBUILTIN_GRADIENT,
        width=256,
        height=1536,
        rgb1=[0.30, 0.33, 0.38],
        rgb2=[0.12, 0.13, 0.15],
    )


def add_lights(spec: mujoco.MjSpec) -> None:
    spec.worldbody.add_light(
        name="key",
        pos=[1.5, 1.0, 3.0],
        dir=[-0.45, -0.3, -0.85],
        castshadow=False,
        diffuse=[0.65, 0.65, 0.65],
        specular=[0.4, 0.4, 0.4],
        type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL,
    )
    spec.worldbody.add_light(
        name="fill",
        pos=[-1.5, -1.0, 2.5],
        dir=[0.5, 0.35, -0.8],
        castshadow=False,
        diffuse=[0.3, 0.3, 0.32],
        specular=[0.1, 0.1, 0.1],
        type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL,
    )


def add_camera(spec: mujoco.MjSpec, camera: Camera, name: str = CANONICAL_CAMERA) -> None:
    rotation = np.asarray(camera.rotation).reshape(3, 3)
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, rotation.ravel())
    spec.worldbody.add_camera(name=name, pos=list(camera.position), quat=quat.tolist(), fovy=camera.fovy)
    spec.visual.global_.offwidth = max(spec.visual.global_.offwidth, camera.width)
    spec.visual.global_.offheight = max(spec.visual.global_.offheight, camera.height)


def decorate(spec: mujoco.MjSpec, description: RobotDescription) -> mujoco.MjSpec:
    """Add what a scene needs around the robot (in place) and return the spec."""
    if not _has_floor(spec):
        add_floor(spec)
    if not any(t.type == mujoco.mjtTexture.mjTEXTURE_SKYBOX for t in spec.textures):
        add_sky(spec)
    if not spec.lights:
        add_lights(spec)
    spec.visual.quality.offsamples = 0  # no multisampling: 2× faster offscreen (renderers may ask for it)
    spec.visual.rgba.haze = [0.30, 0.33, 0.37, 1.0]  # the horizon fades into the sky, not into white
    spec.visual.headlight.ambient = [0.35, 0.35, 0.37]
    spec.visual.headlight.diffuse = [0.45, 0.45, 0.45]
    spec.visual.headlight.specular = [0.15, 0.15, 0.15]
    if CANONICAL_CAMERA not in [c.name for c in spec.cameras]:
        add_camera(spec, Camera.from_spec(description.camera))
    return spec
