"""DDPG (Lillicrap et al. 2015, "Continuous control with deep reinforcement learning") and TD3 (Fujimoto et al.
2018) for N worlds stepping together on one device, with the optional extras that make it fast on a GPU.

Read top to bottom, like a CleanRL single-file algorithm: hyperparameters and presets, networks, replay buffer,
n-step returns, exploration noise, the gradient update (the learner), the collector (env steps into the replay
buffer), the training loop, and the deterministic policy of a checkpoint. What every algorithm shares (the run
folder, metrics, checkpoints, the env runner, the observation normaliser) lives in
:mod:`warpbiped.train.loop`, :mod:`warpbiped.train.metrics` and :mod:`warpbiped.train.networks`.

Nothing in the step/update loop leaves the env's device: replay buffer, n-step windows, noise, normaliser and the
logged sums are all torch tensors there, and the host waits for the device only at log rows.
"""

from __future__ import annotations

import copy
import dataclasses
import functools
import math
import os
import warnings
from collections.abc import Callable
from typing import NamedTuple

import torch
from torch import Tensor, nn

from warpbiped.train import distributed
from warpbiped.train.algorithms import load_env_config, load_policy  # noqa: F401  (callers import them from here)
from warpbiped.train.config import LoopConfig, dataclass_from_dict
from warpbiped.train.loop import EnvRunner, Run
from warpbiped.train.metrics import LearnerStats
from warpbiped.train.networks import NormalizedPolicy, ObsNormalizer, mlp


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
    """Gradient updates per env step: the update-to-data ratio. The replay ratio (samples drawn per transition
    collected) is updates_per_step × batch_size / N for N worlds (paper: 1 × 64 / 1 world = 64)."""
    noise: str = "ou"
    """Exploration noise added to μ(s): "ou" (Ornstein–Uhlenbeck, paper) or "gaussian" (TD3)."""
    noise_sigma: float = 0.2
    """Noise scale σ in action units (paper: OU σ = 0.2); every world uses it unless ``noise_spread``."""
    ou_theta: float = 0.15
    """OU mean reversion θ per env step (paper: 0.15)."""
    noise_spread: bool = False
    """Option: give each world its own σ, log-uniform in [noise_sigma_min, noise_sigma_max], drawn anew for the
    world at the start of each of its episodes (the per-environment noise scales of Parallel Q-Learning, Li et
    al. 2023, and FastTD3, Seo et al. 2025)."""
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
    action_l2: float = 0.0
    """Option: weight λ of an action penalty in the actor's loss, −Q(s, μ(s)) + λ mean(μ(s)²) over the batch and the
    action's components, which pulls μ(s) towards 0, away from the saturated ±1 of the tanh (OpenAI Baselines' HER
    DDPG: λ = 1)."""
    obs_norm: bool = False
    """Option: normalise observations by their running mean and variance (saved in checkpoints)."""
    cuda_graph: bool = False
    """Option (CUDA): capture each kind of update (critic only, critic and actor) as a CUDA graph after one eager
    update, and replay it; ignored on the CPU and not combined with several ranks."""
    compile: bool = False
    """Option: ``torch.compile`` the networks (``nn.Module.compile``, default mode); needs a C++ compiler on the
    CPU and Triton on CUDA."""
    amp_bf16: bool = False
    """Option: run the networks' forward and backward passes under bf16 autocast (losses, targets and the
    optimiser state stay float32)."""

    def __post_init__(self):
        object.__setattr__(self, "hidden_sizes", tuple(self.hidden_sizes))

        def positive_int(value):
            return isinstance(value, int) and not isinstance(value, bool) and value > 0

        buffer_rule = "an int >= batch_size"

        rules = {
            "hidden_sizes": (len(self.hidden_sizes) > 0 and all(map(positive_int, self.hidden_sizes)), "positive ints"),
            "actor_lr": (self.actor_lr > 0, "> 0"),
            "critic_lr": (self.critic_lr > 0, "> 0"),
            "critic_weight_decay": (self.critic_weight_decay >= 0, ">= 0"),
            "gamma": (0 < self.gamma <= 1, "in (0, 1]"),
            "tau": (0 < self.tau <= 1, "in (0, 1]"),
            "batch_size": (positive_int(self.batch_size), "a positive int"),
            "buffer_size": (positive_int(self.buffer_size) and self.buffer_size >= self.batch_size, buffer_rule),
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
            "action_l2": (self.action_l2 >= 0, ">= 0"),
        }
        for name, (valid, rule) in rules.items():
            if not valid:
                raise ValueError(f"DDPGConfig.{name}={getattr(self, name)!r} is invalid: must be {rule}")


PRESETS: dict[str, Callable[[], DDPGConfig]] = {
    # Lillicrap et al. 2015 as published, for one world: every default above (configure() scales it to N worlds).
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


def configure(algorithm: str | None, preset: str, num_worlds: int) -> DDPGConfig:
    """The config of ``preset`` for ``algorithm`` ("ddpg": one critic, "td3": TD3; None: the preset's own) at
    ``num_worlds`` worlds per rank. The ``paper`` preset is the paper's for one world; at N worlds it keeps the
    paper's replay ratio (64 samples per transition: ``updates_per_step`` = ⌈N / 64⌉ updates of ⌈64 N /
    ⌈N / 64⌉⌉ samples) and a buffer of 1e6 transitions or 1024 env steps, whichever is larger."""
    if preset not in PRESETS:
        raise ValueError(f"preset={preset!r} is not a DDPG/TD3 preset; choose one of {sorted(PRESETS)}")
    config = PRESETS[preset]()
    if algorithm is not None:
        config = dataclasses.replace(config, td3=algorithm == "td3")
    if preset == "paper" and num_worlds > 1:
        updates = math.ceil(num_worlds / 64)
        batch = math.ceil(config.batch_size * num_worlds / updates)
        config = dataclasses.replace(
            config, updates_per_step=updates, batch_size=batch, buffer_size=max(config.buffer_size, 1024 * num_worlds)
        )
    return config


def algorithm_name(config: DDPGConfig) -> str:
    """The name checkpoints and config.json give this config's algorithm."""
    return "td3" if config.td3 else "ddpg"


# ---------------------------------------------------------------------------------------------------------------
# Networks
# ---------------------------------------------------------------------------------------------------------------
def init_output_layer(layer: nn.Linear) -> None:
    """The paper's final-layer initialisation U(±3e-3), so that initial actions and values are near zero (PyTorch's
    default U(±1/√fan_in) is the paper's for every other layer)."""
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
    """Circular buffer of transitions in preallocated tensors on the device; overwrites the oldest when full.

    ``sample`` reads the fill level from a device tensor, so that a captured CUDA graph samples from every row
    stored so far, not only from those stored at capture time.
    """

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
        self.filled = torch.zeros((), dtype=torch.float64, device=device)
        """``size`` on the device."""

    def add(self, batch: Transition) -> None:
        count = batch.reward.shape[0]
        rows = (self.position + torch.arange(count, device=self.device)) % self.capacity
        for stored, new in zip(self.data, batch):
            stored[rows] = new
        self.position = (self.position + count) % self.capacity
        self.size = min(self.size + count, self.capacity)
        self.filled.fill_(self.size)

    def sample(self, batch_size: int) -> Transition:
        """Uniformly random rows, with replacement."""
        rows = (torch.rand(batch_size, dtype=torch.float64, device=self.device) * self.filled).long()
        return Transition(*(stored[rows] for stored in self.data))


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


# ---------------------------------------------------------------------------------------------------------------
# Exploration noise
# ---------------------------------------------------------------------------------------------------------------
class ExplorationNoise:
    """Action noise, one scale σ_i and (OU) one process per world.

    Gaussian: σ_i ε. Ornstein–Uhlenbeck (paper): x ← x − θ x + σ_i ε per env step (the time unit is one env
    step, as in rllab's OUStrategy, Duan et al. 2016), restarted at x = 0 with every episode. ε ~ N(0, 1).
    With ``noise_spread`` σ_i is log-uniform in [noise_sigma_min, noise_sigma_max], drawn again for a world
    whenever its episode ends.
    """

    def __init__(self, config: DDPGConfig, num_worlds: int, action_dim: int, device: torch.device):
        self.kind, self.theta, self.spread = config.noise, config.ou_theta, config.noise_spread
        self.log_range = math.log(config.noise_sigma_min), math.log(config.noise_sigma_max)
        self.sigma = torch.full((num_worlds, 1), config.noise_sigma, device=device)
        if self.spread:
            self.sigma = self._draw_sigma()
        self.state = torch.zeros(num_worlds, action_dim, device=device)

    def _draw_sigma(self) -> Tensor:
        low, high = self.log_range
        return torch.exp(low + (high - low) * torch.rand_like(self.sigma))

    def sample(self) -> Tensor:
        epsilon = torch.randn_like(self.state)
        if self.kind == "gaussian":
            return self.sigma * epsilon
        self.state = self.state - self.theta * self.state + self.sigma * epsilon
        return self.state

    def reset(self, done: Tensor) -> None:
        """Restart the OU process of the worlds whose episode just ended (and, spread, draw their σ anew)."""
        self.state = torch.where(done[:, None], 0.0, self.state)
        if self.spread:
            self.sigma = torch.where(done[:, None], self._draw_sigma(), self.sigma)


# ---------------------------------------------------------------------------------------------------------------
# The gradient update (the learner)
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
    return batch.reward + batch.discount * next_q.float()


class DDPG:
    """Actor μ, critic Q (two with TD3), their target copies μ', Q', Adam optimisers, and the update step.

    On CUDA the optimisers are fused (one kernel per step); with ``cuda_graph`` they are also capturable and
    each kind of update (critic only; critic, actor and targets) is captured once as a CUDA graph: the replay
    buffer's tensors, the normaliser's statistics, the parameters and the optimiser states are the graph's
    static inputs, updated in place, and the batch is sampled inside the graph.
    """

    def __init__(self, obs_dim: int, action_dim: int, config: DDPGConfig, device: torch.device):
        self.config, self.device = config, torch.device(device)
        cuda = self.device.type == "cuda"
        self.use_graphs = config.cuda_graph and cuda
        self.actor = Actor(obs_dim, action_dim, config.hidden_sizes).to(self.device)
        self.critic = Critics(2 if config.td3 else 1, obs_dim, action_dim, config.hidden_sizes).to(self.device)
        distributed.broadcast_modules(self.actor, self.critic)  # every rank starts from rank 0's networks
        self.actor_target = copy.deepcopy(self.actor)
        self.critic_target = copy.deepcopy(self.critic)
        adam = dict(fused=cuda, capturable=self.use_graphs)
        self.actor_optimizer = torch.optim.Adam(self.actor.parameters(), lr=config.actor_lr, **adam)
        self.critic_optimizer = torch.optim.Adam(
            self.critic.parameters(), lr=config.critic_lr, weight_decay=config.critic_weight_decay, **adam
        )
        if config.compile:
            for network in (self.actor, self.critic, self.actor_target, self.critic_target):
                network.compile()
        self.autocast = functools.partial(
            torch.autocast, self.device.type, dtype=torch.bfloat16, enabled=config.amp_bf16, cache_enabled=False
        )
        self.policy_delay = config.td3_policy_delay if config.td3 else 1
        self.stats = LearnerStats(("critic_loss", "q_mean", "actor_loss"), self.device)
        self.graphs: dict[bool, torch.cuda.CUDAGraph] = {}
        self.updates = 0
        """Critic updates so far."""

    def update(self, buffer: ReplayBuffer, normalizer: ObsNormalizer) -> None:
        """One critic update on a batch sampled from ``buffer`` (observations normalised), and every
        ``policy_delay``-th also one actor and one target update; the losses go to ``stats``."""
        with_actor = self.updates % self.policy_delay == 0
        if not self.use_graphs:
            self._update(buffer, normalizer, with_actor)
        elif with_actor in self.graphs:
            self.graphs[with_actor].replay()
        else:
            self._capture(buffer, normalizer, with_actor)
        self.updates += 1

    def _update(self, buffer: ReplayBuffer, normalizer: ObsNormalizer, with_actor: bool) -> None:
        batch = buffer.sample(self.config.batch_size)
        batch = batch._replace(obs=normalizer(batch.obs), next_obs=normalizer(batch.next_obs))
        with self.autocast():
            target = td_target(batch, self.actor_target, self.critic_target, self.config)
            q = self.critic(batch.obs, batch.action).float()
        critic_loss = ((q - target) ** 2).mean(dim=1).sum()  # sum of each critic's mean squared TD error
        self.critic_optimizer.zero_grad(set_to_none=True)
        critic_loss.backward()
        distributed.average_gradients(self.critic.parameters())
        self.critic_optimizer.step()
        values = {"critic_loss": critic_loss.detach(), "q_mean": q[0].mean().detach()}

        if with_actor:
            with self.autocast():
                action = self.actor(batch.obs)
                actor_loss = -self.critic.members[0](batch.obs, action).float().mean()
                if self.config.action_l2 > 0:  # the penalty's reduction only where it has a weight
                    actor_loss = actor_loss + self.config.action_l2 * action.float().square().mean()
            self.actor_optimizer.zero_grad(set_to_none=True)
            actor_loss.backward(inputs=list(self.actor.parameters()))
            distributed.average_gradients(self.actor.parameters())
            self.actor_optimizer.step()
            soft_update(self.actor_target, self.actor, self.config.tau)
            soft_update(self.critic_target, self.critic, self.config.tau)
            values["actor_loss"] = actor_loss.detach()
        self.stats.record(values)

    def _capture(self, buffer: ReplayBuffer, normalizer: ObsNormalizer, with_actor: bool) -> None:
        """Run this update eagerly on a side stream (it creates the optimiser states and workspaces), then
        record the same update as a CUDA graph (recording runs nothing). If recording fails, warn and update
        eagerly from then on."""
        side = torch.cuda.Stream(self.device)
        side.wait_stream(torch.cuda.current_stream(self.device))
        with torch.cuda.stream(side):
            self._update(buffer, normalizer, with_actor)
        torch.cuda.current_stream(self.device).wait_stream(side)
        graph = torch.cuda.CUDAGraph()
        try:
            with torch.cuda.graph(graph):
                self._update(buffer, normalizer, with_actor)
        except RuntimeError as error:
            warnings.warn(f"capturing the DDPG update as a CUDA graph failed ({error}); updating eagerly", stacklevel=3)
            self.use_graphs = False
            return
        self.graphs[with_actor] = graph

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
# The collector
# ---------------------------------------------------------------------------------------------------------------
class ReplayCollector:
    """Acts in the env (uniformly random actions, or μ(s) plus exploration noise) and writes the n-step
    transitions of every env step to the replay buffer."""

    def __init__(self, runner: EnvRunner, config: DDPGConfig, buffer: ReplayBuffer, normalizer: ObsNormalizer):
        env = runner.env
        self.runner, self.buffer, self.normalizer = runner, buffer, normalizer
        self.noise = ExplorationNoise(config, env.num_worlds, env.action_dim, buffer.device)
        self.nstep = NStepReturns(
            config.n_step, config.gamma, env.num_worlds, env.obs_dim, env.action_dim, buffer.device
        )

    @torch.no_grad()
    def step(self, actor: Callable[[Tensor], Tensor] | None) -> None:
        """One env step; ``actor`` None: uniformly random actions in [-1, 1]."""
        obs = self.runner.obs
        self.normalizer.update(obs)
        if actor is None:
            action = torch.rand(obs.shape[0], self.runner.env.action_dim, device=obs.device) * 2.0 - 1.0
        else:
            action = (actor(self.normalizer(obs)) + self.noise.sample()).clamp(-1.0, 1.0)
        step = self.runner.step(action)
        transition = self.nstep.push(
            step.obs, step.action, step.reward, step.terminated, step.truncated, step.final_obs
        )
        if transition is not None:
            self.buffer.add(transition)
        self.noise.reset(step.done)


# ---------------------------------------------------------------------------------------------------------------
# The training loop
# ---------------------------------------------------------------------------------------------------------------
def train(
    env,
    config: DDPGConfig,
    out_dir: str | os.PathLike,
    loop: LoopConfig = LoopConfig(),
    *,
    resume: bool = False,
    init_from: str | os.PathLike | None = None,
    env_config=None,
    evaluator=None,
    eval_every_s: float = 60.0,
    progress: bool = True,
) -> dict:
    """Train a DDPG (or, ``config.td3``, TD3) agent on ``env`` until ``loop.total_transitions`` transitions.

    The first ``config.learning_starts`` transitions use uniformly random actions; after that each env step is
    followed by ``config.updates_per_step`` updates (once ``batch_size`` transitions are stored). The run folder,
    metrics, checkpoints, resume, the start from another run's checkpoint (``init_from``), evaluation and several
    ranks are :class:`~warpbiped.train.loop.Run`'s (see there); ``env_config`` (e.g. a
    :class:`warpbiped.env.EnvConfig`) goes into the checkpoints and config.json. Returns the run's summary
    (:meth:`Run.summary`).
    """
    if config.buffer_size < env.num_worlds:
        raise ValueError(
            f"DDPGConfig.buffer_size={config.buffer_size} is less than one env step of {env.num_worlds} worlds"
        )
    if config.cuda_graph and distributed.world_size() > 1:
        raise ValueError(
            "DDPGConfig.cuda_graph=True is not supported with several ranks (torch.distributed): the "
            "gradient all-reduce is not captured"
        )
    run = Run(
        out_dir,
        algorithm_name(config),
        config,
        loop,
        env,
        resume=resume,
        init_from=init_from,
        env_config=env_config,
        evaluator=evaluator,
        eval_every_s=eval_every_s,
        progress=progress,
    )
    device = torch.device(env.device)

    torch.manual_seed(loop.seed)
    agent = DDPG(env.obs_dim, env.action_dim, config, device)
    normalizer = ObsNormalizer(env.obs_dim, device, config.obs_norm)
    run.attach(agent, normalizer, actor=lambda: agent.actor, learner=agent.stats)
    buffer = ReplayBuffer(config.buffer_size, env.obs_dim, env.action_dim, device)
    collector = ReplayCollector(EnvRunner(env, run.log, run.seed), config, buffer, normalizer)

    with run:
        while run.running():
            collector.step(None if run.transitions < config.learning_starts else agent.actor)
            run.count_step()
            if run.transitions >= config.learning_starts and buffer.size >= config.batch_size:
                for _ in range(config.updates_per_step):
                    agent.update(buffer, normalizer)
            run.end_step()
    return run.summary(updates=agent.updates)


# ---------------------------------------------------------------------------------------------------------------
# The policy of a checkpoint
# ---------------------------------------------------------------------------------------------------------------
def checkpoint_policy(state: dict, device: torch.device) -> NormalizedPolicy:
    """The deterministic policy μ(s) of a checkpoint's dict, with its observation normaliser."""
    config = dataclass_from_dict(DDPGConfig, state["config"])
    actor = Actor(state["obs_dim"], state["action_dim"], config.hidden_sizes)
    actor.load_state_dict(state["agent"]["actor"])
    normalizer = ObsNormalizer(state["obs_dim"], torch.device("cpu"), config.obs_norm)
    normalizer.load_state_dict(state["obs_normalizer"])
    return NormalizedPolicy(actor, normalizer).to(device)
