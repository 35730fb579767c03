"""Action modes (torque, position, residual), the joint reference and the observed gait phase."""

import dataclasses
import math

import numpy as np
import pytest
import torch
from small import SMALL

from warpbiped.env import BipedEnv, CommandConfig, EnvConfig, observation_names
from warpbiped.robot.gait import GaitConfig, GaitReference


def make_env(num_worlds=1, **changes):
    base = EnvConfig(terrain=SMALL, reset_noise_rad=0.0)
    return BipedEnv(num_worlds, "cpu", dataclasses.replace(base, **changes))


def joint_angles(env):
    return env.state_0.joint_q.numpy()[env.indices.joint_coords]


def run(env, action, steps):
    env.reset()
    actions = torch.as_tensor(action, dtype=torch.float32).expand(env.num_worlds, 7)
    q = []
    for _ in range(steps):
        _, _, terminated, _, _ = env.step(actions)
        assert not terminated.any()
        q.append(joint_angles(env).copy())
    return np.array(q)


def test_position_mode_with_zero_actions_holds_the_standing_pose():
    q = run(make_env(action="position", reference="stand"), np.zeros(7), 50)
    assert np.abs(q).max() < 0.05  # 1 s on soft soil: every joint within 3 degrees of the pose
    # zero position offsets make the same torques as the residual PD with zero residual torques
    matched = 15  # control steps compared one by one
    residual_q = run(make_env(action="residual", reference="stand"), np.zeros(7), matched)
    np.testing.assert_array_equal(q[:matched], residual_q)


def test_position_action_offsets_the_joint_target_by_the_action_scale():
    action = np.zeros(7)
    action[0] = 0.4  # the torso joint
    q = run(make_env(action="position", reference="stand", action_scale=0.5), action, 25)
    assert q[-1, 0, 0] == pytest.approx(0.4 * 0.5, abs=0.02)  # the PD's gravity offset is a few mrad
    assert np.abs(q[-1, 0, 1:]).max() < 0.05


def test_gait_phase_is_observed():
    env = make_env(action="residual", reference="gait")
    names = observation_names(env.config)
    assert names[-2:] == ["gait_phase_sin", "gait_phase_cos"] and env.obs_dim == 32
    obs, _ = env.reset()
    period = env.config.gait_config.period
    for step in range(1, 6):
        obs, *_ = env.step(torch.zeros(1, 7))
        t = step * env.control_dt + env.episodes.gait_offset.numpy()[0]
        assert obs[0, -2].item() == pytest.approx(math.sin(2 * math.pi * t / period), abs=1e-5)
        assert obs[0, -1].item() == pytest.approx(math.cos(2 * math.pi * t / period), abs=1e-5)
    assert "gait_phase_sin" not in observation_names(EnvConfig(action="residual", reference="stand"))


@pytest.mark.parametrize("command, rate", [(1.0, 2.0), (0.1, 0.5)])
def test_the_gait_cadence_follows_the_command(command, rate):
    """With ``follows_command`` the gait clock runs at r = max(v_cmd, min_speed) / v (v = 0.5 m/s, min_speed 0.25):
    a reset starts the root at r v and the joints at r qd_gait; the observed phase and the joint-rate reference
    r qd_gait(t_g) follow the clock t_g = t_0 + r t."""
    gait = GaitConfig(follows_command=True)
    env = make_env(
        action="residual", reference="gait", gait_config=gait, command=CommandConfig(speed_range=(command, command))
    )
    assert gait.clock_rate(command) == pytest.approx(rate)
    env.reset()
    t0 = float(env.episodes.gait_offset.numpy()[0])
    root_speed = env.state_0.joint_qd.numpy()[env.indices.root_dofs[0, 0]]
    assert root_speed == pytest.approx(rate * gait.speed, rel=1e-5)
    reference = GaitReference(gait)
    steps, dt = 5, env.control_dt
    for _ in range(steps):
        obs, *_ = env.step(torch.zeros(1, 7))
    phase = 2 * math.pi * (t0 + rate * steps * dt) / gait.period
    assert obs[0, -2].item() == pytest.approx(math.sin(phase), abs=1e-4)
    assert obs[0, -1].item() == pytest.approx(math.cos(phase), abs=1e-4)
    last_physics_step = t0 + rate * (steps * dt - env.config.physics_dt)
    expected = rate * reference.velocities(torch.tensor([last_physics_step], dtype=torch.float64))[0].numpy()
    np.testing.assert_allclose(env.buffers.qd_ref.numpy()[0], expected, atol=0.02 * np.abs(expected).max())


def test_a_limited_gait_acceleration_starts_slow_and_ramps_the_clock_to_the_command():
    """acceleration a = 1 m/s², command 1.5 m/s: the episode starts at min_speed (r_0 = 0.5, root at 0.25 m/s), the
    rate then grows by a dt / v = 0.04 per control step, r_k = 0.5 + 0.04 k, and the clock integrates it; the
    target r = 3 caps it."""
    gait = GaitConfig(follows_command=True, acceleration=1.0)
    env = make_env(action="residual", reference="gait", gait_config=gait, command=CommandConfig(speed_range=(1.5, 1.5)))
    env.reset()
    t0 = float(env.episodes.gait_offset.numpy()[0])
    assert env.episodes.gait_rate.numpy()[0] == pytest.approx(0.5)
    assert env.state_0.joint_qd.numpy()[env.indices.root_dofs[0, 0]] == pytest.approx(0.25, rel=1e-5)
    dt, steps = env.control_dt, 5
    for _ in range(steps):
        env.step(torch.zeros(1, 7))
    assert env.episodes.gait_rate.numpy()[0] == pytest.approx(0.5 + 0.04 * steps, rel=1e-5)
    clock = (t0 + dt * sum(0.5 + 0.04 * k for k in range(steps))) % gait.period
    assert env.episodes.gait_clock.numpy()[0] == pytest.approx(clock, abs=1e-5)
    for _ in range(70):  # 0.5 + 0.04 * 75 > 3
        env.step(torch.zeros(1, 7))
    assert env.episodes.gait_rate.numpy()[0] == pytest.approx(3.0, rel=1e-6)
    with pytest.raises(ValueError, match="gait acceleration=-1.0 must be finite and >= 0"):
        GaitConfig(acceleration=-1.0)


def clock_scale(a: float, slow_reach: float, reverse: tuple[float, float]) -> float:
    """The clock's rate over r for clock_action 0.4 and a clamped a_c = a: 1 + 0.4 a above 0; below, with
    c = max(0.4, slow_reach) and the reverse band (w, rho), 1 + c a / (1 - w) down to a = w - 1, then the line from
    there to -rho at a = -1."""
    if a > 0.0:
        return 1.0 + 0.4 * a
    c, (w, rho) = max(0.4, slow_reach), reverse
    if a >= w - 1.0:
        return 1.0 + c * a / (1.0 - w)
    return float(np.interp(a, [-1.0, w - 1.0], [-rho, 1.0 - c]))


@pytest.mark.parametrize(
    "clock, slow_reach, reverse",
    [
        (1.0, 0.0, (0.0, 0.0)),
        (-0.5, 0.0, (0.0, 0.0)),
        (3.0, 0.0, (0.0, 0.0)),
        (-0.5, 0.8, (0.0, 0.0)),
        (0.5, 0.8, (0.0, 0.0)),
        (-1.0, 1.5, (0.0, 0.0)),
        (-0.5, 1.0, (0.1, 0.9)),
        (-0.95, 1.0, (0.1, 0.9)),
        (-1.0, 0.8, (0.2, 0.5)),
    ],
)
def test_the_clock_action_scales_the_gait_clock_for_its_control_step(clock, slow_reach, reverse):
    """clock_action c = 0.4, the last action a_c (clamped to [-1, 1]): over each control step the clock runs at
    r s(a_c) (:func:`clock_scale`; r = 1, no command following), so after k steps t_g = t_0 + k s dt modulo the
    period (backwards for s < 0), and the joint-rate reference is r s qd_gait(t_g); the joints' actions stay one
    column each."""
    env = make_env(
        action="residual", reference="gait", clock_action=0.4, clock_slow_reach=slow_reach, clock_reverse=reverse
    )
    assert env.action_dim == 8 and env.config.action_names[-1] == "gait_clock"
    env.reset()
    t0 = float(env.episodes.gait_offset.numpy()[0])
    scale = clock_scale(max(-1.0, min(1.0, clock)), slow_reach, reverse)
    actions = torch.zeros(1, 8)
    actions[0, -1] = clock
    steps, dt = 4, env.control_dt
    for _ in range(steps):
        env.step(actions)
    period = env.config.gait_config.period
    assert env.episodes.gait_clock.numpy()[0] == pytest.approx((t0 + steps * scale * dt) % period, abs=1e-5)
    last_physics_step = t0 + scale * (steps * dt - env.config.physics_dt)
    reference = GaitReference(env.config.gait_config)
    expected = scale * reference.velocities(torch.tensor([last_physics_step], dtype=torch.float64))[0].numpy()
    np.testing.assert_allclose(env.buffers.qd_ref.numpy()[0], expected, atol=0.02 * np.abs(expected).max())
    assert not env.step(torch.zeros(1, 8))[-1]["bad_action"].any()
    actions[0, -1] = float("nan")
    assert env.step(actions)[-1]["bad_action"].all()


def test_a_clock_running_backwards_wraps_into_the_period():
    """clock_slow_reach 1.5 and a_c = -1: the clock runs at r (1 - 1.5) = -r / 2, so from t_g = 1 ms one control step
    takes it past 0 to period + 1 ms - dt / 2, inside [0, period)."""
    env = make_env(action="residual", reference="gait", clock_action=0.4, clock_slow_reach=1.5)
    env.reset()
    env.episodes.gait_clock.fill_(0.001)
    actions = torch.zeros(1, 8)
    actions[0, -1] = -1.0
    env.step(actions)
    period = env.config.gait_config.period
    clock = float(env.episodes.gait_clock.numpy()[0])
    assert 0.0 <= clock < period
    assert clock == pytest.approx(period + 0.001 - 0.5 * env.control_dt, abs=1e-5)


@pytest.mark.parametrize(
    "changes, message",
    [
        (dict(clock_action=1.0), "clock_action=1.0 must be in"),
        (dict(clock_action=-0.1), "clock_action=-0.1 must be in"),
        (dict(clock_action=0.3, action="torque", reference="none"), "clock_action=0.3 needs the gait reference"),
        (dict(clock_action=0.3, gait="residual", clock_slow_reach=2.0), "clock_slow_reach=2.0 must be in"),
        (dict(clock_action=0.3, gait="residual", clock_slow_reach=-0.2), "clock_slow_reach=-0.2 must be in"),
        (dict(gait="residual", clock_slow_reach=0.5), "clock_slow_reach=0.5 needs a clock action"),
        (dict(clock_action=0.3, gait="residual", clock_reverse=(1.0, 0.5)), r"clock_reverse=\(1.0, 0.5\) must be"),
        (dict(clock_action=0.3, gait="residual", clock_reverse=(0.1, 1.5)), r"clock_reverse=\(0.1, 1.5\) must be"),
        (dict(clock_action=0.3, gait="residual", clock_reverse=(0.0, 0.5)), "reverses the clock in no band"),
        (dict(gait="residual", clock_reverse=(0.1, 0.5)), "needs a clock action"),
        (
            dict(clock_action=0.3, gait="residual", clock_slow_reach=1.5, clock_reverse=(0.1, 0.5)),
            "clock_slow_reach=1.5",
        ),
    ],
)
def test_a_bad_clock_action_raises_naming_the_value(changes, message):
    with pytest.raises(ValueError, match=message):
        EnvConfig(**changes)


def test_a_cadence_past_the_motors_no_load_speed_raises_naming_the_command():
    config = EnvConfig(
        gait="residual", gait_config=GaitConfig(follows_command=True), command=CommandConfig(speed_range=(0.0, 3.0))
    )
    with pytest.raises(ValueError, match="left_hip joint = 35.2 rad/s .* at the command 3 m/s"):
        BipedEnv(1, "cpu", dataclasses.replace(config, terrain=SMALL))
    with pytest.raises(ValueError, match="min_speed=0.0"):
        GaitConfig(min_speed=0.0)


def test_the_fastest_clock_action_counts_in_the_cadence_check():
    """At 2 m/s the reference's hips turn at up to 26 rad/s (35.2 available); a clock action of reach 0.5 makes
    that 1.5 times as fast, 39 rad/s; its slowing reach asks nothing of the motors."""
    config = EnvConfig(
        gait="residual",
        gait_config=GaitConfig(follows_command=True),
        command=CommandConfig(speed_range=(0.0, 2.0)),
        terrain=SMALL,
    )
    BipedEnv(1, "cpu", config)
    message = r"left_hip joint = 35.2 rad/s .* at the command 2 m/s with the clock action.*, 38.8 rad/s"
    with pytest.raises(ValueError, match=message):
        BipedEnv(1, "cpu", dataclasses.replace(config, clock_action=0.5))
    BipedEnv(1, "cpu", dataclasses.replace(config, clock_action=0.2, clock_slow_reach=0.9))  # slowing: no check


def test_gait_shorthands_and_bad_action_modes():
    assert (EnvConfig(gait="off").action, EnvConfig(gait="off").reference) == ("torque", "none")
    assert (EnvConfig(gait="track").action, EnvConfig(gait="track").reference) == ("torque", "gait")
    assert (EnvConfig(gait="residual").action, EnvConfig(gait="residual").reference) == ("residual", "gait")
    assert (EnvConfig(gait="stand").action, EnvConfig(gait="stand").reference) == ("residual", "stand")
    assert dataclasses.replace(EnvConfig(gait="stand"), seed=3).reference == "stand"
    with pytest.raises(ValueError, match="gait='walk'"):
        EnvConfig(gait="walk")
    with pytest.raises(ValueError, match="action='position' needs a reference"):
        EnvConfig(action="position")
    with pytest.raises(ValueError, match="action='velocity'"):
        EnvConfig(action="velocity")
    with pytest.raises(ValueError, match="action_scale"):
        EnvConfig(action="position", reference="stand", action_scale=-1.0)
