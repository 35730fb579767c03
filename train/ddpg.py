"""DDPG (Lillicrap et al. 2015, "Continuous control with deep reinforcement learning") for N worlds stepping
together on one device, with the optional extras that make it fast on a GPU.

Read top to bottom, like a CleanRL single-file algorithm: hyperparameters and presets, networks, replay buffer,
n-step returns, exploration noise, observation normaliser, the gradient update, the training loop, and loading a
trained policy for evaluation.

Words used throughout:

* an *env step* is one call of ``env.step``: all N worlds advance one control step (``env.control_dt`` s);
* a *transition* is one world's (s, a, R, s') from one env step, so each env step makes N of them.

The env follows the interface of :class:`warpbiped.env.BipedEnv`: ``num_worlds``, ``obs_dim``, ``action_dim``,
``device``, ``control_dt``; ``reset(seed) -> obs`` (or ``(obs, info)``) and
``step(action) -> obs, reward, terminated, truncated, info`` with actions in [-1, 1], same-step autoreset
(``info["final_obs"]`` holds the true last observation of an episode that just ended), the weighted reward terms
and episode statistics in ``info`` (other keys are ignored). The returned tensors may be overwritten in place by
the next step: the trainer copies what it keeps.

Nothing in the step/update loop leaves the env's device: replay buffer, n-step windows, noise, normaliser and the
logged sums are all torch tensors there, and the host waits for the device only every ``log_every`` env steps.
"""

from __future__ import annotations

import copy
import dataclasses
import functools
import json
import math
import os
import time
from collections.abc import Callable
from pathlib import Path
from typing import NamedTuple, get_type_hints

import torch
from torch import Tensor, nn
from torch.utils.tensorboard import SummaryWriter
from tqdm import tqdm

from warpbiped.train.checkpoint import (
    CheckpointError,
    check_compatible,
    list_checkpoints,
    load_checkpoint,
    save_checkpoint,
)


# ---------------------------------------------------------------------------------------------------------------
# Hyperparameters and presets
# ---------------------------------------------------------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class DDPGConfig:
    """DDPG hyperparameters; the defaults are the ``paper`` preset and every option is off.

    "Paper" is Lillicrap et al. 2015, section 7 ("Experiment details", low-dimensional observations), except
    that its batch normalisation is left out (``obs_norm`` is this trainer's answer to badly scaled observations).
    "TD3" is Fujimoto et al. 2018, "Addressing function approximation error in actor-critic methods".
    """

    hidden_sizes: tuple[int, ...] = (400, 300)
    """ReLU hidden units of actor and critic (paper: 400 then 300). The critic's action joins at its second layer."""
    actor_lr: float = 1e-4
    """Adam learning rate of the actor (paper)."""
    critic_lr: float = 1e-3
    """Adam learning rate of the critic (paper)."""
    critic_weight_decay: float = 1e-2
    """L2 weight decay of the critic, as Adam's (coupled) weight decay (paper)."""
    gamma: float = 0.99
    """Discount factor γ per env step (paper)."""
    tau: float = 0.001
    """Target network rate τ in θ' ← τ θ + (1 − τ) θ' (paper)."""
    batch_size: int = 64
    """Transitions per gradient update (paper)."""
    buffer_size: int = 1_000_000
    """Replay buffer capacity in transitions; the oldest are overwritten first (paper)."""
    learning_starts: int = 64
    """Transitions of uniformly random actions before the policy acts and learning starts. The paper describes
    no warm-up, so its preset learns as soon as one minibatch is stored."""
    updates_per_step: int = 1
    """Gradient updates per env step (paper: 1 per step of its single world; with N worlds raise it to keep the
    replay ratio updates_per_step × batch_size / N)."""
    noise: str = "ou"
    """Exploration noise added to μ(s): "ou" (Ornstein–Uhlenbeck, paper) or "gaussian" (TD3)."""
    noise_sigma: float = 0.2
    """Noise scale σ in action units (paper: OU σ = 0.2); every world uses it unless ``noise_spread``."""
    ou_theta: float = 0.15
    """OU mean reversion θ per env step (paper: 0.15)."""
    noise_spread: bool = False
    """Option: give each world its own σ, log-uniform in [noise_sigma_min, noise_sigma_max], fixed for the run
    (the per-environment noise scales of Parallel Q-Learning, Li et al. 2023, and FastTD3, Seo et al. 2025)."""
    noise_sigma_min: float = 0.01
    """Smallest per-world σ with ``noise_spread``."""
    noise_sigma_max: float = 0.4
    """Largest per-world σ with ``noise_spread`` (FastTD3's std_max)."""
    n_step: int = 1
    """Option: n of the n-step returns (1: the paper's one-step target)."""
    td3: bool = False
    """Option: TD3, i.e. twin critics with the clipped double-Q target, target policy smoothing, and actor and
    target updates only every ``td3_policy_delay`` critic updates."""
    td3_policy_noise: float = 0.2
    """TD3 target policy smoothing: σ of the Gaussian added to μ'(s') (TD3 paper: 0.2)."""
    td3_noise_clip: float = 0.5
    """TD3 target policy smoothing: that noise is clipped to ±this (TD3 paper: 0.5)."""
    td3_policy_delay: int = 2
    """TD3: critic updates per actor and target update (TD3 paper: 2)."""
    obs_norm: bool = False
    """Option: normalise observations by their running mean and variance (saved in checkpoints)."""

    def __post_init__(self):
        object.__setattr__(self, "hidden_sizes", tuple(self.hidden_sizes))

        def positive_int(value):
            return isinstance(value, int) and not isinstance(value, bool) and value > 0

        rules = {
            "hidden_sizes": (len(self.hidden_sizes) > 0 and all(map(positive_int, self.hidden_sizes)), "positive ints"),
            "actor_lr": (self.actor_lr > 0, "> 0"),
            "critic_lr": (self.critic_lr > 0, "> 0"),
            "critic_weight_decay": (self.critic_weight_decay >= 0, ">= 0"),
            "gamma": (0 < self.gamma <= 1, "in (0, 1]"),
            "tau": (0 < self.tau <= 1, "in (0, 1]"),
            "batch_size": (positive_int(self.batch_size), "a positive int"),
            "buffer_size": (positive_int(self.buffer_size) and self.buffer_size >= self.batch_size, "an int >= batch"),
            "learning_starts": (isinstance(self.learning_starts, int) and self.learning_starts >= 0, "an int >= 0"),
            "updates_per_step": (positive_int(self.updates_per_step), "a positive int"),
            "noise": (self.noise in ("ou", "gaussian"), '"ou" or "gaussian"'),
            "noise_sigma": (self.noise_sigma >= 0, ">= 0"),
            "ou_theta": (0 <= self.ou_theta <= 1, "in [0, 1]"),
            "noise_sigma_min": (0 < self.noise_sigma_min <= self.noise_sigma_max, "in (0, noise_sigma_max]"),
            "n_step": (positive_int(self.n_step), "a positive int"),
            "td3_policy_noise": (self.td3_policy_noise >= 0, ">= 0"),
            "td3_noise_clip": (self.td3_noise_clip >= 0, ">= 0"),
            "td3_policy_delay": (positive_int(self.td3_policy_delay), "a positive int"),
        }
        for name, (valid, rule) in rules.items():
            if not valid:
                raise ValueError(f"DDPGConfig.{name}={getattr(self, name)!r} is invalid: must be {rule}")


PRESETS: dict[str, Callable[[], DDPGConfig]] = {
    # Lillicrap et al. 2015 as published: every default above.
    "paper": DDPGConfig,
    # Large-batch GPU preset for thousands of worlds: TD3 with its paper's Adam rates 1e-3, τ = 0.005, Gaussian
    # noise and no weight decay; 3-step returns; observation normalisation; per-world noise scales 0.01..0.4;
    # batch 4096 and 8 updates per env step (replay ratio 8 at 4096 worlds); a buffer of 1024 env steps of
    # 4096 worlds; 10 env steps of 4096 worlds of random actions first (FastTD3 also starts after 10 steps).
    "fast": functools.partial(
        DDPGConfig,
        actor_lr=1e-3,
        critic_lr=1e-3,
        critic_weight_decay=0.0,
        tau=0.005,
        batch_size=4096,
        buffer_size=4096 * 1024,
        learning_starts=4096 * 10,
        updates_per_step=8,
        noise="gaussian",
        noise_spread=True,
        n_step=3,
        td3=True,
        obs_norm=True,
    ),
    # Small CPU preset for toy tasks and tests: the paper's DDPG and OU noise with the TD3 paper's re-tuned
    # optimisation ("OurDDPG": Adam 1e-3 for both, τ = 0.005, no weight decay), 64-64 units, batch 256, a 1e5
    # buffer and 1000 random transitions first.
    "cpu": functools.partial(
        DDPGConfig,
        hidden_sizes=(64, 64),
        actor_lr=1e-3,
        critic_lr=1e-3,
        critic_weight_decay=0.0,
        tau=0.005,
        batch_size=256,
        buffer_size=100_000,
        learning_starts=1_000,
    ),
}
"""Named hyperparameter sets: name -> factory returning a fresh :class:`DDPGConfig`."""


# ---------------------------------------------------------------------------------------------------------------
# Networks
# ---------------------------------------------------------------------------------------------------------------
def mlp(sizes: list[int]) -> nn.Sequential:
    """Linear layers of the given widths with ReLU between them (none after the last). PyTorch's default
    initialisation U(±1/√fan_in) is the paper's for every layer but the last."""
    layers = []
    for fan_in, fan_out in zip(sizes[:-1], sizes[1:]):
        layers += [nn.Linear(fan_in, fan_out), nn.ReLU()]
    return nn.Sequential(*layers[:-1])


def init_output_layer(layer: nn.Linear) -> None:
    """The paper's final-layer initialisation U(±3e-3), so that initial actions and values are near zero."""
    nn.init.uniform_(layer.weight, -3e-3, 3e-3)
    nn.init.uniform_(layer.bias, -3e-3, 3e-3)


class Actor(nn.Module):
    """Deterministic policy μ(s): observation -> action in [-1, 1] (tanh output)."""

    def __init__(self, obs_dim: int, action_dim: int, hidden_sizes: tuple[int, ...]):
        super().__init__()
        self.net = mlp([obs_dim, *hidden_sizes, action_dim])
        init_output_layer(self.net[-1])

    def forward(self, obs: Tensor) -> Tensor:
        return torch.tanh(self.net(obs))


class Critic(nn.Module):
    """Action value Q(s, a); the action enters at the second layer (paper)."""

    def __init__(self, obs_dim: int, action_dim: int, hidden_sizes: tuple[int, ...]):
        super().__init__()
        self.obs_layer = nn.Linear(obs_dim, hidden_sizes[0])
        self.head = mlp([hidden_sizes[0] + action_dim, *hidden_sizes[1:], 1])
        init_output_layer(self.head[-1])

    def forward(self, obs: Tensor, action: Tensor) -> Tensor:
        features = torch.relu(self.obs_layer(obs))
        return self.head(torch.cat([features, action], dim=-1)).squeeze(-1)


class Critics(nn.Module):
    """One critic (DDPG) or two (TD3); ``forward`` stacks their values as (critics, batch)."""

    def __init__(self, count: int, obs_dim: int, action_dim: int, hidden_sizes: tuple[int, ...]):
        super().__init__()
        self.members = nn.ModuleList(Critic(obs_dim, action_dim, hidden_sizes) for _ in range(count))

    def forward(self, obs: Tensor, action: Tensor) -> Tensor:
        return torch.stack([critic(obs, action) for critic in self.members])


# ---------------------------------------------------------------------------------------------------------------
# Replay buffer
# ---------------------------------------------------------------------------------------------------------------
class Transition(NamedTuple):
    """A batch of transitions, first dimension the batch."""

    obs: Tensor
    """s (B, obs_dim)."""
    action: Tensor
    """a (B, action_dim), in [-1, 1]."""
    reward: Tensor
    """R = Σ_{k<m} γ^k r_k, the discounted reward of the m <= n steps from s to s' (B,)."""
    discount: Tensor
    """γ^m (1 − terminated): the weight of Q'(s', μ'(s')) in the critic target (B,)."""
    next_obs: Tensor
    """s', m steps after s: the true last observation (``info["final_obs"]``) where the episode ended (B, obs_dim)."""


class ReplayBuffer:
    """Circular buffer of transitions in preallocated tensors on the device; overwrites the oldest when full."""

    def __init__(self, capacity: int, obs_dim: int, action_dim: int, device: torch.device):
        self.capacity, self.device = capacity, device
        self.data = Transition(
            obs=torch.zeros(capacity, obs_dim, device=device),
            action=torch.zeros(capacity, action_dim, device=device),
            reward=torch.zeros(capacity, device=device),
            discount=torch.zeros(capacity, device=device),
            next_obs=torch.zeros(capacity, obs_dim, device=device),
        )
        self.position = 0
        """Row the next transition goes to."""
        self.size = 0
        """Rows holding a transition."""

    def add(self, batch: Transition) -> None:
        count = batch.reward.shape[0]
        rows = (self.position + torch.arange(count, device=self.device)) % self.capacity
        for stored, new in zip(self.data, batch):
            stored[rows] = new
        self.position = (self.position + count) % self.capacity
        self.size = min(self.size + count, self.capacity)

    def sample(self, batch_size: int) -> Transition:
        """Uniformly random rows, with replacement."""
        rows = torch.randint(self.size, (batch_size,), device=self.device)
        return Transition(*(stored[rows] for stored in self.data))

    def state_dict(self) -> dict:
        rows = {name: stored[: self.size].to("cpu", copy=True) for name, stored in zip(Transition._fields, self.data)}
        return {"position": self.position, "size": self.size, "rows": rows}

    def load_state_dict(self, state: dict) -> None:
        for name, stored in zip(Transition._fields, self.data):
            stored[: state["size"]] = state["rows"][name]
        self.position, self.size = state["position"], state["size"]


# ---------------------------------------------------------------------------------------------------------------
# n-step returns
# ---------------------------------------------------------------------------------------------------------------
class NStepReturns:
    """Per-world window of the last n env steps, turned into one n-step transition per world and env step.

    The transition that starts at step t has R = Σ_{k<m} γ^k r_{t+k}, s' = s_{t+m} and discount γ^m, where m = n
    unless the episode ends at step t+m−1 < t+n−1: then s' is that step's ``final_obs`` and the discount is 0 if
    it ended by termination (no bootstrap) and γ^m if by truncation (bootstrap). Transitions are emitted n − 1
    env steps late, once the window is full; with n = 1 they are the plain one-step transitions.
    """

    def __init__(self, n: int, gamma: float, num_worlds: int, obs_dim: int, action_dim: int, device: torch.device):
        self.n, self.gamma = n, gamma
        self.obs = torch.zeros(n, num_worlds, obs_dim, device=device)
        self.action = torch.zeros(n, num_worlds, action_dim, device=device)
        self.reward = torch.zeros(n, num_worlds, device=device)
        self.terminated = torch.zeros(n, num_worlds, dtype=torch.bool, device=device)
        self.done = torch.zeros(n, num_worlds, dtype=torch.bool, device=device)
        self.next_obs = torch.zeros(n, num_worlds, obs_dim, device=device)
        self.steps = 0
        """Env steps pushed so far; step k is stored in slot k % n."""

    def push(self, obs, action, reward, terminated, truncated, next_obs) -> Transition | None:
        """Store one env step (``next_obs``: ``info["final_obs"]``); return the transition of n − 1 steps ago."""
        slot = self.steps % self.n
        self.obs[slot], self.action[slot], self.reward[slot], self.next_obs[slot] = obs, action, reward, next_obs
        self.terminated[slot], self.done[slot] = terminated, terminated | truncated
        self.steps += 1
        if self.steps < self.n:
            return None
        start = self.steps % self.n  # slot of the oldest stored step
        discounted = torch.zeros_like(reward)
        discount = torch.zeros_like(reward)
        last_obs = torch.zeros_like(next_obs)
        running = torch.ones_like(terminated)  # the episode of step `start` has not ended before step k
        for k in range(self.n):
            j = (start + k) % self.n
            discounted = discounted + torch.where(running, self.gamma**k * self.reward[j], 0.0)
            last = running & (self.done[j] | (k == self.n - 1))  # s' of the window is this step's
            discount = torch.where(last & ~self.terminated[j], self.gamma ** (k + 1), discount)
            last_obs = torch.where(last[:, None], self.next_obs[j], last_obs)
            running = running & ~self.done[j]
        return Transition(self.obs[start].clone(), self.action[start].clone(), discounted, discount, last_obs)

    def state_dict(self) -> dict:
        names = ("obs", "action", "reward", "terminated", "done", "next_obs")
        return {"steps": self.steps, **{name: getattr(self, name).to("cpu", copy=True) for name in names}}

    def load_state_dict(self, state: dict) -> None:
        for name, value in state.items():
            if name == "steps":
                self.steps = value
            else:
                getattr(self, name).copy_(value)


# ---------------------------------------------------------------------------------------------------------------
# Exploration noise
# ---------------------------------------------------------------------------------------------------------------
class ExplorationNoise:
    """Action noise, one scale σ_i and (OU) one process per world.

    Gaussian: σ_i ε. Ornstein–Uhlenbeck (paper): x ← x − θ x + σ_i ε per env step (the time unit is one env
    step, as in rllab's OUStrategy, Duan et al. 2016), restarted at x = 0 with every episode. ε ~ N(0, 1).
    """

    def __init__(self, config: DDPGConfig, num_worlds: int, action_dim: int, device: torch.device):
        self.kind, self.theta = config.noise, config.ou_theta
        if config.noise_spread:
            low, high = math.log(config.noise_sigma_min), math.log(config.noise_sigma_max)
            self.sigma = torch.exp(low + (high - low) * torch.rand(num_worlds, 1, device=device))
        else:
            self.sigma = torch.full((num_worlds, 1), config.noise_sigma, device=device)
        self.state = torch.zeros(num_worlds, action_dim, device=device)

    def sample(self) -> Tensor:
        epsilon = torch.randn_like(self.state)
        if self.kind == "gaussian":
            return self.sigma * epsilon
        self.state = self.state - self.theta * self.state + self.sigma * epsilon
        return self.state

    def reset(self, done: Tensor) -> None:
        """Restart the OU process of the worlds whose episode just ended."""
        self.state = torch.where(done[:, None], 0.0, self.state)

    def state_dict(self) -> dict:
        return {"sigma": self.sigma.cpu(), "state": self.state.cpu()}

    def load_state_dict(self, state: dict) -> None:
        self.sigma.copy_(state["sigma"])
        self.state.copy_(state["state"])


# ---------------------------------------------------------------------------------------------------------------
# Observation normaliser
# ---------------------------------------------------------------------------------------------------------------
OBS_CLIP = 5.0
"""Normalised observations are clipped to ±this (the OpenAI baselines DDPG's observation range)."""


class ObsNormalizer:
    """(obs − mean) / √(var + 1e-8), clipped to ±OBS_CLIP, with the running mean and variance of every observation
    the agent has acted on (Chan et al.'s parallel update, float64 on the device). The identity when disabled.
    The replay buffer stores raw observations; they are normalised with the current statistics when sampled.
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
        batch_count, total = batch.shape[0], self.count + batch.shape[0]
        delta = batch.mean(dim=0) - self.mean
        self.mean = self.mean + delta * (batch_count / total)
        squares = self.var * self.count + batch.var(dim=0, correction=0) * batch_count
        self.var = (squares + delta**2 * (self.count * batch_count / total)) / total
        self.count = total

    def __call__(self, obs: Tensor) -> Tensor:
        if not self.enabled:
            return obs
        return ((obs - self.mean) / torch.sqrt(self.var + 1e-8)).clamp(-OBS_CLIP, OBS_CLIP).to(obs.dtype)

    def state_dict(self) -> dict:
        return {"mean": self.mean.cpu(), "var": self.var.cpu(), "count": self.count}

    def load_state_dict(self, state: dict) -> None:
        self.mean.copy_(state["mean"])
        self.var.copy_(state["var"])
        self.count = state["count"]


# ---------------------------------------------------------------------------------------------------------------
# The gradient update
# ---------------------------------------------------------------------------------------------------------------
@torch.no_grad()
def soft_update(target: nn.Module, source: nn.Module, tau: float) -> None:
    """θ' ← τ θ + (1 − τ) θ' for every parameter θ' of ``target`` and θ of ``source`` (θ' + τ (θ − θ'))."""
    torch._foreach_lerp_(list(target.parameters()), list(source.parameters()), tau)


@torch.no_grad()
def td_target(batch: Transition, actor_target, critic_target, config: DDPGConfig) -> Tensor:
    """y = R + γ^m (1 − terminated) Q'(s', a') with a' = μ'(s'); R and γ^m (1 − terminated) come with the batch.

    TD3: a' gets Gaussian noise (σ ``td3_policy_noise``, clipped to ±``td3_noise_clip``, then a' to [-1, 1]) and
    Q' is the smaller of the two target critics. ``critic_target`` returns (critics, batch) values.
    """
    next_action = actor_target(batch.next_obs)
    if config.td3:
        clip = config.td3_noise_clip
        smoothing = (torch.randn_like(next_action) * config.td3_policy_noise).clamp(-clip, clip)
        next_action = (next_action + smoothing).clamp(-1.0, 1.0)
    next_q = critic_target(batch.next_obs, next_action).min(dim=0).values
    return batch.reward + batch.discount * next_q


class DDPG:
    """Actor μ, critic Q (two with TD3), their target copies μ', Q' and Adam optimisers."""

    def __init__(self, obs_dim: int, action_dim: int, config: DDPGConfig, device: torch.device):
        self.config = config
        self.actor = Actor(obs_dim, action_dim, config.hidden_sizes).to(device)
        self.critic = Critics(2 if config.td3 else 1, obs_dim, action_dim, config.hidden_sizes).to(device)
        self.actor_target = copy.deepcopy(self.actor)
        self.critic_target = copy.deepcopy(self.critic)
        fused = torch.device(device).type == "cuda"  # one kernel per optimiser step
        self.actor_optimizer = torch.optim.Adam(self.actor.parameters(), lr=config.actor_lr, fused=fused)
        self.critic_optimizer = torch.optim.Adam(
            self.critic.parameters(), lr=config.critic_lr, weight_decay=config.critic_weight_decay, fused=fused
        )
        self.policy_delay = config.td3_policy_delay if config.td3 else 1
        self.updates = 0
        """Critic updates so far."""

    def update(self, batch: Transition) -> tuple[Tensor, Tensor, Tensor | None]:
        """One critic update, and every ``policy_delay``-th also one actor and one target update.

        ``batch`` holds normalised observations. Returns (critic loss, mean Q, actor loss or None), on the device.
        """
        target = td_target(batch, self.actor_target, self.critic_target, self.config)
        q = self.critic(batch.obs, batch.action)
        critic_loss = ((q - target) ** 2).mean(dim=1).sum()  # sum of each critic's mean squared TD error
        self.critic_optimizer.zero_grad(set_to_none=True)
        critic_loss.backward()
        self.critic_optimizer.step()

        actor_loss = None
        if self.updates % self.policy_delay == 0:
            actor_loss = -self.critic.members[0](batch.obs, self.actor(batch.obs)).mean()
            self.actor_optimizer.zero_grad(set_to_none=True)
            actor_loss.backward()
            self.actor_optimizer.step()
            soft_update(self.actor_target, self.actor, self.config.tau)
            soft_update(self.critic_target, self.critic, self.config.tau)
            actor_loss = actor_loss.detach()
        self.updates += 1
        return critic_loss.detach(), q[0].mean().detach(), actor_loss

    def state_dict(self) -> dict:
        names = ("actor", "critic", "actor_target", "critic_target", "actor_optimizer", "critic_optimizer")
        return {"updates": self.updates, **{name: getattr(self, name).state_dict() for name in names}}

    def load_state_dict(self, state: dict) -> None:
        for name, value in state.items():
            if name == "updates":
                self.updates = value
            else:
                getattr(self, name).load_state_dict(value)


# ---------------------------------------------------------------------------------------------------------------
# Logging
# ---------------------------------------------------------------------------------------------------------------
class MetricsLog:
    """Sums the logged quantities on the device between log points; ``write`` syncs once and writes one row to
    TensorBoard (``out_dir/tensorboard``, step = transitions) and to ``out_dir/metrics.jsonl``.

    Rows: env_step, transitions, wall_s; over the env steps since the last row: episodes (that ended),
    episode_return, episode_length (env steps), episode_distance_m, fall_rate (share of the ended episodes that
    were terminated rather than truncated), reward/<term> (mean per transition), critic_loss, actor_loss, q_mean
    (means over the updates), env_steps_per_s and transitions_per_s. Means over nothing are null (not logged to
    TensorBoard).
    """

    def __init__(self, out_dir: Path, num_worlds: int, env_step: int):
        self.num_worlds = num_worlds
        out_dir.mkdir(parents=True, exist_ok=True)
        self.path = out_dir / "metrics.jsonl"
        if env_step > 0:
            self._drop_rows_after(env_step)
        # A resumed run: TensorBoard hides the previous session's events after the checkpoint's row.
        purge_step = env_step * num_worlds + 1 if env_step else None
        self.writer = SummaryWriter(out_dir / "tensorboard", purge_step=purge_step)
        self.file = open(self.path, "a")
        self.started = time.perf_counter()
        self._start_window(env_step)

    def _drop_rows_after(self, env_step: int) -> None:
        """A resumed run rewrites the rows after its checkpoint: drop them (and any half-written last line)."""
        if not self.path.exists():
            return
        kept = []
        for line in self.path.read_text().splitlines():
            try:
                if json.loads(line)["env_step"] <= env_step:
                    kept.append(line + "\n")
            except (json.JSONDecodeError, KeyError, TypeError):
                continue
        temporary = self.path.with_name(f".{self.path.name}.tmp")
        temporary.write_text("".join(kept))
        os.replace(temporary, self.path)

    def _start_window(self, env_step: int) -> None:
        self.sums: dict[str, Tensor] = {}
        self.window_start, self.window_env_step = time.perf_counter(), env_step
        self.updates = self.actor_updates = 0

    def _add(self, name: str, value: Tensor) -> None:
        self.sums[name] = self.sums[name] + value if name in self.sums else value.double()

    def record_step(self, action, terminated, done, info) -> None:
        self._add("nonfinite_actions", (~torch.isfinite(action)).any(dim=1).sum())
        self._add("episodes", done.sum())
        self._add("falls", terminated.sum())
        for name in ("episode_return", "episode_length", "episode_distance_m"):
            self._add(name, torch.where(done, info[name], 0).sum())
        for term, value in info["reward_terms"].items():
            self._add(f"reward/{term}", value.sum())

    def record_update(self, critic_loss: Tensor, q_mean: Tensor, actor_loss: Tensor | None) -> None:
        self._add("critic_loss", critic_loss)
        self._add("q_mean", q_mean)
        self.updates += 1
        if actor_loss is not None:
            self._add("actor_loss", actor_loss)
            self.actor_updates += 1

    def write(self, env_step: int) -> dict | None:
        """Write the row of the env steps since the last one (None if there were none).

        Raises FloatingPointError if the actor produced a non-finite action or the critic loss is non-finite.
        """
        steps = env_step - self.window_env_step
        if steps == 0:
            return None
        names = list(self.sums)
        sums = dict(zip(names, torch.stack([self.sums[name] for name in names]).tolist()))  # the one host sync
        elapsed = time.perf_counter() - self.window_start
        if sums["nonfinite_actions"] > 0:
            raise FloatingPointError(
                f"the actor produced non-finite (NaN or inf) actions in {sums['nonfinite_actions']:.0f} worlds "
                f"within env steps {self.window_env_step}..{env_step}: check the env's observations and rewards "
                f"for NaN/inf, or lower the learning rates"
            )
        if self.updates and not math.isfinite(sums["critic_loss"]):
            raise FloatingPointError(f"the critic loss became {sums['critic_loss']} within env steps "
                                     f"{self.window_env_step}..{env_step}: check the env's rewards for NaN/inf")

        def mean(name, count):
            return sums[name] / count if count else None

        episodes = sums["episodes"]
        row = {
            "env_step": env_step,
            "transitions": env_step * self.num_worlds,
            "wall_s": time.perf_counter() - self.started,
            "episodes": int(episodes),
            **{name: mean(name, episodes) for name in ("episode_return", "episode_length", "episode_distance_m")},
            "fall_rate": mean("falls", episodes),
            **{name: sums[name] / (steps * self.num_worlds) for name in names if name.startswith("reward/")},
            "critic_loss": mean("critic_loss", self.updates),
            "actor_loss": mean("actor_loss", self.actor_updates),
            "q_mean": mean("q_mean", self.updates),
            "env_steps_per_s": steps / elapsed,
            "transitions_per_s": steps * self.num_worlds / elapsed,
        }
        for name, value in row.items():
            if value is not None and name not in ("env_step", "transitions"):
                self.writer.add_scalar(name, value, global_step=row["transitions"])
        self.file.write(json.dumps(row) + "\n")
        self.file.flush()
        self._start_window(env_step)
        return row

    def close(self) -> None:
        self.writer.close()
        self.file.close()


# ---------------------------------------------------------------------------------------------------------------
# The training loop
# ---------------------------------------------------------------------------------------------------------------
REQUIRED_INFO = ("final_obs", "reward_terms", "episode_return", "episode_length", "episode_distance_m")


def check_step(env, obs, reward, terminated, truncated, info) -> None:
    """Raise ValueError unless ``env.step`` returned the shapes and keys of the env interface (no device sync)."""
    missing = [key for key in REQUIRED_INFO if key not in info]
    if missing:
        raise ValueError(f"env.step returned an info dict without {missing}")
    worlds, obs_dim = env.num_worlds, env.obs_dim
    expected = {
        "obs": (obs, (worlds, obs_dim)),
        "reward": (reward, (worlds,)),
        "terminated": (terminated, (worlds,)),
        "truncated": (truncated, (worlds,)),
        'info["final_obs"]': (info["final_obs"], (worlds, obs_dim)),
    }
    for name, (value, shape) in expected.items():
        if tuple(value.shape) != shape:
            raise ValueError(f"env.step returned {name} of shape {tuple(value.shape)}, expected {shape}")
    if terminated.dtype != torch.bool or truncated.dtype != torch.bool:
        raise ValueError(f"env.step returned terminated {terminated.dtype}, truncated {truncated.dtype}: expected bool")


def rng_state() -> dict:
    """The torch RNG states: CPU, and every CUDA device's if CUDA is in use."""
    return {"cpu": torch.get_rng_state(), "cuda": torch.cuda.get_rng_state_all() if torch.cuda.is_initialized() else []}


def set_rng_state(state: dict) -> None:
    torch.set_rng_state(state["cpu"])
    if state["cuda"] and torch.cuda.is_available():
        torch.cuda.set_rng_state_all(state["cuda"])


def reset(env, seed: int) -> Tensor:
    """A copy of ``env.reset(seed=seed)``'s observations; a Gymnasium-style ``(obs, info)`` result is accepted."""
    result = env.reset(seed=seed)
    return (result[0] if isinstance(result, tuple) else result).clone()


def train(
    env,
    config: DDPGConfig,
    out_dir: str | os.PathLike,
    total_transitions: int,
    resume: bool = False,
    seed: int = 0,
    log_every: int = 100,
    checkpoint_every: int = 5_000,
    progress: bool = True,
    keep_checkpoints: int = 3,
    checkpoint_buffer: bool = False,
    env_config=None,
) -> dict:
    """Train a DDPG agent on ``env`` until ``total_transitions`` transitions (env steps × N worlds) are collected.

    The run takes ceil(total_transitions / N) env steps. The first ``config.learning_starts`` transitions use
    uniformly random actions; after that each env step is followed by ``config.updates_per_step`` updates.
    Every ``log_every`` env steps (and before each checkpoint) one row of metrics goes to TensorBoard and
    ``out_dir/metrics.jsonl`` (see :class:`MetricsLog`) and the progress bar's postfix is refreshed.

    Checkpoints go to ``out_dir/checkpoints`` every ``checkpoint_every`` env steps, at the end, and when the run is
    interrupted (KeyboardInterrupt: the run then returns normally with ``"interrupted": True``); the newest
    ``keep_checkpoints`` are kept. They hold the actor, critic, targets, optimisers, observation normaliser, noise
    state, torch RNG states, counters and the config (as a dict). The replay buffer is not saved by default
    (1e6 transitions are hundreds of MB): a run resumed from such a checkpoint starts with an empty buffer, resets
    the env (episodes restart) and resumes updates once ``batch_size`` transitions are stored again.
    ``checkpoint_buffer=True`` also saves what an exact continuation needs: the buffer, the n-step windows, the
    current observation and, if the env has ``state_dict()``/``load_state_dict()``, the env state. Resumed from
    such a checkpoint, a CPU run then repeats the uninterrupted run bit for bit. Without env state (or from an
    interrupt checkpoint, which may be taken mid-step) the env is reset and the episodes restart instead.

    ``env_config`` (a dataclass such as :class:`warpbiped.env.EnvConfig`, optional) is saved in the checkpoints as
    a dict, so that evaluation can rebuild the env (:func:`load_env_config`); a resumed run without it keeps the
    checkpoint's.

    ``resume=True`` continues from the newest checkpoint in ``out_dir``; it must have been written with the same
    config, observation and action sizes and number of worlds (:class:`~warpbiped.train.checkpoint.CheckpointError`
    naming the file otherwise, as for a corrupt file; nothing is deleted). The saved RNG states replace ``seed``,
    which then only seeds the env reset. ``resume=False`` refuses an ``out_dir`` that already holds checkpoints.

    Returns a JSON-ready summary: out_dir, checkpoint (newest), resumed_from, interrupted, env_steps, transitions,
    updates, episodes, the latest episode_return, episode_distance_m and fall_rate, transitions_per_s (this session)
    and wall_s.
    """
    num_worlds, obs_dim, action_dim, device = env.num_worlds, env.obs_dim, env.action_dim, torch.device(env.device)
    for name, value in [("total_transitions", total_transitions), ("log_every", log_every),
                        ("checkpoint_every", checkpoint_every), ("keep_checkpoints", keep_checkpoints)]:
        if not isinstance(value, int) or value < 1:
            raise ValueError(f"{name}={value!r} is invalid: must be a positive int")
    if config.buffer_size < num_worlds:
        raise ValueError(f"DDPGConfig.buffer_size={config.buffer_size} is less than one env step of {num_worlds} worlds")
    out_dir = Path(out_dir)
    checkpoint_dir = out_dir / "checkpoints"

    # Find and validate the checkpoint first: an unusable one must leave the run's folder untouched.
    identity = dict(config=dataclasses.asdict(config), obs_dim=obs_dim, action_dim=action_dim, num_worlds=num_worlds)
    saved = resumed_from = None
    if resume:
        found = list_checkpoints(checkpoint_dir)
        if not found:
            raise FileNotFoundError(f"resume=True but {checkpoint_dir} holds no checkpoint")
        resumed_from = found[-1]
        saved = load_checkpoint(resumed_from)
        check_compatible(resumed_from, saved, identity)
    elif list_checkpoints(checkpoint_dir):
        raise FileExistsError(f"{checkpoint_dir} already holds checkpoints: pass resume=True or use another out_dir")

    torch.manual_seed(seed)
    agent = DDPG(obs_dim, action_dim, config, device)
    buffer = ReplayBuffer(config.buffer_size, obs_dim, action_dim, device)
    nstep = NStepReturns(config.n_step, config.gamma, num_worlds, obs_dim, action_dim, device)
    noise = ExplorationNoise(config, num_worlds, action_dim, device)
    normalizer = ObsNormalizer(obs_dim, device, config.obs_norm)
    env_step = episodes = 0
    env_config = dataclasses.asdict(env_config) if env_config is not None else (saved or {}).get("env_config")
    if saved is None:
        obs = reset(env, seed)
    else:
        env_step, episodes = saved["env_step"], saved["episodes"]
        agent.load_state_dict(saved["agent"])
        normalizer.load_state_dict(saved["obs_normalizer"])
        noise.load_state_dict(saved["noise"])
        if saved["buffer"] is not None:
            buffer.load_state_dict(saved["buffer"])
        if saved["env"] is not None and hasattr(env, "load_state_dict"):
            env.load_state_dict(saved["env"])
            nstep.load_state_dict(saved["nstep"])
            obs = saved["obs"].to(device)
        else:
            obs = reset(env, seed + env_step)
            noise.reset(torch.ones(num_worlds, dtype=torch.bool, device=device))
        set_rng_state(saved["rng"])
    if tuple(obs.shape) != (num_worlds, obs_dim):
        raise ValueError(f"env.reset returned obs of shape {tuple(obs.shape)}, expected {(num_worlds, obs_dim)}")

    def checkpoint(exact: bool) -> Path:
        with_env = exact and checkpoint_buffer and hasattr(env, "state_dict")
        state = {
            **identity,
            "env_config": env_config,
            "env_step": env_step,
            "episodes": episodes,
            "agent": agent.state_dict(),
            "obs_normalizer": normalizer.state_dict(),
            "noise": noise.state_dict(),
            "rng": rng_state(),
            "buffer": buffer.state_dict() if checkpoint_buffer else None,
            "env": env.state_dict() if with_env else None,
            "nstep": nstep.state_dict() if with_env else None,
            "obs": obs.cpu() if with_env else None,
        }
        return save_checkpoint(checkpoint_dir, env_step, state, keep=keep_checkpoints)

    total_env_steps = math.ceil(total_transitions / num_worlds)
    log = MetricsLog(out_dir, num_worlds, env_step)
    bar = tqdm(total=total_env_steps * num_worlds, initial=env_step * num_worlds, unit="transition",
               unit_scale=True, disable=not progress, dynamic_ncols=True)
    latest, newest, interrupted = {}, resumed_from, False
    session_start, session_env_step = time.perf_counter(), env_step

    def log_row() -> None:
        nonlocal episodes
        row = log.write(env_step)
        if row is None:
            return
        episodes += row["episodes"]
        latest.update({name: value for name, value in row.items() if value is not None})
        shown = {"steps/s": "env_steps_per_s", "return": "episode_return", "dist_m": "episode_distance_m",
                 "falls": "fall_rate"}
        bar.set_postfix({label: f"{latest[name]:.3g}" for label, name in shown.items() if name in latest}, refresh=False)

    try:
        while env_step < total_env_steps:
            normalizer.update(obs)
            with torch.no_grad():
                if env_step * num_worlds < config.learning_starts:
                    action = torch.rand(num_worlds, action_dim, device=device) * 2.0 - 1.0
                else:
                    action = (agent.actor(normalizer(obs)) + noise.sample()).clamp(-1.0, 1.0)
            next_obs, reward, terminated, truncated, info = env.step(action)
            check_step(env, next_obs, reward, terminated, truncated, info)
            done = terminated | truncated
            transition = nstep.push(obs, action, reward, terminated, truncated, info["final_obs"])
            if transition is not None:
                buffer.add(transition)
            noise.reset(done)
            log.record_step(action, terminated, done, info)
            obs = next_obs.clone()  # BipedEnv overwrites the tensors it returned in place at the next step
            env_step += 1
            bar.update(num_worlds)

            if env_step * num_worlds >= config.learning_starts and buffer.size >= config.batch_size:
                for _ in range(config.updates_per_step):
                    batch = buffer.sample(config.batch_size)
                    batch = batch._replace(obs=normalizer(batch.obs), next_obs=normalizer(batch.next_obs))
                    log.record_update(*agent.update(batch))

            checkpoint_due = env_step % checkpoint_every == 0 or env_step == total_env_steps
            if env_step % log_every == 0 or checkpoint_due:
                log_row()
            if checkpoint_due:
                newest = checkpoint(exact=True)
    except KeyboardInterrupt:
        interrupted = True
        log_row()
        newest = checkpoint(exact=False)
    finally:
        bar.close()
        log.close()

    wall_s = time.perf_counter() - session_start
    return {
        "out_dir": str(out_dir),
        "checkpoint": None if newest is None else str(newest),
        "resumed_from": None if resumed_from is None else str(resumed_from),
        "interrupted": interrupted,
        "env_steps": env_step,
        "transitions": env_step * num_worlds,
        "updates": agent.updates,
        "episodes": episodes,
        **{name: latest.get(name) for name in ("episode_return", "episode_distance_m", "fall_rate")},
        "transitions_per_s": (env_step - session_env_step) * num_worlds / wall_s,
        "wall_s": wall_s,
    }


# ---------------------------------------------------------------------------------------------------------------
# Evaluation
# ---------------------------------------------------------------------------------------------------------------
def load_policy(checkpoint_path: str | os.PathLike, device: str | torch.device) -> Callable[[Tensor], Tensor]:
    """The deterministic policy μ(s) of a checkpoint, with its observation normaliser: obs (..., obs_dim) -> action
    (..., action_dim) in [-1, 1], on ``device``, without gradients and without exploration noise."""
    state = load_checkpoint(checkpoint_path)
    try:
        config = DDPGConfig(**state["config"])
    except (TypeError, ValueError) as error:
        raise CheckpointError(f"checkpoint {checkpoint_path} holds an unusable DDPG config: {error}") from error
    obs_dim, device = state["obs_dim"], torch.device(device)
    actor = Actor(obs_dim, state["action_dim"], config.hidden_sizes).to(device)
    actor.load_state_dict(state["agent"]["actor"])
    normalizer = ObsNormalizer(obs_dim, device, config.obs_norm)
    normalizer.load_state_dict(state["obs_normalizer"])

    @torch.no_grad()
    def policy(obs: Tensor) -> Tensor:
        if obs.shape[-1] != obs_dim:
            raise ValueError(f"policy expects observations of shape (..., {obs_dim}), got {tuple(obs.shape)}")
        return actor(normalizer(obs.to(device)))

    return policy


def load_env_config(checkpoint_path: str | os.PathLike):
    """The :class:`warpbiped.env.EnvConfig` a checkpoint's run was trained with (``train(..., env_config=...)``)."""
    from warpbiped.env import EnvConfig  # here, not at the top: training itself does not need the simulator

    values = load_checkpoint(checkpoint_path).get("env_config")
    if values is None:
        raise CheckpointError(f"checkpoint {checkpoint_path} holds no env config (train was called without env_config)")
    try:
        return dataclass_from_dict(EnvConfig, values)
    except (TypeError, ValueError) as error:
        raise CheckpointError(f"checkpoint {checkpoint_path} holds an unusable env config: {error}") from error


def dataclass_from_dict(cls, values: dict):
    """Rebuild a (nested) dataclass from ``dataclasses.asdict``'s output."""
    hints = get_type_hints(cls)
    fields = {}
    for name, value in values.items():
        field_type = hints.get(name)
        nested = dataclasses.is_dataclass(field_type) and isinstance(value, dict)
        fields[name] = dataclass_from_dict(field_type, value) if nested else value
    return cls(**fields)
