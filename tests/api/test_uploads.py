"""Videos a batch brings instead of generating: upload, name in a prompt, start after generation."""

from __future__ import annotations

import json

import numpy as np
import pytest

from pipeline.generation.video_io import write_mp4
from services import apikeys, records
from services.lifecycle import STAGES, MotionState, RunState
from services.models import Motion, StageRun


@pytest.fixture
def clip(tmp_path) -> bytes:
    frames = np.random.default_rng(0).integers(0, 255, (16, 48, 64, 3), dtype=np.uint8)
    write_mp4(frames, tmp_path / "clip.mp4", fps=24)
    return (tmp_path / "clip.mp4").read_bytes()


def upload(client, auth, data: bytes):
    return client.post("/api/v1/uploads", content=data, headers=auth | {"Content-Type": "video/mp4"})


def test_an_uploaded_clip_is_stored_once_by_its_content_and_described(client, auth, clip, services):
    first = upload(client, auth, clip)
    assert first.status_code == 201, first.text
    body = first.json()
    assert body["key"].startswith("uploads/k") and body["key"].endswith(".mp4")
    assert (body["width"], body["height"], body["frames"], body["fps"]) == (64, 48, 16, 24.0)
    assert upload(client, auth, clip).json()["key"] == body["key"]  # the same bytes: the same key
    assert services.artifacts.get_bytes(body["key"]) == clip


@pytest.mark.parametrize(("data", "fragment"), [(b"not a video at all", "not a readable video"), (b"", "empty")])
def test_what_is_not_a_video_is_refused_at_upload(client, auth, clip, data, fragment):
    r = upload(client, auth, data)
    assert r.status_code == 422 and fragment in r.json()["detail"]
    assert upload(client, {}, clip).status_code == 401


def test_an_upload_over_its_limits_is_refused(client, auth, clip, services):
    services.settings.max_upload_frames = 10
    r = upload(client, auth, clip)
    assert r.status_code == 422 and "16 frames, at most 10" in r.json()["detail"]
    services.settings.max_upload_bytes = 1000
    assert upload(client, auth, clip).status_code == 413


def test_a_batch_brings_its_clips_and_its_motions_start_at_screening(client, auth, clip, services):
    key = upload(client, auth, clip).json()["key"]
    camera = {"width": 64, "height": 48, "fovy": 50.0, "position": [2.0, -2.0, 1.0],
              "rotation": np.eye(3).tolist()}  # fmt: skip
    body = {"prompts": [{"text": "sits down", "video": key}, {"text": "waves", "video": key, "camera": camera},
                        "bows"]}  # fmt: skip
    r = client.post("/api/v1/batches", json=body, headers=auth)
    assert r.status_code == 201, r.text
    with services.db.session() as s:
        assert records.start_pending(s, STAGES, limit=10) == 3
        motions = s.query(Motion).filter_by(batch_id=r.json()["id"]).order_by(Motion.id).all()
        assert [m.state for m in motions] == [MotionState.SCREENING, MotionState.SCREENING, MotionState.GENERATING]
        runs = {m.id: {run.stage: run for run in s.query(StageRun).filter_by(motion_id=m.id)} for m in motions}
        brought = runs[motions[0].id]["generating"]
        assert brought.state == RunState.SUCCEEDED and brought.worker == "import" and brought.metrics["imported"]
        assert runs[motions[0].id]["screening"].state == RunState.QUEUED
        assert runs[motions[2].id]["generating"].state == RunState.QUEUED  # the prompt without a clip generates
        metas = [json.loads(services.artifacts.get_bytes(runs[m.id]["generating"].outputs["video_meta"]))
                 for m in motions[:2]]  # fmt: skip
        assert all(runs[m.id]["generating"].outputs["video"] == key for m in motions[:2])
    stats = client.get("/api/v1/stats", params={"batch_id": r.json()["id"]}).json()
    assert stats["imported"] == 2  # and the generation row counts only the prompt that generates
    assert {g["stage"]: g["entered"] for g in stats["funnel"]} == {"generating": 1, "screening": 2}
    canonical, given = metas
    assert canonical["prompt"]["text"] == "sits down" and canonical["generator"] == "external"
    assert (canonical["width"], canonical["height"], canonical["num_frames"], canonical["fps"]) == (64, 48, 16, 24.0)
    assert canonical["camera"]["width"] == 64 and canonical["camera"]["fovy"] != 50.0  # the robot's own camera
    assert given["camera"]["fovy"] == 50.0 and given["camera"]["position"] == [2.0, -2.0, 1.0]


@pytest.mark.parametrize(
    ("prompt", "extra", "fragment"),
    [
        ({"text": "sit", "video": "m00000001/generating/1/video.mp4"}, {}, "its own uploads"),
        ({"text": "sit", "video": "uploads/k1/../../etc.mp4"}, {}, "invalid artifact key"),
        ({"text": "sit", "video": "imports/missing.mp4"}, {}, "no such video"),
        ({"text": "sit", "video": "imports/a.mp4"}, {"candidates_per_prompt": 2}, "one candidate"),
        ({"text": "sit", "camera": {"width": 64}}, {}, "give both or neither"),
        ({"text": "sit", "video": "imports/a.mp4", "camera": {"width": 64}}, {}, "not a camera"),
    ],
)
def test_a_clip_a_batch_cannot_bring_is_a_422_and_records_nothing(client, auth, services, prompt, extra, fragment):
    r = client.post("/api/v1/batches", json={"prompts": [prompt], **extra}, headers=auth)
    assert r.status_code == 422 and fragment in r.text, r.text
    assert client.get("/api/v1/batches").json()["items"] == []


def test_a_key_may_not_bring_another_keys_upload_but_any_may_bring_the_operators_imports(client, auth, clip, services):
    with services.db.session() as s:
        other = {"Authorization": f"Bearer {apikeys.create_key(s, 'other')[1]}"}
    theirs = upload(client, other, clip).json()["key"]
    r = client.post("/api/v1/batches", json={"prompts": [{"text": "sit", "video": theirs}]}, headers=auth)
    assert r.status_code == 422 and "its own uploads" in r.json()["detail"]
    services.artifacts.put_bytes("imports/shared/clip.mp4", clip)  # placed by the operator, never uploaded
    r = client.post("/api/v1/batches", json={"prompts": [{"text": "sit", "video": "imports/shared/clip.mp4"}]},
                    headers=auth)  # fmt: skip
    assert r.status_code == 201, r.text
