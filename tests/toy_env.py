"""A toy batched env with BipedEnv's interface, for the trainers' tests (CPU, milliseconds per step)."""

from __future__ import annotations

import torch


class ReachEnv:
    """N 1-D "reach the target" worlds: the env interface of warpbiped.env.BipedEnv in miniature.

    obs = (x, target) [m]; action u in [-1, 1] moves x at 1 m/s × u for control_dt = 0.1 s.
    reward terms: reach = 1 - |x - target| / 3 (in [0, 1] while |x| <= 2 m) and effort = -0.01 u^2.
    An episode starts with x, target ~ U(-1, 1) m, is terminated (a "fall") when |x| > 2 m, which forfeits
    the rest of the reward, and truncated after 50 steps. Standing still scores 50 (1 - E|x - target| / 3)
    ≈ 38.9 on average; walking straight to the target and stopping ≈ 49.

    Like BipedEnv, ``reset`` returns ``(obs, info)``, and ``obs``, ``reward``, the flags and ``info["final_obs"]``
    are the same tensors every step, overwritten in place by the next step.
    """

    obs_dim, action_dim, control_dt, episode_steps, speed = 2, 1, 0.1, 50, 1.0

    def __init__(self, num_worlds: int = 32, nan_obs_after: int | None = None):
        self.num_worlds, self.device = num_worlds, torch.device("cpu")
        self.nan_obs_after = nan_obs_after
        self.generator = torch.Generator()
        self.obs, self.final_obs = torch.zeros(num_worlds, 2), torch.zeros(num_worlds, 2)
        self.reward = torch.zeros(num_worlds)
        self.terminated, self.truncated = torch.zeros(2, num_worlds, dtype=torch.bool)

    def _start(self, worlds: torch.Tensor) -> None:
        x, target = torch.rand(2, self.num_worlds, generator=self.generator) * 2 - 1
        self.x = torch.where(worlds, x, self.x)
        self.target = torch.where(worlds, target, self.target)
        self.x0 = torch.where(worlds, x, self.x0)
        self.t = torch.where(worlds, 0, self.t)
        self.episode_return = torch.where(worlds, 0.0, self.episode_return)

    def _observe(self, into: torch.Tensor) -> torch.Tensor:
        poisoned = self.nan_obs_after is not None and self.steps > self.nan_obs_after
        return into.copy_(torch.stack([self.x, self.target], dim=1) * (float("nan") if poisoned else 1.0))

    def reset(self, seed=None):
        if seed is not None:
            self.generator.manual_seed(seed)
        self.x, self.target, self.x0, self.episode_return = torch.zeros(4, self.num_worlds)
        self.t = torch.zeros(self.num_worlds, dtype=torch.long)
        self.steps = 0
        self._start(torch.ones(self.num_worlds, dtype=torch.bool))
        return self._observe(self.obs), {}

    def step(self, action):
        u = action[:, 0]
        self.x = self.x + self.speed * u * self.control_dt
        self.t = self.t + 1
        self.steps += 1
        terminated = self.terminated.copy_(self.x.abs() > 2.0)
        truncated = self.truncated.copy_((self.t >= self.episode_steps) & ~terminated)
        terms = {"reach": torch.where(terminated, 0.0, 1 - (self.x - self.target).abs() / 3), "effort": -0.01 * u**2}
        reward = self.reward.copy_(terms["reach"] + terms["effort"])
        self.episode_return = self.episode_return + reward
        info = {
            "final_obs": self._observe(self.final_obs),
            "reward_terms": terms,
            "episode_return": self.episode_return.clone(),
            "episode_length": self.t.clone(),
            "episode_distance_m": (self.x - self.x0).abs(),
        }
        self._start(terminated | truncated)
        return self._observe(self.obs), reward, terminated, truncated, info


def evaluate(policy, episodes_env: ReachEnv, seed: int = 123) -> float:
    """Mean return of one episode in every world under a deterministic policy."""
    obs, _ = episodes_env.reset(seed=seed)
    total = torch.zeros(episodes_env.num_worlds)
    alive = torch.ones(episodes_env.num_worlds, dtype=torch.bool)
    for _ in range(episodes_env.episode_steps):
        obs, reward, terminated, truncated, _ = episodes_env.step(policy(obs))
        total += torch.where(alive, reward, 0.0)
        alive &= ~(terminated | truncated)
    return total.mean().item()


def zero_policy(obs):
    return torch.zeros(obs.shape[0], 1)
