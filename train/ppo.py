"""PPO (Schulman et al. 2017, "Proximal policy optimization algorithms") for N worlds stepping together, with the
conventions of rsl_rl (Rudin et al. 2022, "Learning to walk in minutes using massively parallel deep RL").

Read top to bottom, like a CleanRL single-file algorithm: hyperparameters and presets, the actor-critic, the
rollout and its advantages (GAE), the update (the learner), the collector (env steps into the rollout), the
training loop, and the deterministic policy of a checkpoint. The run folder, metrics, checkpoints and the
observation normaliser are shared with DDPG (:mod:`warpbiped.train.loop`, :mod:`warpbiped.train.networks`).

Each iteration every world takes ``num_steps_per_env`` env steps with actions a ~ N(μ(s), σ²) (σ a learned,
state-independent vector; the env gets a clipped to [-1, 1]); then ``num_learning_epochs`` passes over the
rollout in ``num_mini_batches`` mini-batches minimise the clipped surrogate, the clipped value loss and minus
the entropy bonus, with the gradient norm clipped and the learning rate adapted to the KL divergence.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import os
from collections.abc import Callable

import torch
from torch import Tensor, nn

from warpbiped.train import distributed
from warpbiped.train.config import LoopConfig, dataclass_from_dict
from warpbiped.train.loop import EnvRunner, Run
from warpbiped.train.metrics import LearnerStats
from warpbiped.train.networks import ACTIVATIONS, NormalizedPolicy, ObsNormalizer, mlp


# ---------------------------------------------------------------------------------------------------------------
# Hyperparameters and presets
# ---------------------------------------------------------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class PPOConfig:
    """PPO hyperparameters; the defaults are rsl_rl's (its ``PPO`` and ``ActorCritic`` classes and the legged_gym
    configs that use them)."""

    actor_hidden_sizes: tuple[int, ...] = (256, 256, 256)
    """Hidden units of the actor's MLP (the mean μ(s))."""
    critic_hidden_sizes: tuple[int, ...] = (256, 256, 256)
    """Hidden units of the critic's MLP (the value V(s)); actor and critic share nothing."""
    activation: str = "elu"
    """Activation between the hidden layers: elu, relu or tanh."""
    init_noise_std: float = 1.0
    """Initial σ of every action dimension (the learned log σ starts at its log)."""
    num_steps_per_env: int = 24
    """Env steps per world in each rollout."""
    num_learning_epochs: int = 5
    """Passes over each rollout."""
    num_mini_batches: int = 4
    """Mini-batches per pass (each of num_steps_per_env × N / num_mini_batches transitions)."""
    clip_param: float = 0.2
    """ε of the clipped surrogate (ratio clipped to [1 − ε, 1 + ε]) and of the clipped value loss."""
    gamma: float = 0.99
    """Discount factor γ per env step."""
    lam: float = 0.95
    """λ of the generalised advantage estimate."""
    value_loss_coef: float = 1.0
    """Weight of the value loss."""
    entropy_coef: float = 0.01
    """Weight of the entropy bonus."""
    bound_loss_coef: float = 0.0
    """Weight of the bound loss, the mini-batch mean of sum_k relu(|μ_k(s)| − 1)² (:func:`bound_loss`): it holds the
    Gaussian's mean inside the actions' range [-1, 1], beyond which the env's clamp makes most sampled actions the
    same, so that the returns tell little of the learned σ, which the entropy bonus pays to grow (rl_games' bounds
    loss); 0: off."""
    learning_rate: float = 1e-3
    """Adam's initial learning rate (all parameters, one optimiser)."""
    schedule: str = "adaptive"
    """``adaptive``: the learning rate follows the KL divergence (see ``desired_kl``); ``fixed``: it stays."""
    desired_kl: float = 0.01
    """Adaptive schedule: per mini-batch, lr ÷ 1.5 if KL > 2 desired_kl, lr × 1.5 if KL < desired_kl / 2."""
    lr_min: float = 1e-5
    """Adaptive schedule: smallest learning rate."""
    lr_max: float = 1e-2
    """Adaptive schedule: largest learning rate."""
    max_grad_norm: float = 1.0
    """Gradients are clipped to this global norm before each step."""
    use_clipped_value_loss: bool = True
    """Value loss max((V − R)², (V_clip − R)²) with V_clip = V_old + clip(V − V_old, ±ε); else (V − R)²."""
    obs_norm: bool = True
    """Normalise observations by their running mean and variance (saved in checkpoints)."""

    def __post_init__(self):
        for name in ("actor_hidden_sizes", "critic_hidden_sizes"):
            object.__setattr__(self, name, tuple(getattr(self, name)))

        def positive_int(value):
            return isinstance(value, int) and not isinstance(value, bool) and value > 0

        rules = {
            "actor_hidden_sizes": (
                len(self.actor_hidden_sizes) > 0 and all(map(positive_int, self.actor_hidden_sizes)),
                "positive ints",
            ),
            "critic_hidden_sizes": (
                len(self.critic_hidden_sizes) > 0 and all(map(positive_int, self.critic_hidden_sizes)),
                "positive ints",
            ),
            "activation": (self.activation in ACTIVATIONS, f"one of {sorted(ACTIVATIONS)}"),
            "init_noise_std": (self.init_noise_std > 0, "> 0"),
            "num_steps_per_env": (positive_int(self.num_steps_per_env), "a positive int"),
            "num_learning_epochs": (positive_int(self.num_learning_epochs), "a positive int"),
            "num_mini_batches": (positive_int(self.num_mini_batches), "a positive int"),
            "clip_param": (self.clip_param > 0, "> 0"),
            "gamma": (0 < self.gamma <= 1, "in (0, 1]"),
            "lam": (0 <= self.lam <= 1, "in [0, 1]"),
            "value_loss_coef": (self.value_loss_coef >= 0, ">= 0"),
            "entropy_coef": (self.entropy_coef >= 0, ">= 0"),
            "bound_loss_coef": (self.bound_loss_coef >= 0, ">= 0"),
            "learning_rate": (self.lr_min <= self.learning_rate <= self.lr_max, "in [lr_min, lr_max]"),
            "schedule": (self.schedule in ("adaptive", "fixed"), '"adaptive" or "fixed"'),
            "desired_kl": (self.desired_kl > 0, "> 0"),
            "lr_min": (0 < self.lr_min <= self.lr_max, "in (0, lr_max]"),
            "max_grad_norm": (self.max_grad_norm > 0, "> 0"),
        }
        for name, (valid, rule) in rules.items():
            if not valid:
                raise ValueError(f"PPOConfig.{name}={getattr(self, name)!r} is invalid: must be {rule}")


PRESETS: dict[str, Callable[[], PPOConfig]] = {
    # rsl_rl's defaults, for thousands of worlds on a GPU.
    "fast": PPOConfig,
    # Small networks and short rollouts for CPUs, toy tasks and tests.
    "cpu": functools.partial(
        PPOConfig, actor_hidden_sizes=(64, 64), critic_hidden_sizes=(64, 64), num_steps_per_env=16, num_mini_batches=2
    ),
}
"""Named hyperparameter sets: name -> factory returning a fresh :class:`PPOConfig`."""


def configure(algorithm: str | None, preset: str, num_worlds: int) -> PPOConfig:
    """The config of ``preset`` (``num_worlds`` is not needed: rollouts scale with the worlds by themselves)."""
    if preset not in PRESETS:
        raise ValueError(f"preset={preset!r} is not a PPO preset; choose one of {sorted(PRESETS)}")
    return PRESETS[preset]()


def algorithm_name(config: PPOConfig) -> str:
    return "ppo"


# ---------------------------------------------------------------------------------------------------------------
# The actor-critic
# ---------------------------------------------------------------------------------------------------------------
class GaussianActor(nn.Module):
    """π(a | s) = N(μ(s), diag σ²) with an MLP μ and a learned, state-independent log σ; ``forward`` is μ(s)."""

    def __init__(self, obs_dim: int, action_dim: int, config: PPOConfig):
        super().__init__()
        self.mean = mlp([obs_dim, *config.actor_hidden_sizes, action_dim], config.activation)
        self.log_std = nn.Parameter(torch.full((action_dim,), math.log(config.init_noise_std)))

    def forward(self, obs: Tensor) -> Tensor:
        return self.mean(obs)

    def distribution(self, obs: Tensor) -> torch.distributions.Normal:
        mean = self.mean(obs)
        # without argument validation, which would wait for the device at every call
        return torch.distributions.Normal(mean, self.log_std.exp().expand_as(mean), validate_args=False)


class ActorCritic(nn.Module):
    """The Gaussian actor and the value MLP V(s)."""

    def __init__(self, obs_dim: int, action_dim: int, config: PPOConfig):
        super().__init__()
        self.actor = GaussianActor(obs_dim, action_dim, config)
        self.critic = mlp([obs_dim, *config.critic_hidden_sizes, 1], config.activation)

    def value(self, obs: Tensor) -> Tensor:
        return self.critic(obs).squeeze(-1)


# ---------------------------------------------------------------------------------------------------------------
# The rollout and its advantages
# ---------------------------------------------------------------------------------------------------------------
class Rollout:
    """One rollout of ``steps`` env steps of every world, in preallocated (step, world, ...) tensors."""

    def __init__(self, steps: int, num_worlds: int, obs_dim: int, action_dim: int, device: torch.device):
        self.obs = torch.zeros(steps, num_worlds, obs_dim, device=device)  # normalised, as the policy saw them
        self.action = torch.zeros(steps, num_worlds, action_dim, device=device)  # sampled, before clipping
        self.log_prob = torch.zeros(steps, num_worlds, device=device)
        self.mean = torch.zeros(steps, num_worlds, action_dim, device=device)
        self.std = torch.zeros(steps, num_worlds, action_dim, device=device)
        self.value = torch.zeros(steps, num_worlds, device=device)
        self.reward = torch.zeros(steps, num_worlds, device=device)  # with the truncation bootstrap
        self.done = torch.zeros(steps, num_worlds, device=device)  # 1.0 where the episode ended at this step
        self.advantage = torch.zeros(steps, num_worlds, device=device)
        self.returns = torch.zeros(steps, num_worlds, device=device)


def bootstrap_truncated(reward: Tensor, truncated: Tensor, final_value: Tensor, gamma: float) -> Tensor:
    """r + γ V(s_final) where the episode was truncated (time limit), r elsewhere: the value of the cut-off
    future goes into the last reward, so that GAE can treat every ended episode alike."""
    return reward + gamma * final_value * truncated


def gae(reward: Tensor, value: Tensor, done: Tensor, last_value: Tensor, gamma: float, lam: float):
    """Generalised advantage estimates and returns of a rollout; arguments (step, world), ``last_value`` (world,)
    the value of the observation after the last step.

    δ_t = r_t + γ (1 − d_t) V_{t+1} − V_t, A_t = δ_t + γ λ (1 − d_t) A_{t+1}, R_t = A_t + V_t, with V_T the last
    value and A_T = 0. Returns (advantage, returns).
    """
    advantage = torch.zeros_like(reward)
    next_advantage = torch.zeros_like(last_value)
    next_value = last_value
    for t in reversed(range(reward.shape[0])):
        not_done = 1.0 - done[t]
        delta = reward[t] + gamma * not_done * next_value - value[t]
        next_advantage = delta + gamma * lam * not_done * next_advantage
        advantage[t] = next_advantage
        next_value = value[t]
    return advantage, advantage + value


# ---------------------------------------------------------------------------------------------------------------
# The update (the learner)
# ---------------------------------------------------------------------------------------------------------------
def bound_loss(mean: Tensor) -> Tensor:
    """Mean over the batch of sum_k relu(|μ_k| − 1)²: 0 while the Gaussian's mean ``(batch, action)`` is inside the
    actions' range [-1, 1]."""
    return torch.relu(mean.abs() - 1.0).square().sum(dim=-1).mean()


def gaussian_kl(mean_old: Tensor, std_old: Tensor, mean: Tensor, std: Tensor) -> Tensor:
    """KL(N_old ‖ N) summed over the action dimensions: Σ log(σ / σ_old) + (σ_old² + (μ_old − μ)²) / (2 σ²) − ½."""
    return (torch.log(std / std_old) + (std_old**2 + (mean_old - mean) ** 2) / (2.0 * std**2) - 0.5).sum(dim=-1)


def adapt_learning_rate(lr: float, kl: float, config: PPOConfig) -> float:
    """rsl_rl's adaptive schedule: ÷ 1.5 if kl > 2 desired_kl, × 1.5 if 0 < kl < desired_kl / 2, within
    [lr_min, lr_max]."""
    if kl > 2.0 * config.desired_kl:
        return max(config.lr_min, lr / 1.5)
    if 0.0 < kl < config.desired_kl / 2.0:
        return min(config.lr_max, lr * 1.5)
    return lr


class PPO:
    """The actor-critic, its Adam optimiser and learning rate, and the update over a rollout."""

    def __init__(self, obs_dim: int, action_dim: int, config: PPOConfig, device: torch.device):
        self.config, self.device = config, torch.device(device)
        self.model = ActorCritic(obs_dim, action_dim, config).to(self.device)
        distributed.broadcast_modules(self.model)  # every rank starts from rank 0's networks
        self.learning_rate = config.learning_rate
        self.optimizer = torch.optim.Adam(
            self.model.parameters(), lr=self.learning_rate, fused=self.device.type == "cuda"
        )
        self.stats = LearnerStats(
            ("surrogate_loss", "value_loss", "entropy", "bound_loss", "kl", "learning_rate", "action_std"), self.device
        )
        self.updates = 0
        """Mini-batch updates so far."""

    def update(self, rollout: Rollout) -> None:
        """``num_learning_epochs`` passes over the rollout in ``num_mini_batches`` shuffled mini-batches."""
        c = self.config
        flat = {
            name: getattr(rollout, name).flatten(0, 1)
            for name in ("obs", "action", "log_prob", "mean", "std", "value", "advantage", "returns")
        }
        advantage = flat["advantage"]
        flat["advantage"] = (advantage - advantage.mean()) / (advantage.std() + 1e-8)
        size = advantage.shape[0]
        batch = size // c.num_mini_batches
        for _ in range(c.num_learning_epochs):
            order = torch.randperm(size, device=self.device)
            for start in range(0, batch * c.num_mini_batches, batch):
                rows = order[start : start + batch]
                self._step({name: value[rows] for name, value in flat.items()})

    def _step(self, b: dict[str, Tensor]) -> None:
        c = self.config
        distribution = self.model.actor.distribution(b["obs"])
        if c.schedule == "adaptive":
            with torch.no_grad():
                kl = gaussian_kl(b["mean"], b["std"], distribution.mean, distribution.stddev).mean()
                kl = distributed.all_reduce_sum(kl.clone()) / distributed.world_size()
                self.learning_rate = adapt_learning_rate(self.learning_rate, kl.item(), c)
            for group in self.optimizer.param_groups:
                group["lr"] = self.learning_rate
        else:
            kl = gaussian_kl(b["mean"], b["std"], distribution.mean, distribution.stddev).mean().detach()
        log_prob = distribution.log_prob(b["action"]).sum(dim=-1)
        entropy = distribution.entropy().sum(dim=-1).mean()
        ratio = torch.exp(log_prob - b["log_prob"])
        surrogate = torch.max(
            -b["advantage"] * ratio, -b["advantage"] * ratio.clamp(1.0 - c.clip_param, 1.0 + c.clip_param)
        ).mean()
        value = self.model.value(b["obs"])
        if c.use_clipped_value_loss:
            clipped = b["value"] + (value - b["value"]).clamp(-c.clip_param, c.clip_param)
            value_loss = torch.max((value - b["returns"]) ** 2, (clipped - b["returns"]) ** 2).mean()
        else:
            value_loss = ((value - b["returns"]) ** 2).mean()
        bound = bound_loss(distribution.mean)
        loss = surrogate + c.value_loss_coef * value_loss - c.entropy_coef * entropy + c.bound_loss_coef * bound

        self.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        distributed.average_gradients(self.model.parameters())
        nn.utils.clip_grad_norm_(self.model.parameters(), c.max_grad_norm)
        self.optimizer.step()
        self.updates += 1
        self.stats.record(
            {
                "surrogate_loss": surrogate.detach(),
                "value_loss": value_loss.detach(),
                "entropy": entropy.detach(),
                "bound_loss": bound.detach(),
                "kl": kl,
                "learning_rate": torch.full((), self.learning_rate, device=self.device),  # a fill, no host copy
                "action_std": self.model.actor.log_std.detach().exp().mean(),
            }
        )

    def state_dict(self) -> dict:
        return {
            "updates": self.updates,
            "learning_rate": self.learning_rate,
            "model": self.model.state_dict(),
            "optimizer": self.optimizer.state_dict(),
        }

    def load_state_dict(self, state: dict) -> None:
        self.updates, self.learning_rate = state["updates"], state["learning_rate"]
        self.model.load_state_dict(state["model"])
        self.optimizer.load_state_dict(state["optimizer"])


# ---------------------------------------------------------------------------------------------------------------
# The collector
# ---------------------------------------------------------------------------------------------------------------
class RolloutCollector:
    """Acts with a ~ π(· | s) in the env (clipped to [-1, 1] there) and writes each env step into the rollout."""

    def __init__(self, runner: EnvRunner, config: PPOConfig, normalizer: ObsNormalizer, device: torch.device):
        env = runner.env
        self.runner, self.config, self.normalizer = runner, config, normalizer
        self.rollout = Rollout(config.num_steps_per_env, env.num_worlds, env.obs_dim, env.action_dim, device)

    @torch.no_grad()
    def step(self, t: int, model: ActorCritic) -> None:
        """Env step ``t`` of the rollout."""
        r = self.rollout
        self.normalizer.update(self.runner.obs)
        obs = self.normalizer(self.runner.obs)
        distribution = model.actor.distribution(obs)
        action = distribution.sample()
        r.obs[t], r.action[t], r.mean[t], r.std[t] = obs, action, distribution.mean, distribution.stddev
        r.log_prob[t] = distribution.log_prob(action).sum(dim=-1)
        r.value[t] = model.value(obs)
        step = self.runner.step(action.clamp(-1.0, 1.0))
        final_value = model.value(self.normalizer(step.final_obs))
        r.reward[t] = bootstrap_truncated(step.reward, step.truncated.float(), final_value, self.config.gamma)
        r.done[t] = step.done.float()

    @torch.no_grad()
    def finish(self, model: ActorCritic) -> None:
        """The rollout's advantages and returns, bootstrapped from the value of the current observation."""
        r = self.rollout
        last_value = model.value(self.normalizer(self.runner.obs))
        advantage, returns = gae(r.reward, r.value, r.done, last_value, self.config.gamma, self.config.lam)
        r.advantage.copy_(advantage)
        r.returns.copy_(returns)


# ---------------------------------------------------------------------------------------------------------------
# The training loop
# ---------------------------------------------------------------------------------------------------------------
def train(
    env,
    config: PPOConfig,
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
    """Train PPO on ``env`` until ``loop.total_transitions`` transitions; see :func:`warpbiped.train.ddpg.train`
    for the arguments and :class:`~warpbiped.train.loop.Run` for the run folder. A run that reaches its end in
    the middle of a rollout stops there, without updating on the partial rollout."""
    if config.num_steps_per_env * env.num_worlds < config.num_mini_batches:
        raise ValueError(
            f"PPOConfig.num_mini_batches={config.num_mini_batches} exceeds the rollout's "
            f"{config.num_steps_per_env * env.num_worlds} transitions"
        )
    run = Run(
        out_dir,
        "ppo",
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
    agent = PPO(env.obs_dim, env.action_dim, config, device)
    normalizer = ObsNormalizer(env.obs_dim, device, config.obs_norm)
    run.attach(agent, normalizer, actor=lambda: agent.model.actor, learner=agent.stats)
    collector = RolloutCollector(EnvRunner(env, run.log, run.seed), config, normalizer, device)

    with run:
        while run.running():
            for t in range(config.num_steps_per_env):
                collector.step(t, agent.model)
                run.count_step()
                if t == config.num_steps_per_env - 1:
                    collector.finish(agent.model)
                    agent.update(collector.rollout)
                run.end_step()
                if not run.running():
                    break
    return run.summary(updates=agent.updates)


# ---------------------------------------------------------------------------------------------------------------
# The policy of a checkpoint
# ---------------------------------------------------------------------------------------------------------------
def checkpoint_policy(state: dict, device: torch.device) -> NormalizedPolicy:
    """The deterministic policy of a checkpoint's dict: the Gaussian's mean μ(s), with the observation
    normaliser (clamped to [-1, 1] as the env clamps it)."""
    config = dataclass_from_dict(PPOConfig, state["config"])
    model = ActorCritic(state["obs_dim"], state["action_dim"], config)
    model.load_state_dict(state["agent"]["model"])
    normalizer = ObsNormalizer(state["obs_dim"], torch.device("cpu"), config.obs_norm)
    normalizer.load_state_dict(state["obs_normalizer"])
    return NormalizedPolicy(model.actor, normalizer).to(device)
