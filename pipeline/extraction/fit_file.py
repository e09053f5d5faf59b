"""``fit.npz``: what the extraction leaves for the gates, at the video's rate, in one documented layout.

| array            | shape     | what                                                           |
|------------------|-----------|----------------------------------------------------------------|
| frame_states     | (T, 19)   | the fitted robot state of every video frame                    |
| reprojection_px  | (T,)      | confidence-weighted mean landmark error per frame; inf: unseen |
| confidences      | (T, K)    | the detector's confidence per landmark                         |
| keypoints        | (T, K, 2) | the detected landmark pixels                                   |
| contact          | (T, 4)    | feet held planted by the fit (FL, FR, RL, RR)                  |
| fps              | ()        | the video's frame rate                                         |
| format           | ()        | ``unimo.fit/1``                                                |
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import IO

import numpy as np

from pipeline.extraction.extract import Extraction

FORMAT = "unimo.fit/1"
_ARRAYS = ("frame_states", "reprojection_px", "confidences", "keypoints", "contact")


class FitFileError(ValueError):
    """A fit file that is not one, or is damaged."""


@dataclass(frozen=True)
class FitRecord:
    frame_states: np.ndarray
    reprojection_px: np.ndarray
    confidences: np.ndarray
    keypoints: np.ndarray
    contact: np.ndarray
    fps: float

    @staticmethod
    def of(extraction: Extraction) -> FitRecord:
        fit = extraction.fit
        return FitRecord(
            fit.frame_states, fit.reprojection_px, fit.confidences, extraction.keypoints, fit.contact,
            float(extraction.meta.fps),
        )  # fmt: skip


def save_fit(record: FitRecord, path: str | Path | IO[bytes]) -> None:
    np.savez_compressed(path, format=FORMAT, fps=record.fps, **{name: getattr(record, name) for name in _ARRAYS})


def load_fit(path: str | Path | IO[bytes]) -> FitRecord:
    try:
        with np.load(path, allow_pickle=False) as data:
            if str(data.get("format", "")) != FORMAT:
                raise FitFileError(f"{path}: not a {FORMAT} file")
            arrays = {name: data[name] for name in _ARRAYS}
            fps = float(data["fps"])
    except (OSError, ValueError, KeyError) as exc:
        if isinstance(exc, FitFileError):
            raise
        raise FitFileError(f"{path}: unreadable fit file ({type(exc).__name__})") from None
    frames = len(arrays["frame_states"])
    if arrays["frame_states"].shape[1:] != (19,) or any(len(a) != frames for a in arrays.values()):
        raise FitFileError(f"{path}: arrays of different lengths or a state that is not 19-D")
    return FitRecord(**arrays, fps=fps)
