"""Choosing mujoco's offscreen OpenGL backend when pipeline is imported."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]

# A machine with neither libEGL nor libOSMesa: find_library finds nothing.
WITHOUT_GL = """
import ctypes.util
ctypes.util.find_library = lambda name: None
import os, pipeline, mujoco
from pipeline.generation.render import SceneRenderer
from pipeline.robot.model import load_robot
robot = load_robot("go2")
mujoco.mj_step(robot.model, mujoco.MjData(robot.model))
print(os.environ["MUJOCO_GL"])
try:
    SceneRenderer(robot)
except RuntimeError as error:
    print(error)
"""


def test_a_machine_without_opengl_still_simulates_and_rendering_says_what_is_missing():
    env = {k: v for k, v in os.environ.items() if k != "MUJOCO_GL"}
    run = subprocess.run([sys.executable, "-c", WITHOUT_GL], cwd=REPO, env=env, capture_output=True, text=True)
    assert run.returncode == 0, run.stderr
    backend, error = run.stdout.splitlines()
    assert backend == "disable"
    assert "no offscreen OpenGL" in error and "libegl1" in error
