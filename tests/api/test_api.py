"""The REST API as clients use it: submit, follow, cancel, inspect, download; clear 4xx for bad input."""

from __future__ import annotations

import pytest

from pipeline.extraction.fitting import FitSettings
from services import apikeys
from services.models import Batch
from tests.seed import seed_batch


def test_submit_a_batch_and_read_it_back(client, auth):
    body = {
        "name": "first",
        "prompts": ["sit down", {"text": "wave a paw", "instruction": "Wave your paw"}],
        "candidates_per_prompt": 3,
        "settings": {"gates": {"semantic_min_similarity": 0.9}},
    }
    r = client.post("/api/v1/batches", json=body, headers=auth)
    assert r.status_code == 201, r.text
    batch = r.json()
    assert batch["prompts"] == 2 and batch["motions"] == 6 and batch["counts"]["pending"] == 6
    assert batch["settings"]["gates"]["semantic_min_similarity"] == 0.9
    assert batch["settings"]["gates"]["reprojection_mean_max_px"] == 20.0  # defaults recorded too
    again = client.get(f"/api/v1/batches/{batch['id']}")
    assert again.status_code == 200 and again.json()["motions"] == 6
    assert client.get("/api/v1/batches").json()["items"][0]["id"] == batch["id"]


def test_idempotency_key_replays_the_first_answer(client, auth):
    headers = auth | {"Idempotency-Key": "retry-123"}
    first = client.post("/api/v1/batches", json={"prompts": ["sit"]}, headers=headers)
    second = client.post("/api/v1/batches", json={"prompts": ["sit"]}, headers=headers)
    assert first.status_code == 201 and second.status_code == 200
    assert first.json()["id"] == second.json()["id"]
    assert len(client.get("/api/v1/batches").json()["items"]) == 1


def test_writes_need_a_valid_key_reads_do_not_by_default(client, auth):
    assert client.post("/api/v1/batches", json={"prompts": ["sit"]}).status_code == 401
    bad = {"Authorization": "Bearer unimo_not-a-real-key"}
    assert client.post("/api/v1/batches", json={"prompts": ["sit"]}, headers=bad).status_code == 401
    assert (
        client.post(
            "/api/v1/batches", json={"prompts": ["sit"]}, headers={"X-API-Key": auth["Authorization"][7:]}
        ).status_code
        == 201
    )
    assert client.get("/api/v1/motions").status_code == 200


def test_reads_can_require_keys(client, services, auth):
    services.settings.require_keys_for_reads = True
    assert client.get("/api/v1/motions").status_code == 401
    assert client.get("/api/v1/motions", headers=auth).status_code == 200


def _stages(**stages) -> dict:
    return {"prompts": ["ok"], "settings": {"stages": stages}}


@pytest.mark.parametrize(
    ("body", "fragment"),
    [
        ({"prompts": []}, "non-empty"),
        ({}, "non-empty"),
        ({"prompts": ["   "]}, "must not be blank"),
        ({"prompts": ["x"] * 101}, "at most 100 prompts"),
        ({"prompts": ["x" * 201]}, "at most 200 characters"),
        (
            {"prompts": ["ok"], "settings": {"gates": {"semantic_threshold": 0.8}}},
            '"settings.gates.semantic_threshold"',
        ),
        (_stages(dancing={}), '"settings.stages.dancing"'),
        (_stages(tracking={"iteratoins": 5}), '"settings.stages.tracking.iteratoins"'),
        (_stages(tracking={"train": {"max_iteratons": 5}}), '"settings.stages.tracking.train.max_iteratons"'),
        (_stages(tracking={"env": {"weights": {"body_poss": 1.0}}}), "settings.stages.tracking.env.weights.body_poss"),
        (_stages(generating={"generator": "sora"}), "'sim' or 'wan22'"),
        (_stages(generating={"generator": "wan22"}), "no Wan2.2 model named 'wan22' is configured"),
        (_stages(generating={"generator": "wan22", "wan": {"num_frames": 80}}), "4k + 1"),
        (_stages(generating={"generator": "wan22", "wan": {"fp8": True}}), '"settings.stages.generating.wan.fp8"'),
        (_stages(generating={"wan": {"model": "wan22"}}), "for the wan22 generator"),
        (_stages(generating={"defects": {"rates": {"melting": 0.1}}}), "unknown defects ['melting']"),
        (_stages(generating={"defects": {"rates": {"flicker": 0.8, "hovering": 0.5}}}), "sum to at most 1"),
        (_stages(generating={"defects": {"flicker": 0.1}}), '"settings.stages.generating.defects.flicker"'),
        # Paths and URLs are not batch settings: models and endpoints are named from the server's registry.
        (_stages(generating={"wan": {"weights": "/models/wan"}}), '"settings.stages.generating.wan.weights"'),
        (_stages(extracting={"checkpoint": "/etc/passwd"}), '"settings.stages.extracting.checkpoint"'),
        (_stages(extracting={"model": "/etc/passwd"}), "no keypoint model named '/etc/passwd'"),
        (_stages(semantic_gate={"embedder": "openai/clip"}), "no CLIP model named 'openai/clip'"),
        (_stages(screening={"vlm": {"base_url": "http://169.254.169.254/"}}), "settings.stages.screening.vlm"),
        (_stages(screening={"vlm": {"endpoint": "judge"}}), "no chat endpoint named 'judge' is configured"),
        (_stages(alignment_gate={"recogniser": "/tmp/x.pt"}), "no behaviour recogniser named '/tmp/x.pt'"),
        (
            _stages(alignment_gate={"vlm": {"endpoint": "judge"}}),
            "stages.alignment_gate.vlm.endpoint: no chat endpoint",
        ),
        (_stages(alignment_gate={"threshold": 0.5}), '"settings.stages.alignment_gate.threshold"'),
        ({"prompts": ["ok"], "settings": {"robot": "spot"}}, "no robot named 'spot'"),
        ({"prompts": ["ok"], "preset": "turbo"}, '"preset"'),
        ({"prompts": [{"text": "ok", "behaviours": [{"name": "moonwalk"}]}]}, "unknown behaviour 'moonwalk'"),
        ({"prompts": ["ok"], "colour": "red"}, "colour"),
        ({"prompts": ["ok"], "candidates_per_prompt": 0}, "candidates_per_prompt"),
        ({"propose": 5}, "no prompt proposer"),
    ],
)
def test_bad_batches_get_clear_4xx_naming_the_path(client, auth, body, fragment):
    r = client.post("/api/v1/batches", json=body, headers=auth)
    assert r.status_code == 422, r.text
    assert fragment in r.text
    assert client.get("/api/v1/batches").json()["items"] == []  # nothing was stored


@pytest.mark.parametrize(
    "settings",
    [
        {"stages": {"screening": {"vlm": {"endpoint": "judge", "api_key": "sk-live-123"}}}},
        {"stages": {"generating": {"wan": {"hf_token": "hf_abc"}}}},
        {"gates": {"Authorization": "Bearer xyz"}},
        {"stages": {"tracking": {"env": {"db_password": "hunter2"}}}},
    ],
)
def test_a_secret_in_batch_settings_is_refused_and_never_stored(client, auth, services, settings):
    r = client.post("/api/v1/batches", json={"prompts": ["sit"], "settings": settings}, headers=auth)
    assert r.status_code == 422 and "never carry secrets" in r.text
    secret = next(v for v in _leaves(settings) if isinstance(v, str) and v not in ("judge",))
    assert secret not in r.text  # the refusal does not echo it either
    with services.db.session() as s:
        assert s.query(Batch).count() == 0


def _leaves(data):
    if isinstance(data, dict):
        for value in data.values():
            yield from _leaves(value)
    else:
        yield data


def test_every_read_of_a_batch_shows_its_resolved_settings(client, auth):
    body = {"prompts": ["sit"], "settings": {"seed": 7, "stages": {"tracking": {"train": {"max_iterations": 50}}}}}
    created = client.post("/api/v1/batches", json=body, headers=auth).json()
    reads = [created, client.get(f"/api/v1/batches/{created['id']}").json(), client.get("/api/v1/batches").json()]
    for batch in (reads[0], reads[1], reads[2]["items"][0]):
        s = batch["settings"]
        assert s["seed"] == 7 and s["robot"] == "go2"
        assert s["stages"]["tracking"]["train"]["max_iterations"] == 50  # what was asked
        assert s["stages"]["tracking"]["train"]["eval_interval"] == 100  # and every default beside it
        assert s["stages"]["tracking"]["env"]["envs_per_motion"] == 4096 and s["stages"]["tracking"]["device"] == "auto"
        assert s["stages"]["extracting"]["fit"]["iterations"] == FitSettings().iterations
        assert s["gates"]["semantic_min_similarity"] == 0.92  # the built-in embedder's calibrated threshold


def test_a_preset_lies_under_the_batchs_own_settings(client, auth):
    body = {
        "prompts": ["sit"],
        "preset": "quick",
        "settings": {"stages": {"tracking": {"train": {"eval_interval": 1}}}},
    }
    s = client.post("/api/v1/batches", json=body, headers=auth).json()["settings"]["stages"]
    assert s["generating"]["resolution_scale"] == 0.5 and s["tracking"]["train"]["max_iterations"] == 2
    assert s["tracking"]["train"]["eval_interval"] == 1


def test_prompts_reach_the_record_as_written(client, auth, services):
    written = {
        "text": "do a little moonwalk",
        "generation_prompt": "Using the given image, generate a video of the robot moonwalking backwards.",
        "description": "The robot glides backwards.",
        "instruction": "Moonwalk!",
    }
    batch = client.post("/api/v1/batches", json={"prompts": [written]}, headers=auth).json()
    motion = client.get("/api/v1/motions", params={"batch_id": batch["id"]}).json()["items"][0]
    details = client.get(f"/api/v1/motions/{motion['id']}").json()["prompt_details"]
    assert {k: details[k] for k in ("generation_prompt", "description", "instruction")} == {
        k: written[k] for k in ("generation_prompt", "description", "instruction")
    }


def test_non_utf8_and_oversized_bodies_are_refused(client, auth):
    r = client.post(
        "/api/v1/batches", content=b'{"prompts": ["\xff\xfe"]}', headers=auth | {"Content-Type": "application/json"}
    )
    assert r.status_code in (400, 422) and "detail" in r.json()
    r = client.post(
        "/api/v1/batches", content=b"{" + b" " * 60_000 + b"}", headers=auth | {"Content-Type": "application/json"}
    )
    assert r.status_code == 413


def test_motions_filter_and_paginate_with_a_cursor(client, services):
    batch_id = seed_batch(services.db, services.artifacts, n=30)
    seen, cursor = [], None
    while True:
        r = client.get(
            "/api/v1/motions", params={"batch_id": batch_id, "limit": 7} | ({"cursor": cursor} if cursor else {})
        )
        page = r.json()
        seen += [m["id"] for m in page["items"]]
        cursor = page["next_cursor"]
        if cursor is None:
            break
    assert len(seen) == 30 == len(set(seen))
    rejected = client.get("/api/v1/motions", params={"state": "rejected", "limit": 500}).json()["items"]
    assert rejected and all(m["state"] == "rejected" and m["reason"] for m in rejected)
    at_semantic = client.get("/api/v1/motions", params={"stage": "semantic_gate", "limit": 500}).json()["items"]
    assert all(m["end_stage"] == "semantic_gate" for m in at_semantic)
    assert client.get("/api/v1/motions", params={"state": "bogus"}).status_code == 422


def test_a_motion_shows_its_runs_metrics_and_artifact_links(client, services):
    seed_batch(services.db, services.artifacts, n=5)
    motion = client.get("/api/v1/motions", params={"state": "accepted"}).json()["items"][0]
    detail = client.get(f"/api/v1/motions/{motion['id']}").json()
    assert [r["stage"] for r in detail["runs"]] == ["generating", "semantic_gate", "geometric_gate", "tracking"]
    assert "similarity" in detail["runs"][1]["metrics"]
    link = detail["runs"][0]["artifacts"]["video"]
    assert motion["video"] == link
    download = client.get(link)
    assert download.status_code == 200 and download.content == b"\x00" * 16
    assert client.get("/api/v1/motions/999999").status_code == 404


@pytest.mark.parametrize("key", ["..%2F..%2Fetc%2Fpasswd", "m1/%2E%2E/%2E%2E/x", "%2Fetc%2Fpasswd"])
def test_artifact_downloads_cannot_traverse(client, key):
    r = client.get(f"/api/v1/artifacts/{key}")
    assert r.status_code in (400, 404)
    assert b"root:" not in r.content


def test_cancel_a_batch(client, auth):
    batch = client.post("/api/v1/batches", json={"prompts": ["a", "b"]}, headers=auth).json()
    assert client.post(f"/api/v1/batches/{batch['id']}/cancel").status_code == 401
    r = client.post(f"/api/v1/batches/{batch['id']}/cancel", headers=auth)
    assert r.status_code == 200
    assert r.json()["counts"]["cancelled"] == 2 and r.json()["cancelled_at"]
    assert client.post("/api/v1/batches/9999/cancel", headers=auth).status_code == 404


def test_stats_give_the_funnel_pass_rates_and_distributions(client, services):
    batch_id = seed_batch(services.db, services.artifacts, n=40)
    other = seed_batch(services.db, services.artifacts, n=10, seed=1)
    stats = client.get("/api/v1/stats", params={"batch_id": batch_id}).json()
    assert stats["total"] == 40
    gates = {g["stage"]: g for g in stats["funnel"]}
    assert list(gates) == ["generating", "semantic_gate", "geometric_gate", "tracking"]
    sem = gates["semantic_gate"]
    assert sem["entered"] == 40 and sem["passed"] + sem["rejected"] == 40
    assert sem["pass_rate"] == pytest.approx(sem["passed"] / 40)
    assert gates["geometric_gate"]["entered"] == sem["passed"]
    assert stats["states"]["accepted"] == gates["tracking"]["passed"]
    hist = stats["distributions"]["semantic_gate"]["similarity"]
    assert hist["count"] == 40 and sum(hist["counts"]) == 40
    if sem["rejected"]:
        assert stats["rejection_reasons"]["semantic_gate"]["similarity"] == sem["rejected"]
    paths = stats["tracking_paths"]  # which start each tracking decision took, from the stage's metrics
    assert set(paths) <= {"zero_shot", "fine_tune", "scratch", "infeasible"} and len(paths) > 1
    assert paths.get("infeasible", {"accepted": 0})["accepted"] == 0
    assert sum(p["accepted"] for p in paths.values()) == gates["tracking"]["passed"]
    assert sum(p["rejected"] for p in paths.values()) == gates["tracking"]["rejected"]
    assert paths.get("zero_shot", {"rejected": 0})["rejected"] == 0
    overall = client.get("/api/v1/stats").json()
    assert overall["total"] == 50
    assert client.get("/api/v1/stats", params={"batch_id": other}).json()["total"] == 10


def test_dataset_manifest_and_health(client, services):
    import numpy as np

    from pipeline.motion import Motion

    stand = np.tile([0, 0, 0.27, 1, 0, 0, 0, *[0.0, 0.9, -1.8] * 4], (5, 1))
    for i in (4, 8):
        services.dataset.write(i, Motion(stand, 50.0), {"prompt": f"p{i}", "duration": 0.08})
    services.dataset.refresh_index()
    m = client.get("/api/v1/dataset", params={"limit": 1}).json()
    assert m["info"]["count"] == 2 and m["motions"][0]["motion_id"] == 4 and m["next_cursor"] == 4
    assert client.get("/api/v1/dataset", params={"cursor": 4}).json()["motions"][0]["motion_id"] == 8
    h = client.get("/api/v1/health").json()
    assert h["status"] == "ok" and h["database"] == "ok"


def test_the_openapi_document_is_clean(client):
    spec = client.get("/openapi.json").json()
    paths = spec["paths"]
    for path in [
        "/api/v1/batches",
        "/api/v1/batches/{batch_id}",
        "/api/v1/batches/{batch_id}/cancel",
        "/api/v1/motions",
        "/api/v1/motions/{motion_id}",
        "/api/v1/artifacts/{key}",
        "/api/v1/stats",
        "/api/v1/dataset",
        "/api/v1/health",
    ]:
        assert path in paths, path
    assert "Idempotency-Key" in str(paths["/api/v1/batches"]["post"]["parameters"])


def test_propose_n_uses_the_configured_proposer(client, services, auth):
    from services.container import make_proposer

    services.proposer = make_proposer(services.settings)
    body = {"propose": 12, "candidates_per_prompt": 2, "settings": {"seed": 3}}
    batch = client.post("/api/v1/batches", json=body, headers=auth).json()
    assert batch["prompts"] == 12 and batch["motions"] == 24
    motion = client.get("/api/v1/motions", params={"batch_id": batch["id"], "limit": 1}).json()["items"][0]
    details = client.get(f"/api/v1/motions/{motion['id']}").json()["prompt_details"]
    assert details["generation_prompt"].startswith("Using the given image") and details["instruction"]
    assert details["behaviours"]


def test_health_reports_the_dispatchers_liveness_and_the_backlog(client, services, auth):
    from services.dispatcher import DispatcherStatus

    client.post("/api/v1/batches", json={"prompts": ["a", "b"]}, headers=auth)
    h = client.get("/api/v1/health").json()
    assert h["status"] == "ok" and h["backlog"]["pending"] == 2 and h["dispatcher"] is None
    services.dispatcher_status = lambda: DispatcherStatus("d1", True, 0.4, 3, 0, 0)
    assert client.get("/api/v1/health").json()["dispatcher"]["in_flight"] == 3
    services.dispatcher_status = lambda: DispatcherStatus("d1", False, 95.0, 3, 2, 40)  # stuck on the database
    r = client.get("/api/v1/health")
    assert r.status_code == 503 and r.json()["status"] == "degraded"
    assert r.json()["dispatcher"]["database_errors"] == 40


# --- security and reliability (what an independent probe found) ----------------------------------------
def test_a_folder_or_a_symlink_out_of_the_store_is_not_an_artifact(client, services, tmp_path):
    services.artifacts.put_bytes("m00000001/generating/1/video.mp4", b"clip")
    outside = tmp_path / "outside.txt"
    outside.write_text("root:x:0:0")
    link = tmp_path / "artifacts" / "m00000001" / "generating" / "1" / "escape.txt"
    link.symlink_to(outside)
    for key in ("m00000001/generating", "m00000001/generating/1", "m00000001/generating/1/escape.txt"):
        r = client.get(f"/api/v1/artifacts/{key}")
        assert r.status_code == 404 and b"root:" not in r.content, key
    ok = client.get("/api/v1/artifacts/m00000001/generating/1/video.mp4")
    assert ok.content == b"clip" and ok.headers["x-content-type-options"] == "nosniff"
    assert ok.headers["content-disposition"] == 'attachment; filename="video.mp4"'


def test_links_never_echo_the_host_a_client_sends(client, services):
    seed_batch(services.db, services.artifacts, n=3)
    motion = client.get("/api/v1/motions", headers={"Host": "evil.example"}).json()["items"][0]
    assert motion["video"].startswith("/api/v1/artifacts/") and "evil" not in str(motion)
    services.settings.public_url = "https://unimo.example.org/"
    motion = client.get("/api/v1/motions", headers={"Host": "evil.example"}).json()["items"][0]
    assert motion["video"].startswith("https://unimo.example.org/api/v1/artifacts/")


def test_an_idempotency_key_replays_exactly_and_belongs_to_its_api_key(client, services, auth):
    with services.db.session() as s:
        other = {"Authorization": f"Bearer {apikeys.create_key(s, 'other')[1]}"}
    first = client.post("/api/v1/batches", json={"prompts": ["sit"]}, headers=auth | {"Idempotency-Key": "k1"})
    replay = client.post("/api/v1/batches", json={"prompts": ["sit"]}, headers=auth | {"Idempotency-Key": "k1"})
    assert (first.status_code, replay.status_code) == (201, 200) and first.json()["id"] == replay.json()["id"]
    changed = client.post("/api/v1/batches", json={"prompts": ["bow"]}, headers=auth | {"Idempotency-Key": "k1"})
    assert changed.status_code == 409 and "different request" in changed.text
    theirs = client.post("/api/v1/batches", json={"prompts": ["sit"]}, headers=other | {"Idempotency-Key": "k1"})
    assert theirs.status_code == 201 and theirs.json()["id"] != first.json()["id"]  # keys are per API key
    for blank in ("", " "):
        r = client.post("/api/v1/batches", json={"prompts": ["sit"]}, headers=auth | {"Idempotency-Key": blank})
        assert r.status_code == 422


def test_concurrent_submits_with_one_idempotency_key_all_get_the_one_batch(services, auth):
    from concurrent.futures import ThreadPoolExecutor

    from fastapi.testclient import TestClient

    from api.app import create_app

    app = create_app(services)
    headers = auth | {"Idempotency-Key": "together"}

    def submit(_):
        with TestClient(app) as c:
            return c.post("/api/v1/batches", json={"prompts": ["sit", "bow"]}, headers=headers)

    with ThreadPoolExecutor(8) as pool:
        answers = list(pool.map(submit, range(8)))
    assert sorted(r.status_code for r in answers) == [200] * 7 + [201], [r.text for r in answers]
    assert len({r.json()["id"] for r in answers}) == 1
    with services.db.session() as s:
        assert s.query(Batch).count() == 1


def test_batches_and_keys_have_motion_quotas(client, services, auth):
    services.settings.max_motions_per_batch = 20
    services.settings.max_active_motions_per_key = 30
    big = {"prompts": ["a", "b", "c"], "candidates_per_prompt": 8}  # 24 motions
    r = client.post("/api/v1/batches", json=big, headers=auth)
    assert r.status_code == 422 and "at most 20 motions" in r.text
    assert (
        client.post("/api/v1/batches", json={"propose": 5, "candidates_per_prompt": 5}, headers=auth).status_code == 422
    )
    ok = {"prompts": ["a", "b"], "candidates_per_prompt": 8}  # 16
    assert client.post("/api/v1/batches", json=ok, headers=auth).status_code == 201
    r = client.post("/api/v1/batches", json=ok, headers=auth)  # 32 > 30 not yet ended
    assert r.status_code == 429 and "16 motions not yet ended" in r.text
    batch_id = client.get("/api/v1/batches").json()["items"][0]["id"]
    client.post(f"/api/v1/batches/{batch_id}/cancel", headers=auth)
    assert client.post("/api/v1/batches", json=ok, headers=auth).status_code == 201  # cancelled ones do not count


HOSTILE = [
    ('{"prompts": ["\\ud800 lone surrogate"]}', "lone surrogate"),
    ('{"prompts": ["ok"], "name": "a\\u0000b"}', "NUL"),
    ('{"prompts": ["ok"], "settings": {"gates": {"reprojection_mean_max_px": NaN}}}', "NaN"),
    ('{"prompts": ["ok"], "settings": {"gates": {"reprojection_frame_max_px": Infinity}}}', "Infinity"),
    ('{"prompts": ["ok"], "settings": {"gates": {"reprojection_frame_max_px": 1e999}}}', "Infinity"),
    ('{"prompts": ["ok"], "settings": {"seed": 123456789012345678901234567890}}', "largest number"),
    ('{"prompts": ["ok"], "settings": ' + '{"a": ' * 300 + "1" + "}" * 300 + "}", "nested deeper"),
    ('{"prompts": ["ok"], "settings": {"seed": ' + "9" * 5000 + "}}", ""),
    ('{"prompts": ["ok"], "settings": {"stages": {"tracking": {"env": {"envs_per_motion": 1e300}}}}}', ""),
]


@pytest.mark.parametrize(("body", "fragment"), HOSTILE)
def test_hostile_values_are_a_clear_4xx_and_never_reach_a_log(client, auth, services, body, fragment, capfd):
    marker = "sk-live-MARKER"
    body = body.replace('"ok"', f'"ok {marker}"')
    r = client.post("/api/v1/batches", content=body.encode(), headers=auth | {"Content-Type": "application/json"})
    assert 400 <= r.status_code < 500, r.text
    assert fragment in r.text
    logs = capfd.readouterr()
    assert marker not in logs.out + logs.err
    with services.db.session() as s:
        assert s.query(Batch).count() == 0


def test_a_chunked_body_over_the_limit_is_a_413(client, auth):
    def chunks():
        for _ in range(60):
            yield b" " * 1000

    r = client.post("/api/v1/batches", content=chunks(), headers=auth | {"Content-Type": "application/json"})
    assert r.status_code == 413


def test_an_unexpected_error_is_a_500_that_tells_and_logs_nothing_of_the_request(services, auth, capfd, monkeypatch):
    from fastapi.testclient import TestClient

    from api.app import create_app

    def broken(*args, **kwargs):
        raise RuntimeError("the request said sk-live-MARKER")

    monkeypatch.setattr("services.batches.submit", broken)
    with TestClient(create_app(services), raise_server_exceptions=False) as c:
        r = c.post("/api/v1/batches", json={"prompts": ["sk-live-MARKER"]}, headers=auth)
    assert r.status_code == 500 and r.json() == {"detail": "internal error"}
    logs = capfd.readouterr()
    assert "request_failed" in logs.out + logs.err and "MARKER" not in logs.out + logs.err


def test_the_dataset_manifest_is_served_from_the_index(client, services):
    import numpy as np

    from pipeline.motion import Motion

    stand = np.tile([0, 0, 0.27, 1, 0, 0, 0, *[0.0, 0.9, -1.8] * 4], (5, 1))
    for i in range(1, 6):
        services.dataset.write(i, Motion(stand, 50.0), {"prompt": f"p{i}", "metrics": {"tracking": {"x": i}}})
    services.dataset.refresh_index()
    for row in (services.dataset.root / "rows").glob("*.json"):
        row.unlink()  # the manifest must not need them
    page = client.get("/api/v1/dataset", params={"limit": 2, "cursor": 1}).json()
    assert [m["motion_id"] for m in page["motions"]] == [2, 3] and page["next_cursor"] == 3
    assert page["motions"][0]["metrics"] == {"tracking": {"x": 2}}  # nested values come back as they were


def test_docs_need_no_network(client):
    import re

    html = client.get("/docs").text
    assert not re.findall(r"https?://", html)
    for asset in re.findall(r'(?:src|href)="(/[^"]+)"', html):
        assert client.get(asset).status_code == 200, asset
