"""Evaluation during training (warpbiped.train.evaluator) on the toy env, CPU only."""

from __future__ import annotations

import json
import math
from types import SimpleNamespace

import numpy as np
import pytest
import torch
from toy_env import ReachEnv

from warpbiped.env import PushConfig
from warpbiped.train.algorithms import load_policy
from warpbiped.train.checkpoint import BEST, list_checkpoints
from warpbiped.train.config import LoopConfig
from warpbiped.train.evaluator import Evaluator
from warpbiped.train.metrics import GaitLog, LearnerStats, MetricsLog
from warpbiped.train.ppo import PRESETS, train


def test_evaluator_counts_successes_distances_and_falls():
    """A constant action u moves x by 0.1 u per step; episodes end after 50 steps (5 s) or at |x| > 2 m."""
    env = ReachEnv(8)
    evaluator = Evaluator(env, seconds=5.0, success_distance_m=1.0)
    assert evaluator.steps == 50 + 2

    def policy(obs):  # worlds 0..3 stand still, 4..7 run at full speed: |x| passes 2 m within 30 steps
        return torch.where(torch.arange(8)[:, None] < 4, 0.0, 1.0).expand(obs.shape[0], 1)

    result = evaluator.run(policy)
    assert result["episodes"] == 8 and result["fall_rate"] == 0.5 and result["success_rate"] == 0.5
    assert result["distance_m"] == pytest.approx(evaluator.run(policy)["distance_m"])  # fixed seed: same episodes
    assert 0.5 * 1.0 < result["distance_m"] < 0.5 * 3.1
    with pytest.raises(ValueError, match="seconds"):
        Evaluator(env, seconds=0.0)


class CommandedReachEnv(ReachEnv):
    """ReachEnv with a commanded speed of 0.1 m/s: ``info["command_error_m_s"]`` = u - 0.1 (speed u [m/s])."""

    def step(self, action):
        out = super().step(action)
        out[-1]["command_error_m_s"] = action[:, 0] - 0.1
        return out


def test_evaluator_with_tracking_counts_episodes_without_a_fall_and_pools_the_windows_error():
    """Worlds 0..3 walk at the command (error 0), 4..5 at -0.1 m/s (error -0.2 m/s); none falls, each walks
    0.5 m, below the success distance that tracking ignores. 50 steps of 0.1 s: 3 whole 1 s windows after the
    first 2 s, so the pooled RMS is sqrt(2 * 3 * 0.2^2 / (6 * 3))."""
    env = CommandedReachEnv(6)
    evaluator = Evaluator(env, seconds=5.0, success_distance_m=1.0, tracking=True)

    def policy(obs):
        return torch.where(torch.arange(6)[:, None] < 4, 0.1, -0.1).expand(obs.shape[0], 1)

    result = evaluator.run(policy)
    assert result["success_rate"] == 1.0 and result["fall_rate"] == 0.0 and result["distance_m"] < 1.0
    expected = math.sqrt(2 * 3 * 0.2**2 / 18)
    assert result["tracking_rms_m_s"] == pytest.approx(expected, rel=1e-5)
    distance = result["distance_m"]
    assert evaluator.score(result) == (1.0, pytest.approx(-expected, rel=1e-5), distance)
    assert evaluator.describe(evaluator.score(result)) == {
        "success_rate": 1.0,
        "tracking_rms_m_s": pytest.approx(expected),
        "distance_m": distance,
    }
    # a better tracker outranks it at the same success rate; more successes outrank any tracking
    assert (1.0, -0.01, 0.0) > evaluator.score(result) > (0.5, 0.0, 10.0)
    # every episode falling before its first window: no tracking error, the distance ranks them
    early_falls = {"success_rate": 0.0, "tracking_rms_m_s": None, "distance_m": 0.2}
    assert evaluator.score({**early_falls, "distance_m": 0.3}) > evaluator.score(early_falls)
    assert evaluator.describe(evaluator.score(early_falls))["tracking_rms_m_s"] is None
    # every world running off (|x| > 2 m within 30 steps): no success
    assert evaluator.run(lambda obs: torch.ones(obs.shape[0], 1))["success_rate"] == 0.0


class PushedReachEnv(ReachEnv):
    """ReachEnv from x = 0 with one push per world (start [s], force [N]) and push windows of 0.2 + 0.8 s."""

    config = SimpleNamespace(pushes=PushConfig(duration=0.2, fall_window=0.8))
    schedule = np.array([[[1.0, -80, 0, 0]], [[4.5, 80, 0, 0]], [[1.5, -80, 0, 0]], [[0.5, 80, 0, 0]]], dtype=float)

    def _start(self, worlds):
        super()._start(worlds)
        self.x = torch.where(worlds, 0.0, self.x)
        self.x0 = torch.where(worlds, 0.0, self.x0)

    def push_schedule(self):
        return self.schedule.copy()


def test_evaluator_gives_each_push_direction_its_fall_share():
    """Worlds 0, 1 stand still for the 5 s; worlds 2, 3 run off (|x| > 2 m) at 2.0 to 2.1 s. World 2's backward push
    at 1.5 s holds that fall in its window (to 2.5 s), world 3's forward one at 0.5 s ended before it, world 0's
    backward one at 1.0 s ended at 2.0 s, and world 1's forward one at 4.5 s is cut by the time limit: backwards 1 of
    2 fell, forwards 0 of 1; no sideways push, no sideways share."""
    env = PushedReachEnv(4)
    evaluator = Evaluator(env, seconds=5.0, success_distance_m=1.0)
    result = evaluator.run(lambda obs: torch.tensor([[0.0], [0.0], [1.0], [1.0]]))
    assert result["fall_rate"] == 0.5
    assert result["backwards_push_fall_share"] == 0.5 and result["forwards_push_fall_share"] == 0.0
    assert "sideways_push_fall_share" not in result
    assert "backwards_push_fall_share" not in Evaluator(ReachEnv(4), seconds=5.0).run(lambda obs: obs[:, :1] * 0)


def test_training_with_evaluation_keeps_the_best_checkpoint_and_logs_time_to_walk(tmp_path):
    config = PRESETS["cpu"]()
    evaluator = Evaluator(ReachEnv(16), seconds=5.0, success_distance_m=0.05)
    loop = LoopConfig(total_transitions=16 * 16 * 4, log_every=16, checkpoint_every=32)
    summary = train(ReachEnv(16), config, tmp_path, loop, evaluator=evaluator, eval_every_s=1e-3, progress=False)
    rows = [json.loads(line) for line in (tmp_path / "metrics.jsonl").read_text().splitlines()]
    evals = [row for row in rows if row["row"] == "eval"]
    assert [row["env_step"] for row in evals] == [16, 32, 48, 64]  # at every log row, as it was due
    assert all(0.0 <= row["eval/success_rate"] <= 1.0 and row["eval/episodes"] == 16 for row in evals)
    walked = [row for row in evals if "time_to_walk_s" in row]
    assert len(walked) <= 1
    if walked:
        assert walked[0]["eval/success_rate"] >= 0.95 and walked[0]["time_to_walk_s"] == walked[0]["wall_s"]
    best = max(evals, key=lambda row: (row["eval/success_rate"], row["eval/distance_m"]))
    assert summary["best_eval"] == {"success_rate": best["eval/success_rate"], "distance_m": best["eval/distance_m"]}
    best_state = torch.load(tmp_path / "checkpoints" / BEST, weights_only=True)
    assert best_state["env_step"] == best["env_step"] and best_state["algo"] == "ppo"
    assert BEST not in [path.name for path in list_checkpoints(tmp_path / "checkpoints")]
    load_policy(tmp_path / "checkpoints" / BEST, "cpu")


def test_progress_output_has_a_line_per_evaluation_with_its_row(tmp_path, capsys):
    """Without a terminal each evaluation prints ``eval env_step N wall_s W success S falls F dist_m D`` on stderr,
    the values of its metrics row (a log file of a run shows how its evaluations went)."""
    evaluator = Evaluator(ReachEnv(8), seconds=2.0, success_distance_m=0.05)
    loop = LoopConfig(total_transitions=8 * 16 * 2, log_every=16, checkpoint_every=32)
    train(ReachEnv(8), PRESETS["cpu"](), tmp_path, loop, evaluator=evaluator, eval_every_s=1e-3)
    rows = [json.loads(line) for line in (tmp_path / "metrics.jsonl").read_text().splitlines()]
    evals = [row for row in rows if row["row"] == "eval"]
    lines = [line.split() for line in capsys.readouterr().err.splitlines() if line.startswith("eval ")]
    assert len(lines) == len(evals) == 2
    for words, row in zip(lines, evals):
        shown = dict(zip(words[1::2], words[2::2]))
        assert int(shown["env_step"]) == row["env_step"]
        assert float(shown["wall_s"]) == pytest.approx(row["wall_s"], abs=0.05)
        for label, key in (("success", "success_rate"), ("falls", "fall_rate"), ("dist_m", "distance_m")):
            assert float(shown[label]) == pytest.approx(row[f"eval/{key}"], rel=1e-3, abs=1e-6)
        assert "tracking_m_s" not in shown  # the reach task has no command


def test_evaluator_counts_blown_up_worlds_without_a_nan_distance():
    """Worlds 0-1 get NaN actions (their x and distance turn NaN, they run to the time limit), 2-3 stand still,
    4-7 run past 2 m (falls)."""
    env = ReachEnv(8)
    evaluator = Evaluator(env, seconds=5.0, success_distance_m=1.0)

    def policy(obs):
        world = torch.arange(8)[:, None]
        return torch.where(world < 2, float("nan"), torch.where(world < 4, 0.0, 1.0)).expand(obs.shape[0], 1)

    result = evaluator.run(policy)
    assert result["nonfinite_resets"] == 2 and result["fall_rate"] == 0.5 and result["success_rate"] == 0.5
    assert math.isfinite(result["distance_m"]) and 0.5 * 2.0 < result["distance_m"] < 0.5 * 3.1


def refuse(constant):
    """``parse_constant`` of a strict JSON read: NaN and Infinity fail."""
    raise AssertionError(f"{constant} in metrics.jsonl")


def gait_info(force, power, speed, envelope, nonfinite, done, distance):
    """A BipedEnv-like info dict of 2 worlds (per joint: power and peak speed at joint ``k`` of each world)."""
    joint_power = torch.tensor(power, dtype=torch.float32)[:, None].expand(2, 7)
    peak = torch.zeros(2, 7)
    for world, (k, value) in enumerate(speed):
        peak[world, k] = value
    return {
        "foot_force_n": torch.tensor(force),
        "airborne_share": (torch.tensor(force) <= 1.0).all(dim=1).float() * 0.5,
        "joint_power_w": joint_power,
        "joint_speed_peak_rad_s": peak,
        "envelope_share": torch.tensor(envelope),
        "push_level": torch.tensor([0.25, 0.75]),
        "assist_level": torch.tensor([1.0, 0.5]),
        "nonfinite": torch.tensor(nonfinite),
        "episode_return": torch.tensor([1.0, 2.0]),
        "episode_length": torch.tensor([4, 4]),
        "episode_distance_m": torch.tensor(distance),
        "reward_terms": {},
    }, torch.tensor(done)


@pytest.mark.parametrize("stance_force_n", [100.0, None])
def test_training_rows_sum_the_gait_on_the_device_and_stay_finite(tmp_path, stance_force_n):
    """Two worlds, two env steps; world 1's state turns non-finite at the second (NaN readings, NaN distance)."""
    omega_0 = torch.full((7,), 10.0)
    omega_0[1] = 16.0
    gait = GaitLog(0.5, stance_force_n, omega_0, curriculum_levels=("push_level", "assist_level"))
    log = MetricsLog(tmp_path, 2, 0, 0, 0.0, gait)
    nan = float("nan")
    steps = [
        gait_info([[0.0, 0.0], [150.0, 0.0]], [1.0, 2.0], [(2, 5.0), (0, 3.0)], [0.1, 0.3], [False, False],
                  [False, False], [0.0, 0.0]),
        gait_info([[0.0, 0.0], [nan, nan]], [3.0, nan], [(1, 8.0), (1, nan)], [0.5, nan], [False, True],
                  [True, True], [2.0, nan]),
    ]  # fmt: skip
    for info, done in steps:
        log.record_step(torch.zeros(2, 7), done & info["nonfinite"], done, info)
    row = log.write(2, 4, LearnerStats((), torch.device("cpu")))
    log.close()
    assert row["episodes"] == 2 and row["fall_rate"] == 0.5 and row["nonfinite_resets"] == 1
    assert row["episode_distance_m"] == 2.0 and row["episode_speed_m_s"] == 2.0 / (4 * 0.5)
    assert row["power_mean_w"] == pytest.approx(7 * (1 + 2 + 3) / 3) and row["envelope_share"] == pytest.approx(0.3)
    assert row["joint_speed_peak_rad_s"] == 8.0 and row["joint_speed_peak_share"] == 8.0 / 16.0
    assert row["flight_share"] == (pytest.approx(2 / 3) if stance_force_n else None)
    assert row["airborne_share"] == (pytest.approx(0.5 * 2 / 3) if stance_force_n else None)
    assert row["push_level"] == pytest.approx(0.5) and row["assist_level"] == pytest.approx(0.75)

    (written,) = [json.loads(line, parse_constant=refuse) for line in (tmp_path / "metrics.jsonl").open()]
    assert written["power_mean_w"] == row["power_mean_w"]


def test_a_non_finite_row_value_is_written_as_null(tmp_path):
    log = MetricsLog(tmp_path, 2, 0, 0, 0.0)
    log.write_eval({"env_step": 1, "transitions": 2, "eval/distance_m": float("inf")})
    log.close()
    assert json.loads((tmp_path / "metrics.jsonl").read_text(), parse_constant=refuse)["eval/distance_m"] is None
