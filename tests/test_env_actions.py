"""Action modes (torque, position, residual), the joint reference and the observed gait phase."""

import dataclasses
import math

import numpy as np
import pytest
import torch
from small import SMALL

from warpbiped.env import BipedEnv, EnvConfig, observation_names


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
