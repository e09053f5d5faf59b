"""A mixture of experts in the actor (``PPOConfig.experts``): trained by the gate's loop and the universal recipe
like the MLP, starting where the MLP starts (following the reference), exported to the same ONNX contract, and
universal weights of one architecture refuse the other."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import onnxruntime
import pytest
import torch

from pipeline.tracking.config import EnvConfig, PPOConfig, TrainConfig
from pipeline.tracking.experts import MixtureOfExperts
from pipeline.tracking.trainer import TrackingTrainer
from pipeline.tracking.universal import UniversalSettings, UniversalTrainer
from pipeline.tracking.universal_weights import UniversalWeights

MIXTURE = PPOConfig(hidden_dims=(32, 32), experts=3)


def test_the_mixture_weighs_its_experts_by_a_gate():
    moe = MixtureOfExperts(5, 2, (8,), "elu", experts=3)
    x = torch.randn(7, 5)
    weights = torch.softmax(moe.gate(x), dim=-1)
    each = torch.stack([e(x) for e in moe.experts], dim=-1)
    torch.testing.assert_close(moe(x), (each * weights[:, None, :]).sum(-1))
    assert torch.allclose(weights.sum(-1), torch.ones(7))
    with pytest.raises(ValueError, match="experts must be ≥ 1"):
        PPOConfig(experts=0)


def test_a_mixture_policy_starts_near_zero_trains_and_exports_what_it_computes(go2, standing, tmp_path):
    trainer = TrackingTrainer(
        go2, [standing], EnvConfig(envs_per_motion=2), TrainConfig(max_iterations=1, ppo=MIXTURE), log_dir=tmp_path
    )
    runner = trainer.runners[0]
    actor = runner.alg.actor
    assert isinstance(actor.mlp, MixtureOfExperts) and len(actor.mlp.experts) == 3
    assert not isinstance(runner.alg.critic.mlp, MixtureOfExperts)  # the critic stays an MLP
    obs = trainer.env.get_observations()
    with torch.no_grad():
        assert actor(obs).abs().max() < 0.05  # every expert's output layer starts near zero: action ≈ 0
    (result,) = trainer.train()
    assert result.iterations == 1
    session = onnxruntime.InferenceSession(str(result.checkpoint.parent / "policy.onnx"))
    x = np.random.default_rng(0).normal(size=(1, session.get_inputs()[0].shape[1])).astype(np.float32)
    with torch.no_grad():
        expected = actor.as_onnx(verbose=False)(torch.from_numpy(x)).numpy()
    np.testing.assert_allclose(session.run(None, {session.get_inputs()[0].name: x})[0], expected, atol=1e-5)


def test_universal_weights_of_one_architecture_refuse_the_other(go2, standing, tmp_path):
    tiny = UniversalSettings(worlds=4, iterations=1, ppo=MIXTURE)
    mixture = UniversalWeights.load(UniversalTrainer(go2, [standing], [standing], tiny).export(tmp_path / "u.pt"))
    assert mixture.recipe["ppo"]["experts"] == 3
    env = EnvConfig(envs_per_motion=2)
    (fine,) = TrackingTrainer(go2, [standing], env, TrainConfig(max_iterations=1, ppo=MIXTURE), init=mixture).train()
    assert fine.path in ("zero_shot", "fine_tune")
    one_mlp = TrainConfig(max_iterations=1, ppo=replace(MIXTURE, experts=1))
    with pytest.raises(ValueError, match="with 3 expert"):
        TrackingTrainer(go2, [standing], env, one_mlp, init=mixture)
