"""unimo's science: plain synchronous Python on arrays and files (no SQL, no Ray, no HTTP)."""

import ctypes.util
import os

# Offscreen rendering backend, chosen before anything imports mujoco: EGL where its library exists,
# else OSMesa (software), else none: a tracking node needs no OpenGL, and naming a backend whose library
# is missing makes `import mujoco` itself fail. An explicit MUJOCO_GL always wins.
if "MUJOCO_GL" not in os.environ:
    found = [
        backend for backend, library in (("egl", "EGL"), ("osmesa", "OSMesa")) if ctypes.util.find_library(library)
    ]
    os.environ["MUJOCO_GL"] = found[0] if found else "disable"
