"""DDPG trainer (warpbiped.train.ddpg) on a toy batched env, CPU only."""

from __future__ import annotations

import dataclasses
import json
import time

import pytest
import torch
from torch import nn
from toy_env import ReachEnv, evaluate, zero_policy

from warpbiped.train.algorithms import load_env_config, load_policy
from warpbiped.train.checkpoint import CheckpointError, list_checkpoints
from warpbiped.train.config import LoopConfig
from warpbiped.train.ddpg import (
    PRESETS,
    DDPGConfig,
    NStepReturns,
    ReplayBuffer,
    ReplayCollector,
    soft_update,
    td_target,
    train,
)
from warpbiped.train.loop import EnvRunner
from warpbiped.train.metrics import MetricsLog
from warpbiped.train.networks import ObsNormalizer

pytestmark = pytest.mark.usefixtures("one_torch_thread")


def fit(env, config, out_dir, total_transitions, *, resume=False, env_config=None, progress=False, **loop):
    """``train`` with the loop settings as keywords."""
    loop = LoopConfig(total_transitions=total_transitions, **loop)
    return train(env, config, out_dir, loop, resume=resume, env_config=env_config, progress=progress)


def small_config(**changes) -> DDPGConfig:
    """The `cpu` preset shrunk for quick tests."""
    small = dict(hidden_sizes=(16, 16), batch_size=32, learning_starts=64)
    return dataclasses.replace(PRESETS["cpu"](), **(small | changes))


# ---------------------------------------------------------------------------------------------------------------
# Learning
# ---------------------------------------------------------------------------------------------------------------
def test_ddpg_solves_reach_task(tmp_path):
    """The `cpu` preset with 4 updates per env step of 16 worlds (replay ratio 64) and a 10-step horizon
    (γ = 0.9, τ = 0.02) beats standing still (≈ 38.9) by far within 6000 transitions (375 env steps)."""
    config = dataclasses.replace(PRESETS["cpu"](), updates_per_step=4, learning_starts=500, gamma=0.9, tau=0.02)
    started = time.perf_counter()
    summary = fit(ReachEnv(16), config, tmp_path, total_transitions=6000, progress=False, log_every=25, seed=23)
    seconds = time.perf_counter() - started
    policy = load_policy(summary["checkpoint"], "cpu")
    learned, still = evaluate(policy, ReachEnv(256)), evaluate(zero_policy, ReachEnv(256))
    print(f"reach: return {learned:.2f} (standing still {still:.2f}) after {seconds:.1f} s")
    assert learned > 45.0 > still
    assert summary["env_steps"] == 375 and summary["transitions"] == 6000 and summary["updates"] == 4 * (375 - 31)
    assert summary["fall_rate"] == 0.0 and not summary["interrupted"]
    json.dumps(summary)

    rows = [json.loads(line) for line in (tmp_path / "metrics.jsonl").read_text().splitlines()]
    assert [row["env_step"] for row in rows] == list(range(25, 376, 25))
    expected = {
        "episode_return",
        "episode_distance_m",
        "fall_rate",
        "reward/reach",
        "reward/effort",
        "critic_loss",
        "actor_loss",
        "q_mean",
        "env_steps_per_s",
        "transitions_per_s",
    }
    assert expected <= rows[-1].keys()
    assert rows[0]["critic_loss"] is None and rows[-1]["critic_loss"] > 0
    assert rows[-1]["reward/reach"] + rows[-1]["reward/effort"] > 0.9
    assert list((tmp_path / "tensorboard").glob("events.out.tfevents.*"))


# ---------------------------------------------------------------------------------------------------------------
# The update math
# ---------------------------------------------------------------------------------------------------------------
def test_soft_update_matches_hand_computation():
    target, source = nn.Linear(2, 1), nn.Linear(2, 1)
    with torch.no_grad():
        target.weight[:] = torch.tensor([[1.0, 2.0]])
        target.bias[:] = torch.tensor([3.0])
        source.weight[:] = torch.tensor([[5.0, -2.0]])
        source.bias[:] = torch.tensor([7.0])
    soft_update(target, source, tau=0.25)  # 0.25 θ + 0.75 θ'
    torch.testing.assert_close(target.weight, torch.tensor([[2.0, 1.0]]), rtol=0, atol=1e-7)
    torch.testing.assert_close(target.bias, torch.tensor([4.0]), rtol=0, atol=1e-7)
    torch.testing.assert_close(source.weight, torch.tensor([[5.0, -2.0]]), rtol=0, atol=0)  # untouched


def test_critic_target_masks_terminated_and_bootstraps_truncated():
    """World 0 terminated: y = r. World 1 truncated: y = r + γ Q'(final_obs). World 2 running: y = r + γ Q'(s')."""
    one_step = NStepReturns(n=1, gamma=0.9, num_worlds=3, obs_dim=2, action_dim=1, device=torch.device("cpu"))
    final_obs = torch.tensor([[10.0, 0.0], [20.0, 0.0], [30.0, 0.0]])  # the reset obs of worlds 0, 1 would differ
    batch = one_step.push(
        obs=torch.zeros(3, 2),
        action=torch.zeros(3, 1),
        reward=torch.tensor([1.0, 2.0, 3.0]),
        terminated=torch.tensor([True, False, False]),
        truncated=torch.tensor([False, True, False]),
        next_obs=final_obs,
    )
    torch.testing.assert_close(batch.discount, torch.tensor([0.0, 0.9, 0.9]))
    torch.testing.assert_close(batch.next_obs, final_obs)

    def actor_target(obs):
        return torch.zeros(obs.shape[0], 1)

    def one_critic(obs, action):  # Q'(s', a') = s'_0
        return obs[:, 0][None]

    def twin_critics(obs, action):  # Q'_1 = s'_0, Q'_2 = s'_0 - 5: the clipped double-Q target takes Q'_2
        return torch.stack([obs[:, 0], obs[:, 0] - 5.0])

    ddpg = td_target(batch, actor_target, one_critic, DDPGConfig(gamma=0.9))
    torch.testing.assert_close(ddpg, torch.tensor([1.0, 2.0 + 0.9 * 20.0, 3.0 + 0.9 * 30.0]))
    td3 = td_target(batch, actor_target, twin_critics, DDPGConfig(gamma=0.9, td3=True, td3_policy_noise=0.0))
    torch.testing.assert_close(td3, torch.tensor([1.0, 2.0 + 0.9 * 15.0, 3.0 + 0.9 * 25.0]))


def test_training_loop_stores_final_obs_and_terminal_discounts(tmp_path):
    """In the replay buffer of the collector, s' of every transition has the target of s (same episode, even where
    the env autoreset), and the discount is 0 exactly where x left [-2, 2] m (a fall)."""
    env = ReachEnv(32)
    env.speed = 4.0  # random actions at 4 m/s: falls and truncations both
    config = small_config(gamma=0.9)
    buffer = ReplayBuffer(config.buffer_size, env.obs_dim, env.action_dim, env.device)
    log = MetricsLog(tmp_path, env.num_worlds, env_step=0, transitions=0, wall_s=0.0)
    collector = ReplayCollector(EnvRunner(env, log, seed=0), config, buffer, ObsNormalizer(2, env.device, False))
    for _ in range(60):
        collector.step(None)  # random actions
    log.close()
    rows = {name: stored[: buffer.size] for name, stored in zip(buffer.data._fields, buffer.data)}
    assert rows["obs"].shape == (32 * 60, 2)
    torch.testing.assert_close(rows["next_obs"][:, 1], rows["obs"][:, 1], rtol=0, atol=0)
    fell = rows["next_obs"][:, 0].abs() > 2.0
    assert fell.any() and not fell.all()
    assert torch.equal(rows["discount"] == 0.0, fell)
    assert torch.all(rows["discount"][~fell] == torch.tensor(0.9))


def test_n_step_returns_match_hand_computation():
    """n = 3, γ = 0.5. World 0 is truncated at step 3 (final obs 103); world 1 terminated at step 1 (final obs 101)."""
    steps = NStepReturns(n=3, gamma=0.5, num_worlds=2, obs_dim=1, action_dim=1, device=torch.device("cpu"))
    obs = [[0, 0], [1, 1], [2, 60], [3, 61], [50, 62], [51, 63]]  # per step: (world 0, world 1)
    next_obs = [[1, 1], [2, 101], [3, 61], [103, 62], [51, 63], [52, 64]]
    reward = [[1, 10], [2, 20], [3, 30], [4, 40], [5, 50], [6, 60]]
    terminated = [[False, False], [False, True]] + [[False, False]] * 4
    truncated = [[False, False]] * 3 + [[True, False]] + [[False, False]] * 2
    emitted = []
    for t in range(6):
        out = steps.push(
            obs=torch.tensor(obs[t], dtype=torch.float32)[:, None],
            action=torch.tensor(obs[t], dtype=torch.float32)[:, None],  # a = s, to check the alignment
            reward=torch.tensor(reward[t], dtype=torch.float32),
            terminated=torch.tensor(terminated[t]),
            truncated=torch.tensor(truncated[t]),
            next_obs=torch.tensor(next_obs[t], dtype=torch.float32)[:, None],
        )
        assert (out is None) == (t < 2)
        if out is not None:
            emitted.append(out)
    expected = [  # (s, R, γ^m (1 - terminated), s') per world, for the windows starting at steps 0, 1, 2, 3
        ([0, 0], [1 + 0.5 * 2 + 0.25 * 3, 10 + 0.5 * 20], [0.125, 0.0], [3, 101]),
        ([1, 1], [2 + 0.5 * 3 + 0.25 * 4, 20], [0.125, 0.0], [103, 101]),
        ([2, 60], [3 + 0.5 * 4, 30 + 0.5 * 40 + 0.25 * 50], [0.25, 0.125], [103, 63]),
        ([3, 61], [4, 40 + 0.5 * 50 + 0.25 * 60], [0.5, 0.125], [103, 64]),
    ]
    for out, (s, ret, discount, s_next) in zip(emitted, expected, strict=True):
        torch.testing.assert_close(out.obs[:, 0], torch.tensor(s, dtype=torch.float32))
        torch.testing.assert_close(out.action, out.obs)
        torch.testing.assert_close(out.reward, torch.tensor(ret, dtype=torch.float32))
        torch.testing.assert_close(out.discount, torch.tensor(discount, dtype=torch.float32))
        torch.testing.assert_close(out.next_obs[:, 0], torch.tensor(s_next, dtype=torch.float32))


# ---------------------------------------------------------------------------------------------------------------
# Checkpoints and resume
# ---------------------------------------------------------------------------------------------------------------
def test_resumed_run_continues_counters_networks_and_metrics(tmp_path):
    """Every option on; 8 worlds, 20 env steps, then resumed to 40: the resumed run starts from the checkpoint's
    networks and counters and its metrics rows continue those of the first session, without gaps or repeats."""
    config = small_config(n_step=3, td3=True, obs_norm=True, noise_spread=True, updates_per_step=2)
    common = dict(progress=False, log_every=10, checkpoint_every=20)
    first = fit(ReachEnv(8), config, tmp_path, total_transitions=8 * 20, **common)
    resumed = fit(ReachEnv(8), config, tmp_path, total_transitions=8 * 40, resume=True, **common)
    assert resumed["resumed_from"] == first["checkpoint"] and resumed["env_steps"] == 40
    assert resumed["updates"] > first["updates"] > 0
    halfway, final = (torch.load(run["checkpoint"], weights_only=True) for run in (first, resumed))
    assert final["algo"] == "td3" and final["env_step"] == 40 and final["transitions"] == 8 * 40
    assert final["obs_normalizer"]["count"] == 8 * 40  # the normaliser's statistics went on from the checkpoint
    assert not torch.equal(halfway["agent"]["actor"]["net.0.weight"], final["agent"]["actor"]["net.0.weight"])
    rows = [json.loads(line) for line in (tmp_path / "metrics.jsonl").read_text().splitlines()]
    assert [row["env_step"] for row in rows] == [10, 20, 30, 40]
    assert rows[2]["wall_s"] > rows[1]["wall_s"]  # the run's training time goes on across sessions


def test_resume_without_buffer_restarts_episodes(tmp_path):
    """Default checkpoints hold no buffer: the resumed run refills it and then learns again."""
    config = small_config()
    first = fit(ReachEnv(8), config, tmp_path, total_transitions=8 * 20, progress=False)
    state = torch.load(first["checkpoint"], weights_only=True)
    assert "buffer" not in state and "env" not in state
    resumed = fit(ReachEnv(8), config, tmp_path, total_transitions=8 * 30, progress=False, resume=True)
    assert resumed["env_steps"] == 30
    assert resumed["updates"] == first["updates"] + 10 - 3  # 4 env steps refill 32 transitions


def test_checkpoint_rotation_keeps_the_last_few(tmp_path):
    fit(
        ReachEnv(4),
        small_config(),
        tmp_path,
        total_transitions=4 * 6,
        progress=False,
        checkpoint_every=1,
        keep_checkpoints=2,
    )
    folder, newest_two = tmp_path / "checkpoints", ["checkpoint_000000000005.pt", "checkpoint_000000000006.pt"]
    assert [path.name for path in list_checkpoints(folder)] == newest_two
    assert sorted(path.name for path in folder.iterdir()) == newest_two  # no temporary files left
    with pytest.raises(FileExistsError, match="--resume"):
        fit(ReachEnv(4), small_config(), tmp_path, total_transitions=4 * 6, progress=False)


def snapshot(folder):
    return {path: (path.stat().st_size, path.stat().st_mtime_ns) for path in sorted(folder.rglob("*"))}


def test_corrupt_checkpoints_raise_and_delete_nothing(tmp_path):
    fit(ReachEnv(4), small_config(), tmp_path, total_transitions=4 * 15, progress=False, checkpoint_every=5)
    checkpoints = list_checkpoints(tmp_path / "checkpoints")
    assert len(checkpoints) == 3
    for checkpoint in checkpoints:  # truncated writes (a resume passes over one, see test_robustness.py)
        checkpoint.write_bytes(checkpoint.read_bytes()[: checkpoint.stat().st_size // 2])
    before = snapshot(tmp_path)
    with pytest.raises(CheckpointError, match=checkpoints[-1].name):
        fit(ReachEnv(4), small_config(), tmp_path, total_transitions=4 * 20, progress=False, resume=True)
    assert snapshot(tmp_path) == before
    with pytest.raises(CheckpointError, match="corrupt"):
        load_policy(checkpoints[-1], "cpu")


@pytest.mark.parametrize(
    ("env", "config", "mismatch"),
    [
        (ReachEnv(4), small_config(gamma=0.95), "config.gamma"),
        (ReachEnv(8), small_config(), "num_worlds"),
    ],
)
def test_incompatible_checkpoint_raises_and_deletes_nothing(tmp_path, env, config, mismatch):
    fit(ReachEnv(4), small_config(), tmp_path, total_transitions=4 * 5, progress=False)
    before = snapshot(tmp_path)
    with pytest.raises(CheckpointError, match=f"checkpoint_000000000005.pt is incompatible.*{mismatch}"):
        fit(env, config, tmp_path, total_transitions=4 * 10, progress=False, resume=True)
    assert snapshot(tmp_path) == before


class InterruptedEnv(ReachEnv):
    """Raises KeyboardInterrupt (Ctrl-C) in its `at`-th step."""

    def __init__(self, num_worlds, at):
        super().__init__(num_worlds)
        self.at = at

    def step(self, action):
        if self.steps + 1 == self.at:
            raise KeyboardInterrupt
        return super().step(action)


def test_keyboard_interrupt_writes_a_checkpoint_and_returns(tmp_path):
    summary = fit(InterruptedEnv(4, at=13), small_config(), tmp_path, total_transitions=4 * 50, progress=False)
    assert summary["interrupted"] and summary["env_steps"] == 12
    assert summary["checkpoint"].endswith("checkpoint_000000000012.pt")
    assert json.loads((tmp_path / "metrics.jsonl").read_text().splitlines()[-1])["env_step"] == 12
    resumed = fit(ReachEnv(4), small_config(), tmp_path, total_transitions=4 * 20, progress=False, resume=True)
    assert resumed["env_steps"] == 20 and not resumed["interrupted"]


# ---------------------------------------------------------------------------------------------------------------
# Bad input
# ---------------------------------------------------------------------------------------------------------------
def test_nan_actions_raise_a_clear_error(tmp_path):
    env = ReachEnv(4, nan_obs_after=3)
    with pytest.raises(FloatingPointError, match="non-finite .* actions"):
        fit(env, small_config(learning_starts=0), tmp_path, total_transitions=4 * 50, progress=False, log_every=5)
    assert list_checkpoints(tmp_path / "checkpoints") == []  # nothing NaN-poisoned was saved


class WrongRewardShapeEnv(ReachEnv):
    def step(self, action):
        obs, reward, terminated, truncated, info = super().step(action)
        return obs, reward[:, None], terminated, truncated, info


def test_bad_input_raises(tmp_path):
    with pytest.raises(ValueError, match=r"reward of shape \(4, 1\), expected \(4,\)"):
        fit(WrongRewardShapeEnv(4), small_config(), tmp_path / "shape", total_transitions=40, progress=False)
    with pytest.raises(ValueError, match="DDPGConfig.gamma"):
        DDPGConfig(gamma=1.5)
    with pytest.raises(ValueError, match="DDPGConfig.noise="):
        DDPGConfig(noise="pink")
    with pytest.raises(ValueError, match=r"DDPGConfig.action_l2=-1.0 is invalid"):
        DDPGConfig(action_l2=-1.0)
    with pytest.raises(ValueError, match="total_transitions"):
        fit(ReachEnv(4), small_config(), tmp_path / "steps", total_transitions=0, progress=False)
    with pytest.raises(FileNotFoundError, match="no checkpoint"):
        fit(ReachEnv(4), small_config(), tmp_path / "empty", total_transitions=40, progress=False, resume=True)
    policy = load_policy(fit(ReachEnv(4), small_config(), tmp_path / "ok", 40, progress=False)["checkpoint"], "cpu")
    assert policy(torch.zeros(7, 2)).shape == (7, 1)
    with pytest.raises(ValueError, match=r"\(\.\.\., 2\)"):
        policy(torch.zeros(7, 3))


def test_presets():
    paper, fast = PRESETS["paper"](), PRESETS["fast"]()
    assert paper == DDPGConfig()
    assert (paper.actor_lr, paper.critic_lr, paper.gamma, paper.tau, paper.batch_size) == (1e-4, 1e-3, 0.99, 1e-3, 64)
    assert (paper.buffer_size, paper.hidden_sizes, paper.critic_weight_decay) == (10**6, (400, 300), 1e-2)
    assert (paper.noise, paper.ou_theta, paper.noise_sigma) == ("ou", 0.15, 0.2)
    assert not (paper.td3 or paper.obs_norm or paper.noise_spread) and paper.n_step == 1
    assert fast.td3 and fast.obs_norm and fast.noise_spread and fast.n_step == 3 and fast.batch_size == 4096
    assert PRESETS["cpu"]().hidden_sizes == (64, 64)


def test_env_config_round_trip(tmp_path):
    """fit(env_config=...) stores the env's config; load_env_config rebuilds it, nested dataclasses included."""
    env_module = pytest.importorskip("warpbiped.env")
    config = env_module.EnvConfig(soil="mid", gait="track", rewards=env_module.RewardWeights(alive=0.5))
    summary = fit(ReachEnv(4), small_config(), tmp_path, total_transitions=40, progress=False, env_config=config)
    assert load_env_config(summary["checkpoint"]) == config


# ---------------------------------------------------------------------------------------------------------------
# Learner options
# ---------------------------------------------------------------------------------------------------------------
def test_learner_options_run_on_cpu(tmp_path):
    """bf16 autocast trains on the CPU; cuda_graph is ignored there."""
    config = small_config(amp_bf16=True, cuda_graph=True, td3=True, updates_per_step=2)
    summary = fit(ReachEnv(4), config, tmp_path, total_transitions=4 * 30, log_every=10)
    assert summary["updates"] == 2 * (30 - 15)  # updates from the 16th env step (64 transitions) on
    state = torch.load(summary["checkpoint"], weights_only=True)
    assert all(torch.isfinite(value).all() for value in state["agent"]["actor"].values())
    rows = [json.loads(line) for line in (tmp_path / "metrics.jsonl").read_text().splitlines()]
    assert rows[-1]["critic_loss"] > 0 and rows[-1]["actor_loss"] is not None


@pytest.mark.cuda
@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs CUDA")
def test_cuda_graph_updates_learn_like_eager_updates():
    """The captured TD3 update (critic only / critic, actor and targets) replays with fresh samples: the
    parameters move, stay finite, and the losses are counted like the eager update's."""
    from warpbiped.train.ddpg import DDPG, Transition

    device = torch.device("cuda:0")
    config = small_config(td3=True, cuda_graph=True, batch_size=64)
    buffer = ReplayBuffer(1024, 2, 1, device)
    normalizer = ObsNormalizer(2, device, True)
    for _ in range(8):
        obs = torch.randn(64, 2, device=device)
        normalizer.update(obs)
        buffer.add(
            Transition(
                obs,
                torch.rand(64, 1, device=device) * 2 - 1,
                obs[:, 0],
                torch.full((64,), 0.9, device=device),
                obs + 0.1,
            )
        )
    losses = {}
    for graphs in (False, True):
        torch.manual_seed(0)
        agent = DDPG(2, 1, dataclasses.replace(config, cuda_graph=graphs), device)
        before = agent.actor.net[0].weight.clone()
        for _ in range(20):
            agent.update(buffer, normalizer)
        totals = agent.stats.take()
        assert totals[1].tolist() == [20, 20, 10]  # counts of critic_loss, q_mean, actor_loss
        assert not torch.equal(before, agent.actor.net[0].weight) and torch.isfinite(agent.actor.net[0].weight).all()
        losses[graphs] = (totals[0, 0] / 20).item()
    assert losses[True] == pytest.approx(losses[False], rel=0.5)


def test_paper_preset_keeps_its_replay_ratio_at_many_worlds():
    from warpbiped.train.ddpg import configure

    one = configure(None, "paper", 1)
    assert (one.batch_size, one.updates_per_step, one.buffer_size) == (64, 1, 10**6) and not one.td3
    many = configure("td3", "paper", 4096)
    assert many.td3 and (many.updates_per_step, many.batch_size, many.buffer_size) == (64, 4096, 4096 * 1024)
    assert many.updates_per_step * many.batch_size / 4096 == 64  # the paper's samples per transition
    assert configure(None, "fast", 4096).td3 and not configure("ddpg", "fast", 4096).td3
    with pytest.raises(ValueError, match="not a DDPG/TD3 preset"):
        configure(None, "nope", 4)


def test_noise_spread_redraws_the_scales_of_ended_episodes():
    from warpbiped.train.ddpg import ExplorationNoise

    config = small_config(noise="gaussian", noise_spread=True, noise_sigma_min=0.01, noise_sigma_max=0.4)
    noise = ExplorationNoise(config, 1000, 1, torch.device("cpu"))
    before = noise.sigma.clone()
    done = torch.arange(1000) % 2 == 0
    noise.reset(done)
    assert torch.equal(noise.sigma[~done], before[~done]) and (noise.sigma[done] != before[done]).all()
    assert noise.sigma.min() >= 0.01 and noise.sigma.max() <= 0.4


def test_progress_is_plain_lines_when_stderr_is_not_a_terminal(tmp_path, capsys):
    fit(ReachEnv(4), small_config(), tmp_path, total_transitions=4 * 20, log_every=10, progress=True)
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 2 and all("\r" not in line for line in lines)
    assert lines[0].startswith("env_step 10 transitions 40 transitions/s ") and lines[1].startswith("env_step 20 ")


def test_format_1_checkpoints_still_give_their_policy(tmp_path):
    """A checkpoint of the layout before the algorithm tag (format 1) loads its policy but cannot be resumed."""
    summary = fit(ReachEnv(4), small_config(td3=True), tmp_path / "run", total_transitions=4 * 5)
    state = torch.load(summary["checkpoint"], weights_only=True)
    old = {key: value for key, value in state.items() if key not in ("algo", "transitions", "wall_s")}
    old_path = tmp_path / "old" / "checkpoints" / "checkpoint_000000000005.pt"
    old_path.parent.mkdir(parents=True)
    torch.save({**old, "format": 1}, old_path)
    obs = torch.randn(9, 2)
    assert torch.equal(load_policy(old_path, "cpu")(obs), load_policy(summary["checkpoint"], "cpu")(obs))
    with pytest.raises(CheckpointError, match="algo"):
        fit(ReachEnv(4), small_config(td3=True), tmp_path / "old", total_transitions=4 * 10, resume=True)


@pytest.mark.parametrize("action_l2", [0.0, 1.0])
def test_action_l2_pulls_saturated_actions_towards_zero(action_l2):
    """With a critic blind to the action (dQ/da = 0), the actor's only gradient is the penalty's 2 λ a: λ = 1
    shrinks the saturated actions, λ = 0 leaves the actor where it is."""
    from warpbiped.train.ddpg import DDPG, Transition

    device = torch.device("cpu")
    torch.manual_seed(0)
    agent = DDPG(2, 1, small_config(action_l2=action_l2, actor_lr=1e-2), device)
    with torch.no_grad():
        agent.actor.net[-1].bias.fill_(2.0)  # μ(s) ≈ tanh(2) = 0.96
        agent.critic.members[0].head[0].weight[:, -1] = 0.0  # the action's column of the critic's second layer
    buffer = ReplayBuffer(256, 2, 1, device)
    obs = torch.randn(256, 2)
    buffer.add(Transition(obs, torch.zeros(256, 1), torch.zeros(256), torch.full((256,), 0.9), obs))
    normalizer = ObsNormalizer(2, device, False)
    before = agent.actor(obs).abs().mean().item()
    for _ in range(20):
        agent.update(buffer, normalizer)
    after = agent.actor(obs).abs().mean().item()
    if action_l2 > 0:
        assert after < before - 0.05
    else:
        assert after == pytest.approx(before, abs=1e-6)
