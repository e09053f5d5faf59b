"""The whole pipeline on tiny settings, through the real dispatcher, Ray and every real stage worker:
every motion ends accepted or rejected with a reason, and the dataset holds exactly the accepted ones."""

from __future__ import annotations

import pytest

from pipeline.generation.backend import SimGenerator
from pipeline.robot.model import load_robot
from services import records
from services.acceptance import DatasetAcceptor
from services.batch_settings import BatchSettings
from services.dataset import DatasetStore
from services.dispatcher import Dispatcher
from services.imports import VideoIn, imported_outputs
from services.lifecycle import MotionState
from services.models import Motion, StageRun
from services.presets import with_preset
from services.settings import Settings
from workers.artifacts import ArtifactStore
from workers.stage_specs import product_stages

# The quick preset trains 2 iterations: enough for a mild motion (the untrained policy, PD to the reference's
# joints, already nods within the criteria), not for a sit (bench/README.md, "Criteria calibration").
PROMPTS = [
    ("nod twice", {}),
    ("sit down", {}),
    ("moonwalk elegantly across a stage", {}),  # nothing the sim generator can play: rejected at generation
]


@pytest.mark.slow
def test_prompts_become_a_dataset_of_exactly_the_accepted_motions(db, ray_local, tmp_path):
    from pipeline.prompts.proposal import Proposal

    if db.dialect == "sqlite":
        pytest.skip("one database is enough for every stage: the dispatcher, record and fault tests run on both")

    prompts = [records.PromptIn(text, Proposal.written(text).details()) for text, _ in PROMPTS]
    settings = Settings(home=tmp_path, poll_s=0.1, reconcile_s=5, lease_s=600)
    quick = BatchSettings.model_validate(with_preset("quick", {"seed": 1})).resolved(settings.deployment())
    artifacts = ArtifactStore(str(tmp_path / "artifacts"))
    # A clip filmed elsewhere (here by the sim generator, outside the engine), brought with its prompt by the
    # operator's imports/: it skips generation and meets the same gates.
    robot = load_robot("go2")
    filmed = SimGenerator(robot).generate(Proposal.written("nod twice"), None, robot.canonical_camera, 3, tmp_path)
    artifacts.put_file("imports/nod.mp4", str(filmed.video))
    brought = imported_outputs(artifacts, settings.deployment(), VideoIn("imports/nod.mp4"), None, "go2", "nod twice",
                               settings.max_upload_frames)  # fmt: skip
    prompts.append(records.PromptIn("nod twice", Proposal.written("nod twice").details() | {"imported": brought}))
    with db.session() as s:
        batch, _ = records.create_batch(s, prompts, quick.record())
        batch_id = batch.id
    dataset = DatasetStore(tmp_path / "dataset")
    stages = product_stages(alignment_gate=True)  # every stage there is, the opt-in alignment gate too
    dispatcher = Dispatcher(db, stages, artifacts, settings, acceptor=DatasetAcceptor(artifacts, dataset))
    assert dispatcher.run(batch_id, timeout_s=900)
    dispatcher.stop()

    with db.session() as s:
        motions = s.query(Motion).filter_by(batch_id=batch_id).order_by(Motion.id).all()
        states = [m.state for m in motions]
        assert all(st in (MotionState.ACCEPTED, MotionState.REJECTED) for st in states), states
        for m in motions:
            if m.state == MotionState.REJECTED:
                assert m.reason and m.end_stage, m.id
        for m in motions:
            if m.state == MotionState.REJECTED and m.end_stage == "tracking":
                assert "episodes" in m.reason, m.reason  # names the criterion and how many episodes failed it
        moonwalk = motions[2]
        assert moonwalk.state == MotionState.REJECTED and moonwalk.end_stage == "generating"
        assert "cannot play" in moonwalk.reason
        imported = motions[3]
        import_runs = {r.stage: r for r in imported.runs}
        assert import_runs["generating"].worker == "import" and import_runs["screening"].state == "succeeded"
        assert imported.state == MotionState.ACCEPTED or imported.end_stage != "generating", imported.reason
        accepted = {m.id for m in motions if m.state == MotionState.ACCEPTED}
        assert accepted, "the playable prompts should make it through on these settings"
        runs = s.query(StageRun).filter(StageRun.motion_id.in_(accepted)).all()
        assert {r.stage for r in runs} == {spec.stage for spec in stages}
        assert all(r.metrics for r in runs)  # every decision kept its scores
        semantic = [r for r in runs if r.stage == "semantic_gate"]
        assert semantic and all("similarity" in r.reason for r in semantic)  # ... and says why it passed
    dataset.refresh_index()
    assert {int(p.stem[1:]) for p in (tmp_path / "dataset" / "motions").glob("*.npz")} == accepted
    for row in dataset.rows():  # described by what was recognised; the prompt's own description stays beside it
        assert row["description"] == row["metrics"]["alignment_gate"]["recognised_description"]
        assert row["description"].startswith("The robot") and "prompt_description" in row
