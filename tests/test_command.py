"""Commanded walking (issue 30): the command and its resampling, the tracking, power and flight terms, the ground
randomisation, `warpbiped eval --command/--ground` and `warpbiped train --task command`."""

import csv
import json

import newton
import numpy as np
import pytest
import torch
from small import SMALL
from test_env_terms import host_measurements

from warpbiped.cli import main
from warpbiped.env import BipedEnv, CommandConfig, EnvConfig, RewardWeights, observation_names
from warpbiped.env.randomization import GroundRanges, draw_grounds
from warpbiped.frontends.evaluate import Condition, conditions, tracking_rms
from warpbiped.kernels.terms import STANCE_WEIGHT_SHARE
from warpbiped.robot import RobotConfig
from warpbiped.soil.ground import GroundConfig
from warpbiped.train.config import apply_overrides

RESAMPLED = CommandConfig(observed=True, speed_range=(-1.0, 1.0), resample_s=0.04)
"""A command observed and redrawn every second control step."""


def commands_over(env, steps, seed):
    """``info["command_m_s"]`` after ``reset(seed=seed)`` and after each of ``steps`` zero-action steps,
    ``(step + 1, world)``. Each observation's last column must be it, and each step's error v_x - v_cmd must be
    against the command observed before the step (the ``forward`` term, weight 1, is v_x)."""
    obs, info = env.reset(seed=seed)
    seen = []
    for step in range(steps + 1):
        if step:
            obs, *_, info = env.step(torch.zeros(env.num_worlds, 7))
            error = info["reward_terms"]["forward"] - seen[-1]
            torch.testing.assert_close(info["command_error_m_s"], error, rtol=1e-5, atol=1e-6)
        torch.testing.assert_close(obs[:, -1], info["command_m_s"], rtol=0, atol=0)
        seen.append(info["command_m_s"].clone())
    return torch.stack(seen)


def test_the_command_is_resampled_within_an_episode_and_repeats_under_a_seed():
    config = EnvConfig(terrain=SMALL, command=RESAMPLED, seed=3)
    assert observation_names(config)[-1] == "command" and config.obs_dim == EnvConfig().obs_dim + 1
    env = BipedEnv(2, "cpu", config)
    seen = commands_over(env, 3, seed=3)  # draws 0, 0, 1, 1 (one per two control steps)
    assert torch.equal(seen[0], seen[1]) and torch.equal(seen[2], seen[3])
    assert (seen[0] != seen[2]).all() and seen[0, 0] != seen[0, 1]  # a draw per world
    assert (seen.abs() <= 1.0).all() and len(set(seen.flatten().tolist())) == 4
    env.reset()  # the next episode draws anew
    assert (env.info["command_m_s"] != seen[0]).all()
    assert torch.equal(commands_over(env, 3, seed=3), seen)  # the same seed restarts the same draws
    assert (commands_over(env, 0, seed=4)[0] != seen[0]).all()
    # the command's draws leave the reset draws alone: the study's first observation is unchanged
    study = BipedEnv(2, "cpu", EnvConfig(terrain=SMALL, seed=3))
    assert torch.equal(study.reset()[0], env.reset(seed=3)[0][:, :-1])


def test_tracking_and_power_terms_are_their_closed_forms_of_the_state():
    weights = RewardWeights(forward=0.0, lateral=0.0, vertical=0.0, tracking=2.0, power=3.0)
    command = CommandConfig(speed_range=(0.5, 1.0), sigma=1.0)  # exp(-(v - v_cmd)^2) well inside (0, 1)
    env = BipedEnv(2, "cpu", EnvConfig(terrain=SMALL, command=command, rewards=weights, seed=1))
    env.reset()
    env.step(torch.full((2, 7), 0.3))
    v_cmd = env.info["command_m_s"].numpy().copy()  # in force over the next step
    com_prev = env.episodes.com_prev.numpy().copy()
    _, reward, _, _, info = env.step(torch.full((2, 7), -0.2))
    for world in range(2):
        v = (host_measurements(env, world)["com"][0] - com_prev[world, 0]) / env.control_dt
        tracking = np.exp(-((v - v_cmd[world]) ** 2) / command.sigma**2)
        assert 0.3 < tracking < 0.99
        assert info["reward_terms"]["tracking"][world].item() == pytest.approx(2.0 * tracking, rel=1e-4)
        assert info["command_error_m_s"][world].item() == pytest.approx(v - v_cmd[world], rel=1e-4, abs=1e-6)
        power = info["joint_power_w"][world].sum().item()
        assert power > 1.0
        cost = power / (RobotConfig().weight * max(v_cmd[world], 0.5))
        assert info["reward_terms"]["power"][world].item() == pytest.approx(-3.0 * cost, rel=1e-4)
    torch.testing.assert_close(info["reward_terms"]["tracking"] + info["reward_terms"]["power"], reward)


def test_the_flight_term_fires_when_neither_foot_is_in_stance_and_the_airborne_share_when_neither_is_loaded():
    """Standing, each sole bears about half the weight: no flight, never airborne; lifted 30 cm, neither: flight,
    airborne in every physics step of the control step."""
    rewards = RewardWeights(flight=2.0, airborne=3.0)
    env = BipedEnv(1, "cpu", EnvConfig(terrain=SMALL, gait="stand", rewards=rewards))
    env.reset()
    for _ in range(5):
        _, _, _, _, info = env.step(torch.zeros(1, 7))
    stance = STANCE_WEIGHT_SHARE * env.robot.weight
    assert (info["foot_force_n"] > stance).all() and info["reward_terms"]["flight"].item() == 0.0
    assert info["airborne_share"].item() == 0.0 and info["reward_terms"]["airborne"].item() == 0.0
    s = env.state_0
    q = s.joint_q.numpy().copy()
    q[env._root_z.numpy()] += 0.3  # lift the robot 30 cm: both soles off the soil
    s.joint_q.assign(q)
    newton.eval_fk(env.model, s.joint_q, s.joint_qd, s)
    _, _, terminated, _, info = env.step(torch.zeros(1, 7))
    assert not terminated.item() and (info["foot_force_n"] == 0.0).all()
    assert info["reward_terms"]["flight"].item() == -2.0 and info["airborne_share"].item() == pytest.approx(1.0)
    assert info["reward_terms"]["airborne"].item() == pytest.approx(-3.0)


def test_on_rigid_ground_the_airborne_share_is_the_flight_rule_by_sole_height():
    """Rigid ground has no soil forces: standing (soles within ``FOOT_CONTACT_HEIGHT``), never airborne; lifted 30 cm,
    airborne, and the ``airborne`` term with it."""
    rewards = RewardWeights(flight=2.0, airborne=3.0)
    env = BipedEnv(1, "cpu", EnvConfig(soil="rigid", gait="stand", rewards=rewards))
    env.reset()
    for _ in range(5):
        _, _, _, _, info = env.step(torch.zeros(1, 7))
    assert info["airborne_share"].item() == 0.0 and info["reward_terms"]["airborne"].item() == 0.0
    s = env.state_0
    q = s.joint_q.numpy().copy()
    q[env._root_z.numpy()] += 0.3
    s.joint_q.assign(q)
    newton.eval_fk(env.model, s.joint_q, s.joint_qd, s)
    _, _, terminated, _, info = env.step(torch.zeros(1, 7))
    assert not terminated.item() and info["airborne_share"].item() == 1.0
    assert info["reward_terms"]["flight"].item() == -2.0 and info["reward_terms"]["airborne"].item() == -3.0


def test_the_ground_draw_covers_its_ranges_and_repeats():
    ranges = GroundRanges(
        enabled=True, shares=(0.2, 0.3, 0.5), slope_deg=(-6.0, 10.0), amplitude=(0.01, 0.03), wavelength=(0.4, 1.6)
    )
    grounds = draw_grounds(ranges, 200, seed=5)
    kinds = [g.kind for g in grounds]
    assert (kinds.count("flat"), kinds.count("slope"), kinds.count("rough")) == (40, 60, 100)
    assert kinds[:40] != ["flat"] * 40  # the kinds are spread over the worlds
    for name, kind, (low, high) in (
        ("slope_deg", "slope", ranges.slope_deg),
        ("amplitude", "rough", ranges.amplitude),
        ("wavelength", "rough", ranges.wavelength),
    ):
        values = np.array([getattr(g, name) for g in grounds if g.kind == kind])
        span = high - low
        assert low <= values.min() < low + 0.1 * span and high - 0.1 * span < values.max() <= high, name
    assert draw_grounds(ranges, 200, seed=5) == grounds and draw_grounds(ranges, 200, seed=6) != grounds

    env = BipedEnv(3, "cpu", EnvConfig(terrain=SMALL, ground_ranges=GroundRanges(enabled=True), seed=2))
    assert env.ground.configs == list(draw_grounds(GroundRanges(enabled=True), 3, seed=2))
    assert sorted(g.kind for g in env.ground.configs) == ["flat", "rough", "slope"]  # shares 0.2, 0.4, 0.4

    changed = apply_overrides({"env": EnvConfig()}, ["env.ground_ranges.slope_deg=-5,5"])["env"]
    assert changed.ground_ranges.slope_deg == (-5.0, 5.0)
    with pytest.raises(ValueError, match=r"slope_deg=\(-50.0, 5.0\).*45"):
        apply_overrides({"env": EnvConfig()}, ["env.ground_ranges.slope_deg=-50,5"])
    with pytest.raises(ValueError, match="slope_deg.*45"):
        GroundRanges(slope_deg=(0.0, 45.0))
    with pytest.raises(ValueError, match="shares"):
        GroundRanges(shares=(0.5, 0.5, 0.5))
    with pytest.raises(ValueError, match="amplitude"):
        GroundRanges(amplitude=(-0.01, 0.02))
    with pytest.raises(ValueError, match="ground_ranges.enabled"):
        EnvConfig(soil="rigid", ground_ranges=GroundRanges(enabled=True))


def test_bad_commands_raise_naming_the_value():
    with pytest.raises(ValueError, match=r"speed_range=\(0.0, 3.5\)"):
        CommandConfig(speed_range=(0.0, 3.5))
    with pytest.raises(ValueError, match=r"speed_range=\(1.0, 0.0\)"):
        CommandConfig(speed_range=(1.0, 0.0))
    with pytest.raises(ValueError, match="sigma=0.0"):
        CommandConfig(sigma=0.0)
    with pytest.raises(ValueError, match="sigma=-0.5"):
        apply_overrides({"env": EnvConfig()}, ["env.command.sigma=-0.5"])
    with pytest.raises(ValueError, match="resample_s=0.01"):
        EnvConfig(command=CommandConfig(resample_s=0.01))


def test_tracking_rms_of_known_errors():
    """Steps of 0.5 s: 2 s settle (4 steps), windows of 1 s (2 steps)."""
    error = np.zeros((10, 2))
    error[:4, 0] = 9.0  # settling: left out
    error[4:, 0] = [0.5, 1.5, -3.0, -3.0, 2.0, 0.0]  # window means 1, -3, 1
    error[:, 1] = 1.0
    alive = np.ones((10, 2), bool)
    alive[5:, 1] = False  # 5 steps: no whole window after the settling
    rms = tracking_rms(error, alive, 0.5)
    assert rms[0] == pytest.approx(np.sqrt(11.0 / 3.0)) and np.isnan(rms[1])


SHORT = ["eval", "--controller", "reference", "--episodes", "1", "--seconds", "0.04", "--device", "cpu"]


def test_conditions_are_every_soil_ground_and_command():
    evaluated = conditions(["soft", "mid"], ["flat", "random"], [0.3, -0.5])
    assert [c.name for c in evaluated[:4]] == [
        "soft/flat/command=0.3",
        "soft/flat/command=-0.5",
        "soft/random/command=0.3",
        "soft/random/command=-0.5",
    ]
    assert len(evaluated) == 8 and evaluated[4].name == "mid/flat/command=0.3"
    assert [c.name for c in conditions(["soft", "rigid"])] == ["soft", "rigid"]  # a soil's name alone, as before
    base = EnvConfig(ground=GroundConfig("slope", slope_deg=3.0), seed=7)
    flat, random = (c.env_config(base) for c in evaluated[1:3])
    assert (flat.soil, flat.ground, flat.ground_ranges.enabled) == ("soft", GroundConfig(), False)
    assert flat.command.speed_range == (-0.5, -0.5) and random.ground_ranges.enabled
    rough = Condition("mid", "rough:0.02:0.8").env_config(base)
    assert rough.ground == GroundConfig("rough", amplitude=0.02, wavelength=0.8, seed=7)
    assert Condition("mid").env_config(base).ground == base.ground  # no ground given: the env's


def test_eval_gives_one_block_per_condition(tmp_path, capsys):
    out = tmp_path / "eval"
    args = SHORT + ["--soil", "soft", "--ground", "flat", "slope:4", "--command", "0.6", "--out", str(out)]
    assert main(args) == 0
    table = capsys.readouterr().out
    result = json.loads((out / "metrics.json").read_text())
    names = ["soft/flat/command=0.6", "soft/slope:4/command=0.6"]
    assert list(result["soils"]) == names and result["grounds"] == ["flat", "slope:4"]
    for name, ground in zip(names, ("flat", "slope:4")):
        block = result["soils"][name]
        assert block["condition"] == {"soil": "soft", "ground": ground, "command": 0.6} and block["episodes"] == 1
        assert block["gait"]["command_m_s"]["median"] == pytest.approx(0.6)
        assert block["gait"]["tracking_rms_m_s"]["episodes"] == 0  # 0.04 s: no second after the first 2 s
        assert (out / name / "distances.png").is_file() and name in table
    assert "tracking RMS" in table
    with open(out / "episodes.csv") as file:
        rows = list(csv.DictReader(file))
    assert [row["condition"] for row in rows] == names and [row["ground"] for row in rows] == ["flat", "slope"]
    assert (rows[0]["slope_deg"], rows[1]["slope_deg"]) == ("", "4.0")
    assert float(rows[1]["command_m_s"]) == pytest.approx(0.6) and rows[1]["tracking_rms_m_s"] == ""


@pytest.mark.parametrize(
    "flags, named",
    [
        (["--command", "0.5", "3.5"], "--command: command speed_range=(3.5, 3.5)"),
        (["--ground", "slope:50"], "--ground: ground='slope:50'"),
        (["--ground", "bumpy"], "--ground: ground='bumpy'"),
        (["--ground", "rough:0.02"], "--ground: ground='rough:0.02'"),
        (["--ground", "slope:x"], "--ground: ground='slope:x'"),
        (["--soil", "rigid", "--ground", "random"], "--ground random:"),
    ],
)
def test_eval_bad_command_or_ground_exits_2(tmp_path, capsys, flags, named):
    assert main(SHORT + flags + ["--out", str(tmp_path / "never")]) == 2
    assert f"warpbiped: error: {named}" in capsys.readouterr().err
    assert not (tmp_path / "never" / "metrics.json").exists()


def test_train_command_task_observes_the_command_and_logs_the_tracking_error(tmp_path, capsys, one_torch_thread):
    run = tmp_path / "run"
    args = ["train", "--device", "cpu", "--num-worlds", "2", "--total-steps", "40", "--algo", "ppo", "--out", str(run)]
    assert main([*args, "--task", "command", "--set", "train.log_every=10", "--set", "env.rewards.flight=2"]) == 0
    env = json.loads((run / "config.json").read_text())["env"]
    assert env["command"]["observed"] is True and env["rewards"]["flight"] == 2.0  # --set after the task
    assert env["pushes"]["curriculum_step"] == 0.25
    assert (env["rewards"]["forward"], env["rewards"]["tracking"], env["rewards"]["lateral"]) == (0.0, 1.0, 1.0)
    rows = [json.loads(line) for line in (run / "metrics.jsonl").read_text().splitlines()]
    train = [row for row in rows if row["row"] == "train"]
    assert train and all(0.0 <= row["tracking_error_m_s"] < 3.0 for row in train)
    assert all(row["reward/tracking"] > 0.0 for row in train)
    capsys.readouterr()


def test_a_command_step_takes_effect_at_the_next_control_step():
    config = EnvConfig(terrain=SMALL, gait="stand", command=CommandConfig(observed=True, speed_range=(0.5, 0.5)))
    env = BipedEnv(2, "cpu", config)
    env.reset()
    _, _, _, _, info = env.step(torch.zeros(2, 7))
    assert torch.equal(info["command_m_s"], torch.full((2,), 0.5))
    env.set_command_range(1.5, 1.5)
    obs, _, _, _, info = env.step(torch.zeros(2, 7))
    assert torch.equal(info["command_m_s"], torch.full((2,), 1.5)) and env.config.command.speed_range == (1.5, 1.5)
    assert torch.equal(obs[:, observation_names(env.config).index("command")], torch.full((2,), 1.5))
    with pytest.raises(ValueError, match="speed_range"):
        env.set_command_range(1.0, 4.0)
