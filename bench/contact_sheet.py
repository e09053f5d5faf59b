"""A contact sheet of choreographed behaviours from the canonical camera (the README's picture).

.venv/bin/python bench/contact_sheet.py bench/figures/contact_sheet.png
"""

from __future__ import annotations

import sys
from pathlib import Path

import cv2
import numpy as np

import pipeline  # noqa: F401 - picks the offscreen GL backend before mujoco loads
from pipeline.generation.choreography import Choreographer
from pipeline.generation.render import SceneRenderer
from pipeline.prompts.proposal import parse_prompt
from pipeline.robot.model import load_robot

PROMPTS = [
    "sit down",
    "beg",
    "wave your left paw",
    "play bow",
    "rear up",
    "scratch with your right hind leg",
    "jump",
    "spin around to the left",
]
TILE = (312, 180)


def main(out: Path) -> None:
    robot = load_robot("go2")
    choreographer = Choreographer(robot)
    rows = []
    with SceneRenderer(robot, antialias=True) as renderer:
        for prompt in PROMPTS:
            motion = choreographer(parse_prompt(prompt)).motion
            picks = np.linspace(0, motion.num_frames - 1, 7).astype(int)[1:-1:1][:4]
            tiles = [cv2.resize(renderer.render(motion.states[i]), TILE, interpolation=cv2.INTER_AREA) for i in picks]
            row = np.concatenate(tiles, axis=1)
            cv2.putText(row, prompt, (8, 20), cv2.FONT_HERSHEY_SIMPLEX, 0.55, (255, 230, 120), 1, cv2.LINE_AA)
            rows.append(row)
    out.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(out), np.concatenate(rows, axis=0)[:, :, ::-1], [cv2.IMWRITE_PNG_COMPRESSION, 9])
    print(f"wrote {out}")


if __name__ == "__main__":
    main(Path(sys.argv[1] if len(sys.argv) > 1 else "bench/figures/contact_sheet.png"))
