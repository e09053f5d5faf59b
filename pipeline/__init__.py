"""unimo's science: plain synchronous Python on arrays and files (no SQL, no Ray, no HTTP)."""

import ctypes.util
import os

# Offscreen rendering backend, chosen before anything imports mujoco: EGL where its library exists,
# else OSMesa (software). An explicit MUJOCO_GL always wins.
if "MUJOCO_GL" not in os.environ:
    os.environ["MUJOCO_GL"] = "egl" if ctypes.util.find_library("EGL") else "osmesa"
