"""The choreographer: behaviour program → smooth, kinematically valid Motion.

Behaviours are laid out in time (``plan``), each primitive fills its segment's signals, and the feet are
then solved, not animated: stance feet stay on their world anchors (no sliding, on the floor), stepping
feet follow their arcs, gesture feet follow the body; leg IK gives the 12 joints inside their limits. A
segment whose feet cannot be reached, whose joints pass their motors' speed, or whose travel takes the robot
out of its fixed camera's view is replayed with less amplitude.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch

from pipeline import rotations as rot
from pipeline.generation.choreography.primitives import PRIMITIVES
from pipeline.generation.choreography.shapes import smoothstep
from pipeline.generation.choreography.signals import FPS, Signals, Step
from pipeline.motion import Motion
from pipeline.motion.velocity import joint_velocity
from pipeline.prompts.proposal import BehaviourCall, Proposal, ProposalError
from pipeline.prompts.vocabulary import AMPLITUDES
from pipeline.robot.ik import solve_feet
from pipeline.robot.kinematics import ForwardKinematics
from pipeline.robot.model import Robot

STAND_S = 0.6  # standing still at both ends
MIN_CLIP_S, MAX_CLIP_S = 5.0, 15.0
REACH_TOLERANCE = 0.004  # m: a stance foot further than this from its anchor is "not reached"
# Of each motor's speed limit, what a choreographed joint may use: the rest is room for an extraction's noise, so
# that a filmed clip of a good motion does not come back over the limit.
SPEED_SHARE = 0.9
# The stage is what the robot's fixed camera sees: every landmark stays this share of the frame's height inside
# its edges (the shell and feet reach past the landmarks), or the segment that carried it there travels less.
STAGE_MARGIN = 0.06


class ChoreographyError(ValueError):
    pass


@dataclass(frozen=True)
class Segment:
    call: BehaviourCall
    start: int  # frame
    frames: int


def plan(calls: tuple[BehaviourCall, ...], tempo: float = 1.0) -> tuple[list[Segment], int]:
    """Lay behaviours out in time: 5–15 s with standing frames at both ends."""
    if not calls:
        raise ChoreographyError("nothing to choreograph: the prompt names no known behaviour")
    seconds = np.array([c.seconds(tempo) for c in calls])
    body = seconds.sum()
    room = MAX_CLIP_S - 2 * STAND_S - len(calls) / FPS  # per-segment rounding never pushes past 15 s
    if body > room:
        seconds *= room / body
    pad_frames = max(round(STAND_S * FPS), math.ceil((MIN_CLIP_S * FPS - round(seconds.sum() * FPS)) / 2))
    segments, t = [], pad_frames
    for call, s in zip(calls, seconds, strict=True):
        n = round(s * FPS)
        segments.append(Segment(call, t, n))
        t += n
    total = t + pad_frames + 1
    return segments, total


@dataclass
class Choreography:
    motion: Motion
    segments: list[Segment]
    contact: np.ndarray  # (T, 4) True where the foot is planted
    feet: np.ndarray  # (T, 4, 3) solved foot positions
    residual: np.ndarray  # (T, 4) distance of each foot from its target after IK
    reach_error: float  # m, worst planted-foot error


class Choreographer:
    def __init__(self, robot: Robot):
        self.robot = robot
        self.fk = ForwardKinematics(robot, dtype=torch.float64)
        stand = torch.as_tensor(robot.default_state())
        feet = self.fk.feet(stand).numpy()
        self.neutral_body = feet - robot.default_state()[:3]  # default pose: body frame = world frame
        self.contact_z = float(feet[:, 2].mean())
        self.stand_height = float(robot.default_state()[2])

    def __call__(self, proposal: Proposal, name: str = "", seed: int | None = None) -> Choreography:
        """With a seed, amplitudes and durations vary a little (±12 %, ±8 %): candidates of one prompt
        differ the way several takes of a real performance do."""
        rng = np.random.default_rng(seed) if seed is not None else None
        tempo = 1.0 if rng is None else float(rng.uniform(0.92, 1.08))
        try:
            program = proposal.program()
        except ProposalError as exc:
            raise ChoreographyError(str(exc)) from None
        segments, total = plan(program, tempo)
        scales = [
            AMPLITUDES[s.call.amplitude] * (1.0 if rng is None else float(rng.uniform(0.88, 1.12))) for s in segments
        ]
        for _ in range(6):
            result = self._solve(segments, total, scales)
            # Too far for the legs, too fast for the motors or out of the camera's view: the same behaviour, smaller.
            smaller = (
                self._unreached_segment(result, segments)
                or self._too_fast_segment(result, segments)
                or self._off_stage_segment(result, segments)
            )
            if smaller is None:
                break
            bad, factor = smaller
            scales[bad] *= factor
        meta = {
            "generator": "choreographer",
            "prompt": proposal.text,
            "instruction": proposal.instruction,
            "behaviours": [s.call.name for s in segments],
            "amplitude_scales": [round(a, 3) for a in scales],
            "seed": seed,
        }
        result.motion = Motion(result.motion.states, FPS, name=name or proposal.text[:60], meta=meta)
        return result

    def _solve(self, segments: list[Segment], total: int, scales: list[float]) -> Choreography:
        filled = []
        for seg, amp in zip(segments, scales, strict=True):
            sig = Signals(seg.frames)
            PRIMITIVES[seg.call.name](sig, np.linspace(0.0, 1.0, seg.frames), amp, seg.call)
            filled.append((seg.start, sig))
        return self.assemble(filled, total, segments)

    def assemble(self, filled: list[tuple[int, Signals]], total: int, segments: list[Segment]) -> Choreography:
        """Signals laid out at their start frames over a clip of ``total`` frames: the feet placed, the legs solved
        (``segments``: the behaviours they came from, for the record; none for signals of no behaviour)."""
        dz, pitch, roll, yaw = (np.zeros(total) for _ in range(4))
        shift = np.zeros((total, 2))
        lift = np.zeros((total, 4))
        gesture = np.zeros((total, 4, 3))
        base = np.zeros((total, 3))  # x, y, heading
        steps: list[Step] = []
        for start, sig in filled:
            end = start + sig.n
            sl = slice(start, end)
            dz[sl] += sig.dz
            pitch[sl] += sig.pitch
            roll[sl] += sig.roll
            yaw[sl] += sig.yaw
            shift[sl] += sig.shift
            lift[sl] = np.maximum(lift[sl], sig.lift)
            gesture[sl] += sig.gesture
            origin = base[start - 1] if start > 0 else np.zeros(3)
            c, s_ = math.cos(origin[2]), math.sin(origin[2])
            travel = sig.travel
            base[sl, 0] = origin[0] + c * travel[:, 0] - s_ * travel[:, 1]
            base[sl, 1] = origin[1] + s_ * travel[:, 0] + c * travel[:, 1]
            base[sl, 2] = origin[2] + travel[:, 2]
            base[end:] = base[end - 1]
            steps += [Step(st.leg, st.start + start, st.end + start, st.height, st.lead) for st in sig.steps]

        heading = base[:, 2] + yaw
        cy, sy = np.cos(base[:, 2]), np.sin(base[:, 2])
        root_pos = np.stack(
            [
                base[:, 0] + cy * shift[:, 0] - sy * shift[:, 1],
                base[:, 1] + sy * shift[:, 0] + cy * shift[:, 1],
                self.stand_height + dz,
            ],
            1,
        )
        quat = _ypr_to_quat(heading, pitch, roll)
        anchors, stepping = self._place_feet(base, steps, total)
        body_targets = root_pos[:, None, :] + rot.np_apply(
            rot.rotate, np.repeat(quat[:, None], 4, 1), self.neutral_body[None] + gesture
        )
        w = lift[..., None]
        targets = (1 - w) * anchors + w * body_targets
        targets[..., 2] = np.maximum(targets[..., 2], self.contact_z)
        root = torch.as_tensor(np.concatenate([root_pos, quat], 1))
        initial = torch.as_tensor(np.tile(self.robot.default_state()[7:], (total, 1)))
        ik = solve_feet(self.robot, self.fk, root, torch.as_tensor(targets), initial)
        states = np.concatenate([root_pos, quat, ik.joints.numpy()], 1)
        contact = (lift < 1e-3) & ~stepping
        feet = self.fk.feet(torch.as_tensor(states)).numpy()
        residual = ik.residual.numpy()
        reach = float(residual[contact].max()) if contact.any() else 0.0
        return Choreography(Motion(states, FPS), segments, contact, feet, residual, reach)

    def _place_feet(self, base: np.ndarray, steps: list[Step], total: int) -> tuple[np.ndarray, np.ndarray]:
        """World foot positions from the step schedule: planted between steps, arcs during steps.
        A step lands where the neutral stance will be half a stance later, so the foot stays centred."""

        def neutral(t: int, leg: int) -> np.ndarray:
            x, y, h = base[min(max(t, 0), total - 1)]
            c, s = math.cos(h), math.sin(h)
            nx, ny, _ = self.neutral_body[leg]
            return np.array([x + c * nx - s * ny, y + s * nx + c * ny, self.contact_z])

        anchors = np.zeros((total, 4, 3))
        stepping = np.zeros((total, 4), dtype=bool)
        for leg in range(4):
            planted = neutral(0, leg)
            t = 0
            for st in sorted((s for s in steps if s.leg == leg), key=lambda s: s.start):
                anchors[t : st.start, leg] = planted
                land = neutral(st.end + st.lead, leg)
                phase = smoothstep((np.arange(st.start, st.end) - st.start + 1) / (st.end - st.start))
                arc = planted[None] + phase[:, None] * (land - planted)[None]
                arc[:, 2] += st.height * np.sin(np.pi * phase)
                anchors[st.start : st.end, leg] = arc
                stepping[st.start : st.end, leg] = True
                planted, t = land, st.end
            anchors[t:, leg] = planted
        return anchors, stepping

    # Each check: (segment, factor for its amplitude) to replay smaller, or None.
    def _unreached_segment(self, chor: Choreography, segments: list[Segment]) -> tuple[int, float] | None:
        residual = np.where(chor.contact, chor.residual, 0.0)
        worst = residual.max(axis=1)
        if worst.max() <= REACH_TOLERANCE:
            return None
        return _shrink(_segment_at(segments, int(worst.argmax())))

    def _too_fast_segment(self, chor: Choreography, segments: list[Segment]) -> tuple[int, float] | None:
        """The segment where a joint goes fastest, if that is over SPEED_SHARE of its motor's limit (near a leg's
        full reach the IK's joints speed up: a smaller gesture there is a slower one)."""
        allowed = SPEED_SHARE * np.asarray(self.robot.description.motors.velocity_limits)
        share = (np.abs(joint_velocity(chor.motion)) / allowed).max(axis=1)
        return _shrink(_segment_at(segments, int(share.argmax()))) if share.max() > 1.0 else None

    def _off_stage_segment(self, chor: Choreography, segments: list[Segment]) -> tuple[int, float] | None:
        """The segment that travelled furthest before the robot first leaves the stage (None: it never does, or
        nothing travelled: no smaller walk brings it back). Travel is proportional to amplitude, so its factor is
        about the share of the segment's travel done when the robot left."""
        camera = self.robot.canonical_camera
        pixels = camera.project_np(self.fk.landmarks(torch.tensor(chor.motion.states)).numpy())
        off = np.flatnonzero(~camera.inside(pixels, STAGE_MARGIN * camera.height).all(axis=1))
        if not len(off):
            return None
        root, first = chor.motion.states[:, :2], off[0]
        ends = [min(s.start + s.frames, first) - 1 for s in segments]
        moved = [
            float(np.linalg.norm(root[end] - root[s.start - 1])) if s.start < first else 0.0
            for s, end in zip(segments, ends, strict=True)
        ]
        bad = int(np.argmax(moved))
        if moved[bad] <= 0.01:
            return None
        seg = segments[bad]
        # A segment that comes back towards where it started has travelled at least as far as it is at its end.
        whole = max(float(np.linalg.norm(root[seg.start + seg.frames - 1] - root[seg.start - 1])), moved[bad])
        return bad, float(np.clip(0.95 * moved[bad] / whole, 0.1, 0.8))


def _shrink(segment: int | None) -> tuple[int, float] | None:
    return None if segment is None else (segment, 0.8)


def _segment_at(segments: list[Segment], frame: int) -> int | None:
    for i, seg in enumerate(segments):
        if seg.start <= frame < seg.start + seg.frames:
            return i
    return None


def _ypr_to_quat(yaw: np.ndarray, pitch: np.ndarray, roll: np.ndarray) -> np.ndarray:
    """q = Rz(yaw) · Ry(pitch) · Rx(roll), w x y z."""

    def axis(v: list[float], angle: np.ndarray) -> np.ndarray:
        return rot.np_apply(rot.from_axis_angle, np.tile(v, (len(angle), 1)), angle)

    qz, qy, qx = axis([0, 0, 1.0], yaw), axis([0, 1.0, 0], pitch), axis([1.0, 0, 0], roll)
    return rot.np_apply(rot.multiply, rot.np_apply(rot.multiply, qz, qy), qx)
