"""A mixture of experts for the tracking policy, after GMT's motion mixture of experts: several expert MLPs and a
gate that weighs them from the observation, so that different kinds of motion can use different experts. rsl-rl-lib
builds ``MixtureModel`` in place of its ``MLPModel`` where ``PPOConfig.experts`` > 1; the critic stays an MLP."""

from __future__ import annotations

import torch
from rsl_rl.models import MLPModel
from rsl_rl.modules import MLP
from torch import nn

GATE_DIMS = (128,)  # the gate's hidden layer: small beside the experts


class MixtureOfExperts(nn.Module):
    """``experts`` MLPs of ``hidden_dims`` each; the output is their mean weighted by a softmax gate. Plain tensor
    operations only, so the ONNX export is the same graph."""

    def __init__(self, input_dim: int, output_dim: int, hidden_dims, activation: str, experts: int):
        super().__init__()
        self.experts = nn.ModuleList(MLP(input_dim, output_dim, hidden_dims, activation) for _ in range(experts))
        self.gate = MLP(input_dim, experts, GATE_DIMS, activation)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        weights = torch.softmax(self.gate(x), dim=-1)  # (..., experts)
        outputs = torch.stack([expert(x) for expert in self.experts], dim=-1)  # (..., output, experts)
        return (outputs * weights.unsqueeze(-2)).sum(-1)


class MixtureModel(MLPModel):
    """rsl-rl-lib's MLP model (observation normaliser, distribution, exports) with a mixture of experts inside."""

    def __init__(self, obs, obs_groups, obs_set, output_dim, hidden_dims=(256, 256, 256), activation="elu",
                 obs_normalization=False, distribution_cfg=None, experts: int = 4):  # fmt: skip
        super().__init__(obs, obs_groups, obs_set, output_dim, hidden_dims, activation, obs_normalization,
                         distribution_cfg)  # fmt: skip
        self.mlp = MixtureOfExperts(self._get_latent_dim(), self.mlp[-1].out_features, hidden_dims, activation, experts)
        if self.distribution is not None:
            self.distribution.init_mlp_weights(self.mlp)


def output_layers(network: nn.Module) -> list[nn.Linear]:
    """The linear layers that give a policy network's output: the last of an MLP, or the last of every expert."""
    if isinstance(network, MixtureOfExperts):
        return [expert[-1] for expert in network.experts]
    return [network[-1]]
