"""Stage workers turn broken inputs into rejections with reasons, and report their scores."""

from __future__ import annotations

import json
import threading

import numpy as np
import pytest
from pydantic import TypeAdapter, ValidationError

from pipeline.extraction.fit_file import FitRecord, save_fit
from workers import stages
from workers.contract import StageResources
from workers.deployment import Deployment, ModelFiles
from workers.stage_specs import product_stages
from workers.tracking import Track


def test_a_missing_video_is_a_rejection_not_a_crash(context):
    ctx = context("screening", inputs={"video": "m00000001/generating/1/video.mp4", "video_meta": "m1/x.json"})
    result = stages.screen(ctx)
    assert not result.passed and "missing" in result.reason


def test_a_corrupt_video_is_rejected_by_screening_and_extraction(context, store, go2):
    from pipeline.generation.video_io import VideoMeta

    camera = go2.canonical_camera
    meta = VideoMeta(24.0, camera.width, camera.height, 48, camera.to_dict(), 0, {"text": "x"}, "sim", "go2")
    video = store.put_bytes("m00000001/generating/1/video.mp4", b"\x00\x00\x00\x18ftypmp42 truncated")
    meta_key = store.put_bytes("m00000001/generating/1/video.json", json.dumps(meta.__dict__).encode())
    inputs = {"video": video, "video_meta": meta_key}
    screened = stages.screen(context("screening", inputs=inputs))
    assert not screened.passed and "unreadable video" in screened.reason
    extracted = stages.Extract()(context("extracting", inputs=inputs, fit={"iterations": 5, "contact_iterations": 2}))
    assert not extracted.passed and "unreadable video" in extracted.reason


def test_clips_that_arrive_together_are_detected_and_fitted_in_one_pack_and_each_fails_alone(
    context, store, go2, tmp_path, monkeypatch
):
    """An unreadable clip in a pack is rejected, and a fault in one clip's detection or fit fails its own try, not
    its pack's."""
    from pipeline.generation.backend import film
    from pipeline.generation.video_io import VideoMeta
    from pipeline.motion import Motion

    camera = go2.canonical_camera.scaled(0.25)
    inputs = {}
    for i, frames in ((1, 12), (2, 18)):
        states = np.repeat(go2.default_state()[None], frames, axis=0)
        made = film(go2, Motion(states, 24.0), camera, tmp_path / f"clip{i}")
        inputs[i] = {
            "video": store.put_file(f"m{i:08d}/generating/1/video.mp4", str(made.video)),
            "video_meta": store.put_file(f"m{i:08d}/generating/1/video.json", str(made.meta_path)),
        }
    meta = VideoMeta.filmed(camera, 24.0, 12, seed=0, prompt={"text": "x"}, generator="sim", robot="go2")
    inputs[3] = {
        "video": store.put_bytes("m00000003/generating/1/video.mp4", b"\x00\x00\x00\x18ftypmp42 truncated"),
        "video_meta": store.put_bytes("m00000003/generating/1/video.json", json.dumps(meta.__dict__).encode()),
    }
    fit = {"iterations": 5, "contact_iterations": 2}

    def tries(pack: int, ids) -> list:
        return [context("extracting", i, inputs[i], fit=fit, device="cpu", pack=pack, pack_wait_s=60.0) for i in ids]

    extract = stages.Extract()
    results = _concurrently(extract, tries(3, inputs))
    assert extract.packer.packs == 1  # one pack: the three tries waited for each other
    assert not results[3].passed and "unreadable video" in results[3].reason
    for i in (1, 2):
        assert results[i].passed and results[i].metrics["packed"] == 2, results[i].reason
        assert results[i].outputs["fit"] == f"m{i:08d}/extracting/1/fit.npz"

    # A fault in one clip's fit (injected: the 18-frame clip's) fails that try alone; its pack-mate is fitted alone.
    from pipeline.extraction.fitting import KinematicFitter

    fit_many = KinematicFitter.fit_many

    def faulty(self, clips, camera):
        if any(len(c.keypoints) == 18 for c in clips):
            raise FloatingPointError("injected")
        return fit_many(self, clips, camera)

    monkeypatch.setattr(KinematicFitter, "fit_many", faulty)
    extract = stages.Extract()
    results = _concurrently(extract, tries(2, (1, 2)))
    assert isinstance(results[2], FloatingPointError) and results[1].passed and results[1].metrics["packed"] == 1
    monkeypatch.setattr(KinematicFitter, "fit_many", fit_many)

    # The same for a fault in one clip's detection: the pack's clips are detected together, then each alone.
    from pipeline.extraction.keypoints import KeypointDetector

    track_many = KeypointDetector.track_many

    def faulty_detection(self, clips, firsts, **kwargs):
        if any(len(c) == 18 for c in clips):
            raise MemoryError("injected")
        return track_many(self, clips, firsts, **kwargs)

    monkeypatch.setattr(KeypointDetector, "track_many", faulty_detection)
    extract = stages.Extract()
    results = _concurrently(extract, tries(2, (1, 2)))
    assert isinstance(results[2], MemoryError) and results[1].passed and results[1].metrics["packed"] == 1


def test_the_geometric_gate_reads_the_fit_and_the_batch_limits(context, store, go2):
    states = np.repeat(go2.default_state()[None], 24, axis=0)
    err = np.full(24, 6.0)
    path = store.path("m00000001/extracting/1/fit.npz")
    store.fs.makedirs(path.rsplit("/", 1)[0], exist_ok=True)
    save_fit(FitRecord(states, err, np.ones((24, 3)), np.zeros((24, 3, 2)), np.zeros((24, 4), bool), 24.0), path)
    inputs = {"fit": "m00000001/extracting/1/fit.npz"}
    assert stages.geometric(context("geometric_gate", inputs=inputs)).passed
    strict = stages.geometric(context("geometric_gate", inputs=inputs, gates={"reprojection_mean_max_px": 5.0}))
    assert not strict.passed and "6.0 px ≥ 5 px" in strict.reason
    assert strict.metrics["reprojection_mean_px"] == 6.0


TINY_TRACKING = {"env": {"envs_per_motion": 2}, "train": {"max_iterations": 1, "eval_interval": 1}, "device": "cpu"}


def _concurrently(stage, contexts) -> dict[int, object]:
    """Each context's try run by ``stage`` in its own thread, as Ray runs an actor's concurrent tries: its result,
    or the exception it raised."""
    results: dict[int, object] = {}

    def run(c):
        try:
            results[c.motion_id] = stage(c)
        except Exception as exc:
            results[c.motion_id] = exc

    threads = [threading.Thread(target=run, args=(c,)) for c in contexts]
    for t in threads:
        t.start()
    for t in threads:
        t.join(timeout=300)
    return results


def test_tries_of_batches_with_different_seeds_are_never_packed_together(context, motion_key):
    track = Track()
    contexts = [
        context("tracking", i, {"motion": motion_key(i)}, seed=i, pack=2, pack_wait_s=5.0, **TINY_TRACKING)
        for i in (1, 2)
    ]
    results = _concurrently(track, contexts)
    assert track.packer.packs == 2 and all(r.metrics["packed"] == 1 for r in results.values())


def test_concurrent_tries_are_packed_into_one_simulator(context, motion_key):
    track = Track()
    contexts = [
        context("tracking", i, {"motion": motion_key(i)}, pack=2, pack_wait_s=30.0, **TINY_TRACKING) for i in (1, 2)
    ]
    results = _concurrently(track, contexts)
    assert track.packer.packs == 1 and set(results) == {1, 2}
    for motion_id, result in results.items():
        assert result.passed and result.metrics["packed"] == 2 and result.metrics["accepted"]  # standing: trackable
        assert result.metrics["stop"] == "accepted" and result.metrics["success_share"] >= 0.9
        assert result.outputs["policy_onnx"] == f"m{motion_id:08d}/tracking/1/policy.onnx"


def test_with_the_universal_tracker_a_motion_it_already_tracks_is_accepted_without_training(
    context, motion_key, go2, monkeypatch, tmp_path
):
    from pipeline.motion import Motion
    from pipeline.tracking import config
    from pipeline.tracking.universal import UniversalSettings, UniversalTrainer

    standing = Motion(np.repeat(go2.default_state()[None], 40, axis=0), 50.0, name="stand")
    untrained = UniversalTrainer(go2, [standing], [standing], UniversalSettings(worlds=2, iterations=1))
    monkeypatch.setattr(config, "UNIVERSAL_WEIGHTS", untrained.export(tmp_path / "universal.pt"))
    result = Track()(context("tracking", 1, {"motion": motion_key(1)}, tracker="universal", **TINY_TRACKING))
    assert result.passed and result.metrics["path"] == "zero_shot" and result.metrics["iterations"] == 0
    assert result.outputs["policy_onnx"] == "m00000001/tracking/1/policy.onnx"  # its export, replayed and published


@pytest.mark.parametrize("tracker", ["scratch", "universal"])
def test_an_infeasible_reference_is_rejected_before_any_training(context, store, go2, tracker):
    import io

    import numpy as np

    from pipeline.generation.defects import defect_rng, defective_motion
    from pipeline.motion import Motion
    from pipeline.motion.formats.native import write_native

    standing = Motion(np.repeat(go2.default_state()[None], 150, axis=0), 50.0)
    buffer = io.BytesIO()
    write_native(defective_motion("skating", go2, standing, defect_rng(0)), buffer, go2.description.joints)
    key = store.put_bytes("m00000001/extracting/1/motion.npz", buffer.getvalue())
    track = Track()
    result = track(context("tracking", 1, {"motion": key}, tracker=tracker, **TINY_TRACKING))
    assert not result.passed and "skating" in result.reason and result.metrics["stop"] == "infeasible"
    assert track.packer.packs == 0 and not result.outputs  # no simulator was built, no policy published


def test_stage_resources_are_typed_deployment_settings():
    specs = {s.stage: s for s in product_stages({"tracking": StageResources(num_gpus=1, max_concurrency=8)})}
    assert specs["tracking"].num_gpus == 1 and specs["tracking"].max_concurrency == 8
    assert specs["tracking"].num_cpus == 0.25  # unset: the spec's own
    assert [s.stage for s in product_stages()] == list(specs)
    assert "alignment_gate" not in specs  # a deployment opts in (UNIMO_ALIGNMENT_GATE)
    with_alignment = [s.stage for s in product_stages(alignment_gate=True)]
    assert with_alignment.index("alignment_gate") == with_alignment.index("tracking") - 1
    with pytest.raises(ValueError, match="unknown stages"):
        product_stages({"rendering": StageResources(num_cpus=1)})
    with pytest.raises(ValidationError, match="gpus"):
        TypeAdapter(StageResources).validate_python({"gpus": 1})


def test_a_batch_can_tune_the_screening_checks(context, store, go2, tmp_path):
    from pipeline.generation.backend import film
    from pipeline.motion import Motion

    states = np.repeat(go2.default_state()[None], 12, axis=0)  # a robot that does not move at all
    made = film(go2, Motion(states, 24.0), go2.canonical_camera, tmp_path / "clip")
    inputs = {
        "video": store.put_file("m00000001/generating/1/video.mp4", str(made.video)),
        "video_meta": store.put_file("m00000001/generating/1/video.json", str(made.meta_path)),
    }
    strict = stages.screen(context("screening", inputs=inputs))
    assert not strict.passed and "no motion" in strict.reason
    lenient = stages.screen(context("screening", inputs=inputs, checks={"min_motion_share": 0.0}))
    assert lenient.passed, lenient.reason


def test_a_batch_can_have_the_sim_generator_film_defects_at_its_rates(context, store):
    import json

    generate = stages.Generate()
    rates = {"rates": {"flicker": 1.0}}  # every clip: a video model whose light flickers
    result = generate(context("generating", prompt="nod", resolution_scale=0.25, defects=rates))
    meta = json.loads(store.get_bytes(result.outputs["video_meta"]))
    assert meta["extra"]["defect"] == "flicker"
    clean = generate(context("generating", 2, prompt="nod", resolution_scale=0.25))
    assert "defect" not in json.loads(store.get_bytes(clean.outputs["video_meta"]))["extra"]


def test_the_generation_stage_runs_wan22_when_the_batch_says_so(context, store, tiny_wan22, tmp_path):
    from pipeline.generation.video_io import VideoMeta, read_clip

    wan = {"model": "tiny", "width": 32, "height": 16, "num_frames": 9, "fps": 16.0, "steps": 2,
           "max_sequence_length": 16, "dtype": "float32", "device": "cpu"}  # fmt: skip
    deployment = Deployment(models=ModelFiles(wan22={"tiny": str(tiny_wan22)}))
    generate = stages.Generate()
    prompt = "moonwalk across a neon-lit stage"  # open vocabulary: nothing the sim generator could play
    result = generate(context("generating", deployment=deployment, prompt=prompt, generator="wan22", wan=wan))
    assert result.passed and set(result.outputs) == {"video", "video_meta", "reference"}  # no truth from a video model
    meta = VideoMeta.read(store.get_file(result.outputs["video_meta"], str(tmp_path / "video.json")))
    video = store.get_file(result.outputs["video"], str(tmp_path / "video.mp4"))
    assert meta.generator == "wan22" and read_clip(video, meta).shape == (9, 16, 32, 3)
    assert "moonwalk across a neon-lit stage" in meta.prompt["generation_prompt"]  # the prompt as written
    generate(context("generating", 2, deployment=deployment, generator="wan22", wan=wan))
    assert len(generate.generators) == 1  # one model per actor, loaded once


@pytest.fixture(scope="module")
def bow_clip(go2, tmp_path_factory):
    """A "bow" filmed once for the tests of this module (17 s of rendering)."""
    from pipeline.generation.backend import film
    from pipeline.generation.choreography import Choreographer
    from pipeline.prompts.proposal import parse_prompt

    motion = Choreographer(go2)(parse_prompt("bow"), seed=0).motion
    return film(go2, motion, go2.canonical_camera, tmp_path_factory.mktemp("bow"))


@pytest.fixture
def filmed_bow(store, bow_clip) -> dict[str, str]:
    """The artifact keys of the filmed "bow" clip in this test's store: what the VLM judges read."""
    made = bow_clip
    return {
        "video": store.put_file("m00000001/generating/1/video.mp4", str(made.video)),
        "video_meta": store.put_file("m00000001/generating/1/video.json", str(made.meta_path)),
    }


def test_the_vlm_judge_is_a_server_endpoint_named_by_the_batch_and_its_errors_echo_nothing(context, filmed_bow):
    from tests.chat_server import ChatServer
    from workers.deployment import Endpoint

    scores = {"identity_consistency": 9, "naturalness": 8, "prompt_alignment": 7, "comment": "fine"}
    refusal = '{"error": "LEAKED-BODY 10.0.0.7 internal"}'
    server = ChatServer([(403, refusal, 0)], default=scores)
    try:
        deployment = Deployment(endpoints={"judge": Endpoint(server.url, "vlm", api_key="sk-test")})
        ctx = context("screening", inputs=filmed_bow, deployment=deployment, vlm={"endpoint": "judge"})
        with pytest.raises(Exception) as refused:
            stages.screen(ctx)
        assert "HTTP 403" in str(refused.value) and "LEAKED" not in str(refused.value)
        assert server.url not in str(refused.value)
        judged = stages.screen(ctx)
    finally:
        server.close()
    assert judged.passed and judged.metrics["vlm_prompt_alignment"] == 7
    assert server.requests[-1]["auth"] == "Bearer sk-test"  # the key comes from the deployment, not the batch
    assert "sk-test" not in repr(deployment)


def _put_motion(store, go2, motion) -> str:
    import io

    from pipeline.motion.formats.native import write_native

    buffer = io.BytesIO()
    write_native(motion, buffer, go2.description.joints)
    return store.put_bytes("m00000001/extracting/1/motion.npz", buffer.getvalue())


def test_the_alignment_gate_passes_what_was_asked_and_says_what_it_saw_otherwise(context, store, go2):
    from pipeline.generation.choreography import Choreographer
    from pipeline.prompts.proposal import parse_prompt

    asked_for = "sit down, then wave your left paw three times"
    motion = Choreographer(go2)(parse_prompt(asked_for), seed=4).motion
    inputs = {"motion": _put_motion(store, go2, motion)}
    asked = stages.align(context("alignment_gate", inputs=inputs, prompt=asked_for))
    assert asked.passed and asked.metrics["alignment_score"] == 1.0
    assert asked.metrics["recognised"] == "sit, then wave_paw (left, ×3)"
    assert asked.metrics["recognised_description"].startswith("The robot lowers its hindquarters")
    other_paw = stages.align(
        context("alignment_gate", inputs=inputs, prompt="sit down, then wave your right paw three times")
    )
    assert not other_paw.passed and "asked right, saw left" in other_paw.reason
    unknown = context("alignment_gate", inputs=inputs, recogniser="mine")
    with pytest.raises(LookupError, match=r"UNIMO_MODELS\.recognisers"):
        stages.align(unknown)
    missing = stages.align(context("alignment_gate", inputs={"motion": "m00000001/extracting/1/none.npz"}))
    assert not missing.passed and "missing" in missing.reason


def test_the_alignment_gate_can_ask_a_vlm_instead_and_decides_on_prompt_alignment_only(context, filmed_bow):
    from tests.chat_server import ChatServer
    from workers.deployment import Endpoint

    low_naturalness = {"identity_consistency": 9, "naturalness": 2, "prompt_alignment": 8, "comment": "odd"}
    off_prompt = {"identity_consistency": 9, "naturalness": 9, "prompt_alignment": 3, "comment": "it sits"}
    server = ChatServer([(200, low_naturalness, 0)], default=off_prompt)
    try:
        deployment = Deployment(endpoints={"judge": Endpoint(server.url, "vlm")})
        ctx = context(
            "alignment_gate", inputs=filmed_bow, deployment=deployment, vlm={"endpoint": "judge"}, prompt="bow"
        )
        aligned, not_aligned = stages.align(ctx), stages.align(ctx)
    finally:
        server.close()
    assert aligned.passed and set(aligned.metrics) == {"vlm_prompt_alignment"}  # naturalness is screening's
    assert not not_aligned.passed and "prompt alignment 3" in not_aligned.reason


def test_screening_judges_a_clip_a_batch_brought_as_it_judges_a_generated_one(context, store, go2, tmp_path):
    from pipeline.generation.backend import SimGenerator
    from pipeline.generation.video_io import write_mp4
    from pipeline.prompts.proposal import Proposal
    from services.imports import VideoIn, imported_outputs

    filmed = SimGenerator(go2).generate(Proposal.written("nod twice"), None, go2.canonical_camera, 3, tmp_path)
    store.put_file("imports/nod.mp4", str(filmed.video))
    noise = np.random.default_rng(0).integers(0, 255, (48, 240, 416, 3), dtype=np.uint8)  # no robot in it
    write_mp4(noise, tmp_path / "noise.mp4", fps=24)
    store.put_file("imports/noise.mp4", str(tmp_path / "noise.mp4"))

    def brought(key: str) -> dict[str, str]:
        return imported_outputs(store, Deployment(), VideoIn(key), None, "go2", "nod twice", 1500)

    good = stages.screen(context("screening", inputs=brought("imports/nod.mp4"), prompt="nod twice"))
    assert good.passed, good.reason
    bad = stages.screen(context("screening", inputs=brought("imports/noise.mp4"), prompt="nod twice"))
    assert not bad.passed and bad.reason
