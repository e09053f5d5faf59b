"""Extraction accuracy on videos whose truth we know (printed; targets: mean reprojection < 5 px,
MPJPE < 5°, root position < 3 cm):

- clips rendered by the `sim` generator from prompts the keypoint data never used (seed 1000+);
- fast gaits made by our own code (pipeline/generation/gaits.py: one of each pattern, then again, at random rate,
  amplitude and turn rate, seeds 2000+), running forward at 0.5–2 m/s: the development set for the poses and
  speeds a video model's dog reaches, which the choreography does not;
- the AI4Animation mocap clips (../shared/data/ai4animation_go2, evaluation only) rendered from the
  canonical camera; both these sets are led in from the standing pose over 0.5 s (frame 0 is always the reference).

    .venv/bin/python bench/extraction.py --model runs/keypoint_model/keypoints.pt [--clips 4] [--gait-clips 6]
        [--mocap-clips N] [--device cuda]
        [--look mesh|primitive] [--variant clean|h264|blur|floor|shell|half] [--detect-batch N] [--pack N] [--bfloat16]
        [--keep DIR | --clips-from DIR]

``--keep`` films the clips into a folder that ``--clips-from`` extracts later, on another machine (a GPU host
without a renderer). Seconds are detection and fit, also given apart; with ``--pack`` a clip's detect and fit
seconds are its share of its pack's (detected together, then fitted together).

Both sets are rendered in the chosen look of the built-in Go2 (its meshes by default). ``swapped`` is the share of
frames in view where a left/right leg pair came out exchanged. ``detect_px`` is the detector's own error, its
landmarks against the truth's (every landmark, over the frames in view): ``mean_px`` is the fit's residual, which a
fit can keep small by posing the robot to wrong landmarks. The variants are the robustness rows: the same clips
after H.264 at 150 kbit/s, with motion blur, on a floor unlike any the keypoint data has (warm brown, no
reflection), with the shell's colour shifted towards yellow, or at half size (416 × 240: the quick preset's video,
and a video model's lower resolutions).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import platform
import shutil
import subprocess
import tempfile
import time
from pathlib import Path

import cv2
import imageio_ffmpeg
import numpy as np
import torch
from shared_data import MOCAP  # bench/shared_data.py, beside this script

import pipeline  # noqa: F401
from pipeline import rotations as rot
from pipeline.extraction.extract import Extraction, ExtractionSettings, detect_many, fit_detections
from pipeline.extraction.fitting import FitSettings
from pipeline.extraction.keypoints import KeypointDetector
from pipeline.generation.backend import SimGenerator, film
from pipeline.generation.gaits import PATTERNS, GaitSettings, gait_sequence, travelling
from pipeline.generation.video_io import VideoMeta, read_clip, read_video, write_mp4
from pipeline.motion import Motion
from pipeline.motion.formats import read_motions
from pipeline.motion.formats.ai4animation import read_ai4animation
from pipeline.motion.lead_in import with_lead_in
from pipeline.motion.resample import resample
from pipeline.prompts.grammar import GrammarProposer
from pipeline.robot.description import APPEARANCES
from pipeline.robot.kinematics import ForwardKinematics
from pipeline.robot.model import load_robot


def errors(estimate: np.ndarray, truth: np.ndarray) -> dict[str, float]:
    return {
        "mpjpe_deg": float(np.degrees(np.abs(estimate[:, 7:] - truth[:, 7:]).mean())),
        "root_pos_cm": float(100 * np.linalg.norm(estimate[:, :3] - truth[:, :3], axis=1).mean()),
        "root_rot_deg": float(np.degrees(rot.np_apply(rot.angle_between, estimate[:, 3:7], truth[:, 3:7]).mean())),
    }


VARIANTS = ("clean", "h264", "blur", "floor", "shell", "half")


@contextlib.contextmanager
def dressed(robot, variant: str):
    """The robot's scene recoloured for the ``floor`` and ``shell`` variants while clips are filmed."""
    m = robot.model
    saved = (m.mat_rgba.copy(), m.mat_reflectance.copy(), m.mat_texid.copy())
    floor = m.geom_matid[m.geom("floor").id]
    if variant == "floor":
        m.mat_rgba[floor] = [0.75, 0.5, 0.3, 1.0]
        m.mat_reflectance[floor] = 0.0
    elif variant == "shell":
        robot_materials = [i for i in range(m.nmat) if i != floor]
        m.mat_rgba[robot_materials, :3] *= [1.0, 0.85, 0.55]
    try:
        yield
    finally:
        m.mat_rgba[:], m.mat_reflectance[:], m.mat_texid[:] = saved


def degrade_video(path: Path, variant: str, fps: float) -> None:
    """The ``h264`` and ``blur`` variants, in place: same frames and rate, as the metadata says."""
    if variant == "h264":
        tmp = path.with_suffix(".low.mp4")
        subprocess.run([imageio_ffmpeg.get_ffmpeg_exe(), "-loglevel", "error", "-y", "-i", str(path), "-c:v", "libx264",
                        "-b:v", "150k", str(tmp)], check=True)  # fmt: skip
        tmp.replace(path)
    elif variant == "blur":
        frames, _ = read_video(path)
        kernel = np.zeros((9, 9), np.float32)
        kernel[4] = 1 / 9  # a horizontal smear of 9 px: fast motion during the exposure
        write_mp4((cv2.filter2D(f, -1, kernel) for f in frames), path, fps)


SWAP_MARGIN_RAD = 0.5  # summed over a pair's six joints: below it the two legs are too alike to tell apart


def swapped_share(estimate: np.ndarray, truth: np.ndarray) -> float:
    """Frames where the front or the rear pair's legs fit the truth clearly better exchanged (left ↔ right, with
    the abduction's sign mirrored) than as they are."""
    mirror = np.array([-1.0, 1.0, 1.0])
    legs_e, legs_t = estimate[:, 7:].reshape(-1, 4, 3), truth[:, 7:].reshape(-1, 4, 3)
    swapped = np.zeros(len(estimate), dtype=bool)
    for left, right in ((0, 1), (2, 3)):
        kept = np.abs(legs_e[:, left] - legs_t[:, left]).sum(1) + np.abs(legs_e[:, right] - legs_t[:, right]).sum(1)
        exchanged = (np.abs(legs_e[:, left] - mirror * legs_t[:, right]).sum(1)
                     + np.abs(legs_e[:, right] - mirror * legs_t[:, left]).sum(1))  # fmt: skip
        swapped |= exchanged + SWAP_MARGIN_RAD < kept
    return float(swapped.mean())


def in_view(robot, motion: Motion, camera) -> np.ndarray:
    """(T,) frames in which every landmark projects inside the image. The walking clips leave the fixed
    view within a second; what is out of view cannot be extracted (screening cuts such clips off), so
    errors are measured over the frames in view."""
    fk = ForwardKinematics(robot, dtype=torch.float64)
    pixels = camera.project_np(fk.landmarks(torch.tensor(motion.states)).numpy())  # (T, K, 2)
    return camera.inside(pixels).all(1)


def running_gait(robot, index: int, fps: float = 24.0) -> Motion:
    """Gait ``index`` of the development set: pattern ``index`` (cycling through them), running forward along its
    heading from the camera's target."""
    rng = np.random.default_rng(2000 + index)
    pattern = list(PATTERNS)[index % len(PATTERNS)]
    states = gait_sequence(robot, rng, GaitSettings(fps=fps, seconds=2.0, turn_rate=(-1.0, 1.0)), pattern=pattern)
    speed = rng.uniform(0.5, 2.0)
    return Motion(travelling(states, speed, fps), fps, name=f"{pattern} {speed:.1f} m/s")


def film_clips(robot, args, folder: Path) -> list[dict]:
    """The `sim`, gait and mocap clips filmed into ``folder`` (one folder each), listed in clips.json."""
    clips = []
    generator = SimGenerator(robot)
    camera = robot.canonical_camera.scaled(0.5 if args.variant == "half" else 1.0)
    for i, proposal in enumerate(GrammarProposer().propose(args.clips, seed=1000)):
        made = generator.generate(proposal, None, camera, 1000 + i, folder / f"gen{i}")
        degrade_video(made.video, args.variant, made.meta.fps)
        clips.append({"name": f"sim: {proposal.text[:48]}", "dir": f"gen{i}", "skip": 0})
    for i in range(args.gait_clips):
        motion, lead = with_lead_in(running_gait(robot, i), robot.default_state())
        made = film(robot, motion, camera, folder / f"gait{i}")
        degrade_video(made.video, args.variant, made.meta.fps)
        clips.append({"name": f"gait: {motion.name}", "dir": f"gait{i}", "skip": lead})
    for path in [p for p in sorted(MOCAP.glob("*.txt")) if p.name != "LICENSE.txt"][: args.mocap_clips]:
        motion, lead = with_lead_in(resample(read_ai4animation(path), 24.0), robot.default_state())
        made = film(robot, motion, camera, folder / path.stem)
        degrade_video(made.video, args.variant, made.meta.fps)
        clips.append({"name": f"mocap: {path.stem}", "dir": path.stem, "skip": lead})
    (folder / "clips.json").write_text(json.dumps(clips, indent=1))
    return clips


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--model", type=Path, required=True)
    parser.add_argument("--clips", type=int, default=4)
    parser.add_argument("--gait-clips", type=int, default=6, help="how many running gaits (our own, seeds 2000+)")
    parser.add_argument("--mocap-clips", type=int, default=None, help="how many mocap clips (default: all)")
    parser.add_argument("--device", default="cuda" if torch.cuda.is_available() else "cpu")
    parser.add_argument("--look", choices=APPEARANCES, default=None, help="the Go2's look (default: its description's)")
    parser.add_argument("--variant", choices=VARIANTS, default="clean")
    parser.add_argument("--json", type=Path)
    parser.add_argument(
        "--detect-batch", type=int, default=ExtractionSettings.detect_batch, help="frames through the model at once"
    )
    parser.add_argument("--bfloat16", action="store_true", help="the keypoint model in bfloat16")
    parser.add_argument(
        "--pack", type=int, default=1, help="clips detected together and fitted in one problem (the GPU's way)"
    )
    parser.add_argument("--keep", type=Path, help="film the clips into this folder (with clips.json) and keep them")
    parser.add_argument("--clips-from", type=Path, help="extract the clips a --keep run filmed instead of filming")
    args = parser.parse_args()
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True).stdout.strip()
    gpu = torch.cuda.get_device_name() if torch.cuda.is_available() else "none"
    print(
        f"machine: {platform.node()} ({os.cpu_count()} CPUs, GPU {gpu}), device {args.device}, commit {commit}, "
        f"model {args.model}"
    )
    robot = load_robot("go2", appearance=args.look)
    print(f"look: {robot.description.appearance}, variant: {args.variant}")
    detector = KeypointDetector(args.model, device=args.device, bfloat16=args.bfloat16)
    print(f"keypoint model in {'bfloat16' if detector.bfloat16 else 'float32'}")
    settings = FitSettings()
    rows = []

    fk = ForwardKinematics(robot, dtype=torch.float64)

    def measure(name: str, result: Extraction, truth: Motion, skip: int, camera) -> dict:
        """Compare one clip's extraction with its truth over the frames in view after the first `skip`."""
        seconds = result.seconds["detect"] + result.seconds["fit"]
        seen = in_view(robot, truth, camera)
        px = result.fit.reprojection_px[seen]
        keep = seen & (np.arange(len(seen)) >= skip)
        truth_px = camera.project_np(fk.landmarks(torch.tensor(truth.states[keep])).numpy())
        return {
            "clip": name,
            "frames": len(seen),
            "in_view": int(seen.sum()),
            "seconds": seconds,
            "detect_s": result.seconds["detect"],
            "fit_s": result.seconds["fit"],
            "mean_px": float(px.mean()),
            "max_px": float(px.max()),
            "detect_px": float(np.linalg.norm(result.keypoints[keep] - truth_px, axis=-1).mean()),
            **errors(result.fit.frame_states[keep], truth.states[keep]),
            "swapped": swapped_share(result.fit.frame_states[keep], truth.states[keep]),
        }

    if args.clips_from is None:
        # Kept until the clips are extracted, below (a temporary folder unless --keep names one).
        folder = args.keep or Path(tempfile.mkdtemp(prefix="unimo_extraction_bench_"))
        folder.mkdir(parents=True, exist_ok=True)
        with dressed(robot, args.variant):
            clips = film_clips(robot, args, folder)
    else:
        folder = args.clips_from
        clips = json.loads((folder / "clips.json").read_text())
    # Clips detected and fitted --pack at a time, as the extraction actor packs the clips that arrive together.
    extractions = []
    for i in range(0, len(clips), args.pack):
        read = []
        for clip in clips[i : i + args.pack]:
            started, meta = time.perf_counter(), VideoMeta.read(folder / clip["dir"] / "video.json")
            read.append((read_clip(folder / clip["dir"] / "video.mp4", meta), meta, time.perf_counter() - started))
        found = detect_many(robot, detector, [(f, m) for f, m, _ in read], args.detect_batch, [r for *_, r in read])
        extractions += fit_detections(robot, found, settings, args.device)
    for clip, extraction in zip(clips, extractions, strict=True):
        (truth,) = read_motions(folder / clip["dir"] / "truth.npz")
        camera = VideoMeta.read(folder / clip["dir"] / "video.json").camera_model()  # the one it was filmed with
        rows.append(measure(clip["name"], extraction, truth, clip["skip"], camera))
    keys = ["detect_px", "mean_px", "max_px", "mpjpe_deg", "root_pos_cm", "root_rot_deg", "swapped", "seconds"]
    print(f"{'clip':52s} {'T':>4s} {'in view':>7s} " + " ".join(f"{k:>12s}" for k in keys))
    for r in rows:
        print(f"{r['clip']:52s} {r['frames']:4d} {r['in_view']:7d} " + " ".join(f"{r[k]:12.2f}" for k in keys))
    overall = {k: float(np.mean([r[k] for r in rows])) for k in keys}
    # Over all frames extracted: a per-clip ratio would scale a 25-frame clip's fixed cost (model, PnP) up 10×.
    per240 = 240 * sum(r["seconds"] for r in rows) / sum(r["frames"] for r in rows)
    print(f"{'overall (mean of clips)':52s} {'':12s} " + " ".join(f"{overall[k]:12.2f}" for k in keys))
    frames = sum(r["frames"] for r in rows)
    detect_s, fit_s = (240 * sum(r[k] for r in rows) / frames for k in ("detect_s", "fit_s"))
    print(
        f"seconds per 240 frames (detect + fit, all clips' frames together): {per240:.1f} "
        f"(detect {detect_s:.1f}, fit {fit_s:.1f}; detect batch {args.detect_batch}, fit packs of {args.pack})"
    )
    if args.clips_from is None and args.keep is None:
        shutil.rmtree(folder)
    if args.json:
        args.json.write_text(
            json.dumps(
                {"look": robot.description.appearance, "rows": rows, "overall": overall, "seconds_per_240": per240},
                indent=2,
            )
        )


if __name__ == "__main__":
    main()
