"""How the vendored Go2 meshes (pipeline/robot/meshes/go2) were made: MuJoCo Menagerie's decimated visual
meshes, decimated again (quadric error, fast-simplification) so that a 240-frame 832×480 clip with the floor's
reflection renders in well under 15 s on 2 CPU cores, each mesh's extent within 2 mm of Menagerie's. Prints
faces and sizes before and after.

Needs ``fast-simplification`` and ``numpy-stl``, which the project itself does not (a one-off asset step):

    python3 -m venv /tmp/decimate && /tmp/decimate/bin/pip install fast-simplification numpy-stl
    /tmp/decimate/bin/python bench/decimate_meshes.py ../shared/assets/unitree_go2/assets pipeline/robot/meshes/go2
"""

from __future__ import annotations

import argparse
from pathlib import Path

import fast_simplification
import numpy as np
from stl import mesh as stl_mesh

KEEP = 0.5  # of each mesh's faces
# Kept whole: base_3 carries the "Unitree" lettering (legible), and halving base_2 loses 2 cm of its extent.
WHOLE = {"base_2", "base_3"}
MIN_FACES = 600


def decimate(source: Path, target: Path, keep: float) -> tuple[int, int]:
    triangles = stl_mesh.Mesh.from_file(str(source)).vectors.reshape(-1, 3).astype(np.float64)
    points, faces = np.unique(triangles, axis=0, return_inverse=True)
    faces = faces.reshape(-1, 3)
    goal = max(MIN_FACES, int(len(faces) * keep))
    reduction = max(0.0, 1.0 - goal / len(faces))
    new_points, new_faces = fast_simplification.simplify(points, faces, target_reduction=reduction)
    out = stl_mesh.Mesh(np.zeros(len(new_faces), dtype=stl_mesh.Mesh.dtype))
    out.vectors[:] = new_points[new_faces]
    out.save(str(target))
    return len(faces), len(new_faces)


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("source", type=Path)
    parser.add_argument("target", type=Path)
    args = parser.parse_args()
    total = [0, 0]
    for path in sorted(args.source.glob("*.stl")):
        before, after = decimate(path, args.target / path.name, 1.0 if path.stem in WHOLE else KEEP)
        total[0] += before
        total[1] += after
        print(f"{path.name:22s} {before:6d} → {after:6d} faces")
    size = sum(p.stat().st_size for p in args.target.glob("*.stl"))
    print(f"all {total[0]} → {total[1]} faces, {size / 1e6:.1f} MB")


if __name__ == "__main__":
    main()
