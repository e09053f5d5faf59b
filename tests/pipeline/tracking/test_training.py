"""PPO on warp's CPU device: a short run improves tracking; policies export to ONNX faithfully."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from pipeline.generation.choreography import Choreographer
from pipeline.motion.motion import Motion
from pipeline.prompts.proposal import parse_prompt
from pipeline.robot.description import TerminationLimits
from pipeline.tracking.config import EnvConfig, TrainConfig
from pipeline.tracking.evaluate import evaluate
from pipeline.tracking.trainer import TrackingTrainer


@pytest.fixture(scope="module")
def sit(go2):
    return Choreographer(go2)(parse_prompt("sit"), seed=0).motion


@pytest.mark.slow
def test_a_short_ppo_run_improves_the_tracking_reward(go2, sit):
    """The learning loop learns: BeyondMimic's actions about the default pose (action 0 stands still) and
    strict terminations (4 cm of anchor or foot height, 0.05 of gravity) make survival the signal, and 15
    iterations of 32 envs already survive longer and collect more reward per episode (what PPO maximises)."""
    strict = EnvConfig(
        envs_per_motion=32, action_offset="default",
        terminations=TerminationLimits(anchor_height_m=0.04, gravity=0.05, end_effector_height_m=0.04),
    )  # fmt: skip
    trainer = TrackingTrainer(go2, [sit], strict, TrainConfig(max_iterations=15, eval_interval=1000))
    (before,) = evaluate(trainer.eval_env, trainer.policies())
    (result,) = trainer.train()
    after = result.evaluation
    assert result.iterations == 15 and len(result.mean_reward) == 15
    assert after.mean("steps") > before.mean("steps") + 2, (before.summary(), after.summary())  # survives longer
    episode_return = lambda ev: ev.mean_reward * ev.mean("steps")  # noqa: E731
    assert episode_return(after) > episode_return(before), (before.summary(), after.summary())


def test_two_motions_train_two_policies_and_export_them(go2, sit, standing, tmp_path):
    going_down = Motion(sit.states[:100], sit.fps, name="going down")  # 2 s: each evaluation plays it to the end
    trainer = TrackingTrainer(
        go2,
        [standing, going_down],
        EnvConfig(envs_per_motion=8),
        TrainConfig(max_iterations=2, eval_interval=2),  # evaluated before and after
        log_dir=tmp_path,
    )
    results = trainer.train()
    assert [r.name for r in results] == [standing.name, going_down.name]
    first, second = (dict(r.alg.actor.named_parameters()) for r in trainer.runners)
    assert all(not torch.equal(first[k], second[k]) for k in first)  # one policy per motion
    for r in results:
        assert r.evaluation.episodes and r.checkpoint.exists() and r.curve
        assert np.isfinite([r.evaluation.mpjpe_deg, r.evaluation.mbpe_mm]).all()
    run = results[1].checkpoint.parent
    assert any(run.glob("events.out.tfevents.*"))  # TensorBoard logs
    layout = json.loads((run / "policy.json").read_text())
    # 75 for the current frame, and (12 joints + 9 anchor) for each of the 3 frames ahead
    assert layout["observation"]["size"] == 75 + 3 * 21 and layout["observation"]["future_frames"] == [5, 10, 25]
    assert layout["action"]["action_scale"] == 0.25
    assert layout["action"]["offset"] == "reference" and len(layout["action"]["trim"]) == 12

    import shutil

    import onnxruntime

    alone = tmp_path / "published"  # as the artifact store keeps it: the one file, nothing beside it
    alone.mkdir()
    shutil.copy(run / "policy.onnx", alone / "policy.onnx")
    assert not list(run.glob("*.onnx.data"))
    obs = trainer.env.get_observations()[trainer.env.slices[1]]
    with torch.inference_mode():
        expected = trainer.runners[1].alg.get_policy()(obs).numpy()
    session = onnxruntime.InferenceSession(str(alone / "policy.onnx"))
    name = session.get_inputs()[0].name
    for row, want in zip(obs["policy"].numpy(), expected, strict=True):  # the robot runs one observation at a time
        (got,) = session.run(None, {name: row[None]})
        np.testing.assert_allclose(got[0], want, atol=1e-5)


def test_evaluation_refuses_a_training_env(go2, standing):
    trainer = TrackingTrainer(go2, [standing], EnvConfig(envs_per_motion=2), TrainConfig(max_iterations=1))
    with pytest.raises(ValueError, match="evaluation"):
        evaluate(trainer.env, trainer.policies())


def test_training_stops_on_nan_from_the_env_as_rsl_rl_does(go2, standing):
    trainer = TrackingTrainer(go2, [standing], EnvConfig(envs_per_motion=2), TrainConfig(max_iterations=3))
    step = trainer.env.step

    def poisoned(actions):
        obs, rewards, dones, extras = step(actions)
        return obs, rewards * float("nan"), dones, extras

    trainer.env.step = poisoned
    with pytest.raises(ValueError, match="NaN"):
        trainer.train()
