"""PPO on warp's CPU device: a short run improves tracking; policies export to ONNX faithfully."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from pipeline.generation.choreography import Choreographer
from pipeline.prompts.proposal import parse_prompt
from pipeline.tracking.config import EnvConfig, TrainConfig
from pipeline.tracking.evaluate import evaluate
from pipeline.tracking.trainer import TrackingTrainer


@pytest.fixture(scope="module")
def sit(go2):
    return Choreographer(go2)(parse_prompt("sit"), seed=0).motion


@pytest.mark.slow
def test_a_short_ppo_run_improves_the_tracking_reward(go2, sit):
    """With the paper's terminations the Go2 never falls, so on a CPU budget the reward barely tells good
    from bad tracking (bench/README.md). Strict terminations (4 cm of anchor or foot height, 0.05 of
    gravity) make survival the signal, and 15 iterations of 32 envs already track better."""
    strict = EnvConfig(envs_per_motion=32, anchor_height_limit=0.04, gravity_limit=0.05, end_effector_height_limit=0.04)
    trainer = TrackingTrainer(go2, [sit], strict, TrainConfig(max_iterations=15, eval_interval=1000))
    (before,) = evaluate(trainer.eval_env, trainer.policies())
    (result,) = trainer.train()
    after = result.evaluation
    assert result.iterations == 15 and len(result.mean_reward) == 15
    assert after.mean_reward > before.mean_reward + 0.002, (before, after)
    assert after.mbpe_mm < before.mbpe_mm, (before, after)


def test_two_motions_train_two_policies_and_export_them(go2, sit, standing, tmp_path):
    trainer = TrackingTrainer(
        go2,
        [standing, sit],
        EnvConfig(envs_per_motion=8),
        TrainConfig(max_iterations=2, eval_interval=1),
        log_dir=tmp_path,
    )
    results = trainer.train()
    assert [r.name for r in results] == [standing.name, sit.name]
    first, second = (dict(r.alg.actor.named_parameters()) for r in trainer.runners)
    assert all(not torch.equal(first[k], second[k]) for k in first)  # one policy per motion
    for r in results:
        assert r.iterations == 2 and r.evaluation.steps > 0 and r.checkpoint.exists()
        assert np.isfinite([r.evaluation.mpjpe_deg, r.evaluation.mbpe_mm]).all()
    run = results[1].checkpoint.parent
    assert any(run.glob("events.out.tfevents.*"))  # TensorBoard logs
    layout = json.loads((run / "policy.json").read_text())
    assert layout["observation"]["size"] == 75 and layout["action"]["action_scale"] == 0.25

    import onnxruntime

    obs = trainer.env.get_observations()[trainer.env.slices[1]]
    with torch.inference_mode():
        expected = trainer.runners[1].alg.get_policy()(obs).numpy()
    session = onnxruntime.InferenceSession(str(run / "policy.onnx"))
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
