"""Evaluation during training: the deterministic policy on a separate set of worlds, from fixed seeds."""

from __future__ import annotations

import math
from collections.abc import Callable

import torch
from torch import Tensor

from warpbiped.train.loop import reset_env

MARGIN_STEPS = 2
"""Control steps an evaluation runs past its ``seconds``."""

WALKING_SUCCESS_RATE = 0.95
"""Share of successful evaluation episodes from which the policy counts as walking (``time_to_walk_s``)."""


class Evaluator:
    """Runs one episode in every world of its own env (built apart from the training env, e.g. with its own
    world count and ``episode_seconds``) under the deterministic policy, each time from the same ``seed``.

    An episode succeeds if it walks at least ``success_distance_m`` (``info["episode_distance_m"]`` when it
    ends). The env's episodes must end within ``seconds`` (its time limit at most that): the evaluation runs
    ``seconds`` and ``MARGIN_STEPS`` more control steps (for a time limit reached a step late by rounding), and an
    episode still running then counts as a failure with distance 0. An episode whose state turned non-finite
    (``info["nonfinite"]`` where the env reports it, or a non-finite distance) counts as a fall with distance 0
    and in ``nonfinite_resets``.
    """

    walking_success_rate = WALKING_SUCCESS_RATE

    def __init__(self, env, seconds: float, success_distance_m: float = 25.0, seed: int = 1_000_003):
        if not seconds > 0:
            raise ValueError(f"evaluation seconds={seconds!r} is invalid: must be > 0")
        if not success_distance_m > 0:
            raise ValueError(f"success_distance_m={success_distance_m!r} is invalid: must be > 0")
        self.env, self.success_distance_m, self.seed = env, success_distance_m, seed
        self.steps = math.ceil(seconds / env.control_dt - 1e-9) + MARGIN_STEPS

    @torch.no_grad()
    def run(self, policy: Callable[[Tensor], Tensor]) -> dict:
        """Returns episodes, success_rate, distance_m (mean), fall_rate, nonfinite_resets."""
        env = self.env
        obs = reset_env(env, self.seed)
        running = torch.ones(env.num_worlds, dtype=torch.bool, device=env.device)
        distance = torch.zeros(env.num_worlds, device=env.device)
        fell = torch.zeros_like(running)
        blown_up = torch.zeros_like(running)
        for _ in range(self.steps):
            obs, _, terminated, truncated, info = env.step(policy(obs))
            ended = running & (terminated | truncated)
            final = info["episode_distance_m"].float()
            nonfinite = ~torch.isfinite(final) | info.get("nonfinite", torch.zeros_like(ended))
            distance = torch.where(ended & ~nonfinite, final, distance)
            fell |= ended & terminated
            blown_up |= ended & nonfinite
            running &= ~ended
        success = ~running & (distance >= self.success_distance_m)
        episodes, successes, falls, total, resets = torch.stack(
            [
                torch.tensor(env.num_worlds, device=env.device).float(),
                success.sum().float(),
                fell.sum().float(),
                distance.sum(),
                blown_up.sum().float(),
            ]
        ).tolist()
        return {
            "episodes": int(episodes),
            "success_rate": successes / episodes,
            "distance_m": total / episodes,
            "fall_rate": falls / episodes,
            "nonfinite_resets": int(resets),
        }
