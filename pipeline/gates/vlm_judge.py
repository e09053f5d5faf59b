"""The paper's quality filter: a vision-language model scores sampled frames of a clip.

Scores 1–10 for identity consistency (one robot, same body and colours throughout), naturalness
(physically plausible motion) and prompt alignment (it does what the prompt asks), from any
OpenAI-compatible endpoint that takes image inputs. A clip passes when every score reaches the minimum.
"""

from __future__ import annotations

import base64
from dataclasses import dataclass

import cv2
import numpy as np
from pydantic import BaseModel, Field

from pipeline.chat import ChatClient
from pipeline.gates.decision import GateDecision
from pipeline.gates.screening import Clip

CRITERIA = ("identity_consistency", "naturalness", "prompt_alignment")

JUDGE_PROMPT = (
    "You judge generated videos of a quadruped robot dog filmed by a fixed camera. The frames below are "
    "sampled in order from one clip. The clip should show: {prompt!r}.\n"
    "Score from 1 (worst) to 10 (best):\n"
    "- identity_consistency: it stays one rigid robot with the same body, legs and colours in every frame;\n"
    "- naturalness: the motion is physically plausible for a real robot dog (no melting, teleporting, extra legs);\n"
    "- prompt_alignment: the robot does what the prompt asks.\n"
    'Reply with JSON only: {{"identity_consistency": n, "naturalness": n, "prompt_alignment": n, "comment": "..."}}'
)


class _Scores(BaseModel):
    identity_consistency: float = Field(ge=1, le=10)
    naturalness: float = Field(ge=1, le=10)
    prompt_alignment: float = Field(ge=1, le=10)
    comment: str = ""


@dataclass
class VLMJudge:
    client: ChatClient
    frames: int = 8
    min_score: float = 6.0
    max_side: int = 512  # frames are downscaled to this longest side before sending
    name: str = "vlm"
    criteria: tuple[str, ...] = CRITERIA  # the scores that decide (the alignment gate asks for prompt_alignment)

    def _image(self, frame: np.ndarray) -> dict:
        h, w = frame.shape[:2]
        scale = min(1.0, self.max_side / max(h, w))
        if scale < 1.0:
            frame = cv2.resize(frame, (round(w * scale), round(h * scale)), interpolation=cv2.INTER_AREA)
        ok, jpeg = cv2.imencode(".jpg", frame[:, :, ::-1], [cv2.IMWRITE_JPEG_QUALITY, 85])
        if not ok:
            raise ValueError("could not encode a frame as JPEG")
        url = "data:image/jpeg;base64," + base64.b64encode(jpeg.tobytes()).decode()
        return {"type": "image_url", "image_url": {"url": url}}

    def screen(self, clip: Clip) -> GateDecision:
        picked = np.linspace(0, len(clip.frames) - 1, min(self.frames, len(clip.frames))).round().astype(int)
        prompt = str(clip.meta.prompt.get("text", ""))
        content = [{"type": "text", "text": JUDGE_PROMPT.format(prompt=prompt)}]
        content += [self._image(clip.frames[t]) for t in picked]
        reply = self.client.ask_json([{"role": "user", "content": content}], _Scores.model_validate)
        scores = {f"vlm_{c}": float(getattr(reply, c)) for c in self.criteria}
        low = [
            f"{c.replace('_', ' ')} {getattr(reply, c):g}" for c in self.criteria if getattr(reply, c) < self.min_score
        ]
        if low:
            note = f" ({reply.comment[:200]})" if reply.comment else ""
            return GateDecision(False, scores, f"VLM judge scores below {self.min_score:g}: {', '.join(low)}{note}")
        return GateDecision(
            True, scores, "VLM judge: " + ", ".join(f"{c} {getattr(reply, c):g}" for c in self.criteria)
        )
