"""The env step as one CUDA graph: off the GPU the step simply runs; on a GPU the replayed graph
steps exactly like the op-by-op env (those cases run only where CUDA is, e.g. `pytest -m gpu`)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
import torch

from pipeline.motion import Motion
from pipeline.tracking.capture import CapturedStep
from pipeline.tracking.config import EnvConfig, TrainConfig
from pipeline.tracking.env import TrackingEnv
from pipeline.tracking.trainer import TrackingTrainer

cuda = pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA device")


def test_off_the_gpu_the_step_runs_on_every_call():
    calls = []
    step = CapturedStep(lambda: calls.append(1) or torch.ones(1), torch.device("cpu"))
    for _ in range(6):
        assert step().item() == 1.0
    assert len(calls) == 6 and not step.captured


def _falling(standing: Motion) -> Motion:
    high = standing.states.copy()
    high[15:, 2] += 1.0  # the robot cannot follow: every env terminates and resets mid-run
    return Motion(high, 50.0, name="high")


@pytest.mark.gpu
@cuda
@pytest.mark.parametrize("compiled", [False, True], ids=["graph", "graph+compile"])
def test_the_captured_step_matches_the_op_by_op_step(go2, standing, compiled):
    motions = [standing, _falling(standing)]
    config = EnvConfig(envs_per_motion=64).evaluation(64)
    captured = TrackingEnv(go2, motions, replace(config, cuda_graph=True, compile=compiled), "cuda")
    eager = TrackingEnv(go2, motions, replace(config, cuda_graph=False), "cuda")
    g = torch.Generator(device="cuda").manual_seed(0)
    resets = 0
    for _ in range(40):
        actions = torch.randn(64, 12, device="cuda", generator=g) * 0.3
        obs_c, reward_c, dones_c, _ = captured.step(actions)
        obs_e, reward_e, dones_e, _ = eager.step(actions)
        assert torch.allclose(obs_c["critic"], obs_e["critic"], atol=1e-4)
        assert torch.allclose(reward_c, reward_e, atol=1e-5) and torch.equal(dones_c, dones_e)
        resets += int(dones_c.sum())
    assert captured.captured and not eager.captured and resets > 0


@pytest.mark.gpu
@cuda
def test_a_captured_training_env_randomises_and_returns_fresh_tensors(go2, standing):
    env = TrackingEnv(go2, [_falling(standing)], EnvConfig(envs_per_motion=32, cuda_graph=True), "cuda", seed=2)
    previous = None
    for _ in range(30):
        obs, _, _, _ = env.step(torch.zeros(32, 12, device="cuda"))
        if previous is not None:
            assert obs["policy"].data_ptr() != previous.data_ptr()  # runners keep the last one
            assert not torch.equal(obs["policy"], previous)
        previous = obs["policy"]
    assert env.captured
    starts = env.frame.cpu().numpy()
    assert len(np.unique(starts)) > 3  # resets drew start frames anywhere, inside the graph


@pytest.mark.gpu
@cuda
def test_training_captures_its_rollout_and_evaluation_steps(go2, standing):
    # The trainer steps under torch.inference_mode: the graph is captured there, and replayed after evaluations.
    config = EnvConfig(envs_per_motion=64, cuda_graph=True)
    trainer = TrackingTrainer(go2, [standing, _falling(standing)], config,
                              TrainConfig(max_iterations=4, eval_interval=2, eval_envs=8), device="cuda")  # fmt: skip
    results = trainer.train()
    assert trainer.env.captured and trainer.eval_env.captured
    assert all(r.iterations == 4 and np.isfinite(r.mean_reward).all() for r in results)
    assert all(r.evaluation.steps > 0 for r in results)  # evaluated through the replayed graph
