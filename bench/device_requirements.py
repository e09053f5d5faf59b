"""Print ``name==version`` for every distribution unimo needs at run time beyond the GPU image (torch, numpy,
opencv and their dependencies), read from this environment's installed metadata so that the device gets
exactly the versions the tests ran with. The Wan2.2 stack (transformers, diffusers, …) is left out: the
GPU figures use the ``sim`` generator. Run with the project's venv: ``.venv/bin/python bench/device_requirements.py``.
"""

from __future__ import annotations

import argparse
import re
from importlib.metadata import PackageNotFoundError, distribution

IMAGE = ("torch", "numpy", "opencv-python-headless")
# `--for tracking`: what bench/tracking.py needs (simulation, PPO, export and the ONNX replay), a fifth of the
# whole site, so that a gate run on the device waits for one carried part instead of six.
TRACKING = (
    "mujoco",
    "mujoco-warp",
    "warp-lang",
    "rsl-rl-lib",
    "onnx",
    "onnxscript",
    "onnxruntime",
    "pydantic",
    "pyyaml",
)
# `--for extraction`: what `bench/extraction.py --clips-from` needs (the robot model, the clip's video and
# metadata, detection and the fit), for extraction figures on a GPU host.
EXTRACTION = ("mujoco", "pyopengl", "pydantic", "pyyaml", "imageio-ffmpeg")
PURPOSES = {"tracking": TRACKING, "extraction": EXTRACTION}
LEFT_OUT = {"transformers", "diffusers", "peft", "accelerate", "ftfy"}


def dist_name(text: str) -> str:
    """A distribution name in its normalised form (PEP 503)."""
    return re.sub(r"[-_.]+", "-", text).lower()


def _requires(name: str) -> list[str]:
    out = []
    for req in distribution(name).requires or []:
        if "extra ==" in req:  # optional features: not needed at run time
            continue
        out.append(dist_name(re.match(r"[A-Za-z0-9_.\-]+", req).group(0)))
    return out


def closure(roots, stop=frozenset()) -> set[str]:
    """Installed distributions reachable from ``roots`` without passing through ``stop``."""
    seen, todo = set(), list(roots)
    while todo:
        name = todo.pop()
        if name in seen or name in stop:
            continue
        try:
            distribution(name)
        except PackageNotFoundError:  # a requirement whose marker excludes this Python/platform
            continue
        seen.add(name)
        todo += _requires(name)
    return seen


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--for", dest="purpose", choices=["all", *PURPOSES], default="all")
    purpose = parser.parse_args().purpose
    roots = ["unimo"] if purpose == "all" else list(PURPOSES[purpose])
    image = closure(IMAGE)
    for name in sorted(closure(roots, stop=image | LEFT_OUT) - {"unimo"}):
        print(f"{name}=={distribution(name).version}")


if __name__ == "__main__":
    main()
