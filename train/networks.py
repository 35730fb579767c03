"""Pieces every algorithm's networks share: MLPs, the running observation normaliser, and the deployable policy
(normaliser and actor in one module, what :func:`warpbiped.train.algorithms.load_policy` returns and
``warpbiped export`` writes)."""

from __future__ import annotations

import torch
from torch import Tensor, nn

from warpbiped.train import distributed

ACTIVATIONS = {"relu": nn.ReLU, "elu": nn.ELU, "tanh": nn.Tanh}


def mlp(sizes: list[int], activation: str = "relu") -> nn.Sequential:
    """Linear layers of the given widths with ``activation`` between them (none after the last). PyTorch's
    default initialisation U(±1/√fan_in)."""
    layers = []
    for fan_in, fan_out in zip(sizes[:-1], sizes[1:]):
        layers += [nn.Linear(fan_in, fan_out), ACTIVATIONS[activation]()]
    return nn.Sequential(*layers[:-1])


OBS_CLIP = 5.0
"""Normalised observations are clipped to ±this (the OpenAI baselines DDPG's observation range)."""

NORMALIZER_EPS = 1e-8
"""ε in (obs − mean) / √(var + ε)."""


class ObsNormalizer:
    """(obs − mean) / √(var + ε), clipped to ±OBS_CLIP, with the running mean and variance of every observation
    the agent has acted on (Chan et al.'s parallel update, float64 on the device, over every rank's batch so
    that all ranks hold the same statistics). The identity when disabled. Updated in place, so that a captured
    CUDA graph reading ``mean`` and ``var`` sees the current statistics.
    """

    def __init__(self, obs_dim: int, device: torch.device, enabled: bool):
        self.enabled = enabled
        self.mean = torch.zeros(obs_dim, dtype=torch.float64, device=device)
        self.var = torch.ones(obs_dim, dtype=torch.float64, device=device)
        self.count = 0

    def update(self, obs: Tensor) -> None:
        if not self.enabled:
            return
        batch = obs.double()
        batch_count = batch.shape[0] * distributed.world_size()
        batch_mean = distributed.all_reduce_sum(batch.sum(dim=0)) / batch_count
        batch_var = distributed.all_reduce_sum(((batch - batch_mean) ** 2).sum(dim=0)) / batch_count
        total = self.count + batch_count
        delta = batch_mean - self.mean
        squares = self.var * self.count + batch_var * batch_count + delta**2 * (self.count * batch_count / total)
        self.mean.add_(delta * (batch_count / total))
        self.var.copy_(squares / total)
        self.count = total

    def __call__(self, obs: Tensor) -> Tensor:
        if not self.enabled:
            return obs
        return ((obs - self.mean) / torch.sqrt(self.var + NORMALIZER_EPS)).clamp(-OBS_CLIP, OBS_CLIP).to(obs.dtype)

    def state_dict(self) -> dict:
        return {"mean": self.mean.cpu(), "var": self.var.cpu(), "count": self.count}

    def load_state_dict(self, state: dict) -> None:
        self.mean.copy_(state["mean"])
        self.var.copy_(state["var"])
        self.count = state["count"]


class NormalizedPolicy(nn.Module):
    """The deterministic policy of a checkpoint as one module: action = actor((obs − mean) / √(var + ε) clipped
    to ±OBS_CLIP) clamped to [-1, 1]; obs (batch, obs_dim) float32 -> action (batch, action_dim).

    ``actor`` maps normalised observations to actions (DDPG: μ(s), tanh-bounded; PPO: the Gaussian's mean).
    The statistics are float32 buffers, so that ``torch.jit.trace`` and ``torch.onnx.export`` fold them into
    the exported graph; without normalisation the observations go to the actor as they are.
    """

    def __init__(self, actor: nn.Module, normalizer: ObsNormalizer):
        super().__init__()
        self.actor = actor
        self.normalize = normalizer.enabled
        self.register_buffer("mean", normalizer.mean.float().clone())
        self.register_buffer("std", torch.sqrt(normalizer.var + NORMALIZER_EPS).float())

    def raw_action(self, obs: Tensor) -> Tensor:
        """The actor's output before the clamp to [-1, 1] (PPO's Gaussian mean may leave it; the env clamps it)."""
        if self.normalize:
            obs = ((obs - self.mean) / self.std).clamp(-OBS_CLIP, OBS_CLIP)
        return self.actor(obs)

    def forward(self, obs: Tensor) -> Tensor:
        return self.raw_action(obs).clamp(-1.0, 1.0)


class CheckedPolicy(nn.Module):
    """A policy that checks the observation width and runs without gradients on its own device."""

    def __init__(self, policy: NormalizedPolicy, obs_dim: int):
        super().__init__()
        self.policy, self.obs_dim = policy, obs_dim
        self.device = policy.mean.device

    @torch.no_grad()
    def forward(self, obs: Tensor) -> Tensor:
        if obs.shape[-1] != self.obs_dim:
            raise ValueError(f"policy expects observations of shape (..., {self.obs_dim}), got {tuple(obs.shape)}")
        return self.policy(obs.to(self.device))
