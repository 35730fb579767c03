"""Evaluation during training (warpbiped.train.evaluator) on the toy env, CPU only."""

from __future__ import annotations

import json

import pytest
import torch
from toy_env import ReachEnv

from warpbiped.train.algorithms import load_policy
from warpbiped.train.checkpoint import BEST, list_checkpoints
from warpbiped.train.config import LoopConfig
from warpbiped.train.evaluator import Evaluator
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
