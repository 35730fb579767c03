"""PPO trainer (warpbiped.train.ppo) on the toy batched env, CPU only."""

from __future__ import annotations

import dataclasses
import json

import pytest
import torch
from toy_env import ReachEnv, evaluate, zero_policy

from warpbiped.train.algorithms import load_policy
from warpbiped.train.config import LoopConfig
from warpbiped.train.ppo import (
    PPO,
    PRESETS,
    PPOConfig,
    adapt_learning_rate,
    bootstrap_truncated,
    bound_loss,
    gae,
    train,
)

pytestmark = pytest.mark.usefixtures("one_torch_thread")


def test_gae_matches_hand_computation():
    """One world, 4 steps, γ = 0.5, λ = 0.8: terminated at step 1, truncated at step 3 (V(final obs) = 10)."""
    gamma, lam = 0.5, 0.8
    value = torch.tensor([[1.0], [2.0], [3.0], [4.0]])
    truncated = torch.tensor([[0.0], [0.0], [0.0], [1.0]])
    done = torch.tensor([[0.0], [1.0], [0.0], [1.0]])
    reward = bootstrap_truncated(torch.tensor([[1.0], [1.0], [1.0], [1.0]]), truncated, torch.full((4, 1), 10.0), gamma)
    assert reward[:, 0].tolist() == [1.0, 1.0, 1.0, 1.0 + 0.5 * 10.0]
    advantage, returns = gae(reward, value, done, last_value=torch.tensor([100.0]), gamma=gamma, lam=lam)
    # by hand, backwards: the value after step 3 (100) is cut off by its end, step 1's end cuts off step 2
    d3 = 6.0 - 4.0
    a3 = d3
    d2 = 1.0 + 0.5 * 4.0 - 3.0
    a2 = d2 + 0.5 * 0.8 * a3
    d1 = 1.0 - 2.0
    a1 = d1
    d0 = 1.0 + 0.5 * 2.0 - 1.0
    a0 = d0 + 0.5 * 0.8 * a1
    torch.testing.assert_close(advantage[:, 0], torch.tensor([a0, a1, a2, a3]))
    torch.testing.assert_close(returns[:, 0], torch.tensor([a0 + 1.0, a1 + 2.0, a2 + 3.0, a3 + 4.0]))


def test_adaptive_learning_rate_follows_kl():
    config = PPOConfig(desired_kl=0.01, lr_min=1e-5, lr_max=1e-2)
    assert adapt_learning_rate(1e-3, 0.03, config) == pytest.approx(1e-3 / 1.5)
    assert adapt_learning_rate(1e-3, 0.001, config) == pytest.approx(1.5e-3)
    assert adapt_learning_rate(1e-3, 0.01, config) == 1e-3
    assert adapt_learning_rate(1.2e-5, 0.5, config) == 1e-5 and adapt_learning_rate(9e-3, 1e-4, config) == 1e-2


def test_bound_loss_counts_only_the_mean_outside_the_action_range():
    """sum_k relu(|μ_k| − 1)², batch mean: rows (0.5, −1.5, 2) -> 0.25 + 1 and (1, 0, −0.9) -> 0."""
    mean = torch.tensor([[0.5, -1.5, 2.0], [1.0, 0.0, -0.9]])
    assert bound_loss(mean).item() == pytest.approx((0.25 + 1.0) / 2)


@pytest.mark.parametrize("coef", [0.0, 1.0])
def test_the_bound_loss_alone_pulls_a_saturated_mean_back_into_range(coef):
    """With zero advantages the actor's mean gets no gradient but the bound loss's: one update with
    ``bound_loss_coef`` 1 moves a mean of 3 towards 1, with 0 it leaves it."""
    config = PPOConfig(actor_hidden_sizes=(8,), critic_hidden_sizes=(8,), schedule="fixed", bound_loss_coef=coef)
    learner = PPO(2, 1, config, torch.device("cpu"))
    with torch.no_grad():
        learner.model.actor.mean[-1].bias.fill_(3.0)
    obs = torch.randn(16, 2)
    before = learner.model.actor(obs).clone()
    batch = {"obs": obs, "action": before + 0.1, "mean": before, "std": torch.ones(16, 1), "value": torch.zeros(16)}
    batch.update(log_prob=torch.zeros(16), advantage=torch.zeros(16), returns=torch.zeros(16))
    learner._step(batch)
    shift = (learner.model.actor(obs) - before).mean().item()
    assert (shift < -1e-4) if coef > 0 else shift == 0.0


def test_a_run_started_from_another_runs_checkpoint_takes_its_networks_and_normaliser(tmp_path):
    """init_from: a run of 8 rollouts, then a run from its last checkpoint with another hyperparameter, which ends
    after one env step (before any update): its checkpoint holds the first run's networks, its normaliser has one
    env step more in its statistics, its counters
    start at 0 and its config.json names the checkpoint. A DDPG checkpoint, other hidden sizes, or init_from
    together with resume are refused, naming what differs."""
    from warpbiped.train import ddpg
    from warpbiped.train.checkpoint import CheckpointError, load_checkpoint

    config = PRESETS["cpu"]()
    first = train(ReachEnv(16), config, tmp_path / "first", LoopConfig(total_transitions=16 * 16 * 8), progress=False)
    tuned_config = dataclasses.replace(config, bound_loss_coef=0.1)
    loop = LoopConfig(total_transitions=16)
    tuned = train(ReachEnv(16), tuned_config, tmp_path / "tuned", loop, init_from=first["checkpoint"], progress=False)
    start, end = load_checkpoint(first["checkpoint"]), load_checkpoint(tuned["checkpoint"])
    assert tuned["env_steps"] == 1 and end["env_step"] == 1 and end["config"]["bound_loss_coef"] == 0.1
    for name, weights in start["agent"]["model"].items():
        torch.testing.assert_close(end["agent"]["model"][name], weights)
    assert end["obs_normalizer"]["count"] == pytest.approx(start["obs_normalizer"]["count"] + 16)  # one more step
    assert json.loads((tmp_path / "tuned" / "config.json").read_text())["init_from"] == first["checkpoint"]
    other = ddpg.train(ReachEnv(16), ddpg.PRESETS["cpu"](), tmp_path / "ddpg", LoopConfig(total_transitions=16))
    with pytest.raises(CheckpointError, match="algo is 'ddpg' in the checkpoint but 'ppo'"):
        train(ReachEnv(16), config, tmp_path / "from_ddpg", loop, init_from=other["checkpoint"], progress=False)
    wider = dataclasses.replace(config, actor_hidden_sizes=(32, 32))
    with pytest.raises(CheckpointError, match=r"algo.actor_hidden_sizes is \[.*\] in the checkpoint but \[32, 32\] in"):
        train(ReachEnv(16), wider, tmp_path / "wider", loop, init_from=first["checkpoint"], progress=False)
    with pytest.raises(ValueError, match="starts a run and resume continues one"):
        train(ReachEnv(16), config, tmp_path / "first", loop, init_from=first["checkpoint"], resume=True)


def test_ppo_solves_reach_task(tmp_path):
    """The `cpu` preset on 64 worlds beats standing still (≈ 38.9) by far within 64 rollouts of 16 env steps."""
    config = dataclasses.replace(PRESETS["cpu"](), gamma=0.9)
    loop = LoopConfig(total_transitions=64 * 16 * 64, log_every=64, checkpoint_every=512)
    summary = train(ReachEnv(64), config, tmp_path, loop, progress=False)
    policy = load_policy(summary["checkpoint"], "cpu")
    learned, still = evaluate(policy, ReachEnv(256)), evaluate(zero_policy, ReachEnv(256))
    print(f"reach (PPO): return {learned:.2f} (standing still {still:.2f}) in {summary['wall_s']:.1f} s")
    assert learned > 45.0 > still
    state = torch.load(summary["checkpoint"], weights_only=True)
    assert state["algo"] == "ppo" and summary["updates"] == 64 * 5 * 2
    rows = [json.loads(line) for line in (tmp_path / "metrics.jsonl").read_text().splitlines()]
    assert {"surrogate_loss", "value_loss", "entropy", "kl", "learning_rate", "action_std"} <= rows[-1].keys()
    assert rows[-1]["action_std"] < 1.0  # σ shrinks as the policy learns
    with pytest.raises(ValueError, match="PPOConfig.clip_param"):
        PPOConfig(clip_param=0.0)
