"""Evaluation during training: the deterministic policy on a separate set of worlds, from fixed seeds."""

from __future__ import annotations

import math
from collections.abc import Callable

import torch
from torch import Tensor

from warpbiped.frontends.evaluate import TRACKING_SETTLE_S, TRACKING_WINDOW_S, count_push_outcomes
from warpbiped.train.loop import reset_env

MARGIN_STEPS = 2
"""Control steps an evaluation runs past its ``seconds``."""

WALKING_SUCCESS_RATE = 0.95
"""Share of successful evaluation episodes from which the policy counts as walking (``time_to_walk_s``)."""


def evaluation_score(result: dict, tracking: bool) -> tuple[float, ...]:
    """Rank of an evaluation ``result`` (success_rate, distance_m and, with ``tracking``, tracking_rms_m_s), higher
    is better: the success rate, then the distance (with ``tracking``: minus the tracking error, -inf without one,
    then the distance)."""
    if tracking:
        rms = result["tracking_rms_m_s"]
        return result["success_rate"], -math.inf if rms is None else -rms, result["distance_m"]
    return result["success_rate"], result["distance_m"]


class Evaluator:
    """Runs one episode in every world of its own env (built apart from the training env, e.g. with its own
    world count and ``episode_seconds``) under the deterministic policy, each time from the same ``seed``.

    An episode succeeds if it walks at least ``success_distance_m`` (``info["episode_distance_m"]`` when it
    ends). The env's episodes must end within ``seconds`` (its time limit at most that): the evaluation runs
    ``seconds`` and ``MARGIN_STEPS`` more control steps (for a time limit reached a step late by rounding), and an
    episode still running then counts as a failure with distance 0. An episode whose state turned non-finite
    (``info["nonfinite"]`` where the env reports it, or a non-finite distance) counts as a fall with distance 0
    and in ``nonfinite_resets``.

    With ``tracking`` (a commanded-speed task: the env reports ``info["command_error_m_s"]``, v_x - v_cmd per
    control step) an episode succeeds if it reaches its time limit without a fall, whatever its distance, and the
    result also holds ``tracking_rms_m_s``: sqrt(mean_j e_j^2) over the ``TRACKING_WINDOW_S`` means e_j of
    v_x - v_cmd of every episode's whole windows after its first ``TRACKING_SETTLE_S`` (None without a window),
    as :func:`warpbiped.frontends.evaluate.tracking_rms` pools them. :meth:`score` then ranks by success, then by a
    lower tracking error, then by the distance (which ranks evaluations in which every episode fell before its first
    tracking window).

    With pushes (an env with ``push_schedule()``, ``config.pushes.count`` > 0) the result also holds, per direction
    that had a push whose window ended or felled the robot, ``DIRECTION_push_fall_share``: the share of those pushes
    that felled it (:func:`~warpbiped.frontends.evaluate.count_push_outcomes`).
    """

    walking_success_rate = WALKING_SUCCESS_RATE

    def __init__(
        self, env, seconds: float, success_distance_m: float = 25.0, seed: int = 1_000_003, tracking: bool = False
    ):
        if not seconds > 0:
            raise ValueError(f"evaluation seconds={seconds!r} is invalid: must be > 0")
        if not success_distance_m > 0:
            raise ValueError(f"success_distance_m={success_distance_m!r} is invalid: must be > 0")
        self.env, self.success_distance_m, self.seed, self.tracking = env, success_distance_m, seed, tracking
        self.steps = math.ceil(seconds / env.control_dt - 1e-9) + MARGIN_STEPS
        self.window = max(round(TRACKING_WINDOW_S / env.control_dt), 1)  # control steps per tracking window
        self.settle = round(TRACKING_SETTLE_S / env.control_dt)  # control steps left out at the start
        tracked = ("tracking_rms_m_s",) if tracking else ()
        self.score_names = ("success_rate", *tracked, "distance_m")
        """Names of the parts of :meth:`score`."""

    @torch.no_grad()
    def run(self, policy: Callable[[Tensor], Tensor]) -> dict:
        """Returns episodes, success_rate, distance_m (mean), fall_rate, nonfinite_resets (and the tracking error
        and push fall shares the class describes)."""
        env = self.env
        obs = reset_env(env, self.seed)
        pushes = env.push_schedule() if hasattr(env, "push_schedule") else None  # (world, push, 4), host
        running = torch.ones(env.num_worlds, dtype=torch.bool, device=env.device)
        steps_run = torch.zeros(env.num_worlds, device=env.device)  # (world,) control steps of the episode
        distance = torch.zeros(env.num_worlds, device=env.device)
        fell = torch.zeros_like(running)
        blown_up = torch.zeros_like(running)
        window_error = torch.zeros_like(distance)  # (world,) sum of v_x - v_cmd over the current window [m/s]
        squares = torch.zeros_like(distance)  # (world,) sum of the windows' squared means [m^2/s^2]
        windows = torch.zeros_like(distance)  # (world,) whole windows counted
        for step in range(self.steps):
            obs, _, terminated, truncated, info = env.step(policy(obs))
            ended = running & (terminated | truncated)
            final = info["episode_distance_m"].float()
            nonfinite = ~torch.isfinite(final) | info.get("nonfinite", torch.zeros_like(ended))
            distance = torch.where(ended & ~nonfinite, final, distance)
            fell |= ended & terminated
            blown_up |= ended & nonfinite
            if self.tracking and step >= self.settle:
                window_error += torch.where(running, info["command_error_m_s"].float(), 0.0)
                if (step + 1 - self.settle) % self.window == 0:
                    whole = running & ~(ended & (terminated | nonfinite))
                    squares += torch.where(whole, (window_error / self.window) ** 2, 0.0)
                    windows += whole.float()
                    window_error.zero_()
            steps_run += running.float()
            running &= ~ended
        success = ~running & (~fell & ~blown_up if self.tracking else distance >= self.success_distance_m)
        episodes, successes, falls, total, resets, square_sum, window_count = torch.stack(
            [
                torch.tensor(env.num_worlds, device=env.device).float(),
                success.sum().float(),
                fell.sum().float(),
                distance.sum(),
                blown_up.sum().float(),
                squares.sum(),
                windows.sum(),
            ]
        ).tolist()
        result = {
            "episodes": int(episodes),
            "success_rate": successes / episodes,
            "distance_m": total / episodes,
            "fall_rate": falls / episodes,
            "nonfinite_resets": int(resets),
        }
        if self.tracking:
            result["tracking_rms_m_s"] = math.sqrt(square_sum / window_count) if window_count else None
        if pushes is not None and pushes.shape[1] > 0:
            duration = steps_run.cpu().numpy() * env.control_dt
            outcomes = count_push_outcomes(pushes, (fell | blown_up).cpu().numpy(), duration, env.config.pushes.window)
            for direction, o in outcomes.items():
                if o["fell"] + o["came_through"]:
                    result[f"{direction}_push_fall_share"] = o["fell"] / (o["fell"] + o["came_through"])
        return result

    def score(self, result: dict) -> tuple[float, ...]:
        """Rank of an evaluation, higher is better (:func:`evaluation_score`)."""
        return evaluation_score(result, self.tracking)

    def describe(self, score: tuple[float, ...]) -> dict:
        """:meth:`score` as a dict of :attr:`score_names` (the tracking error positive again, None for -inf)."""
        described = dict(zip(self.score_names, score))
        if self.tracking:
            rank = described["tracking_rms_m_s"]
            described["tracking_rms_m_s"] = None if rank == -math.inf else -rank
        return described
