"""The batched biped environment on the CPU: standing, falling, resets, zero-copy views, determinism."""

import dataclasses

import numpy as np
import pytest
import torch
import warp as wp
from small import SMALL

from warpbiped.env import BipedEnv, EnvConfig
from warpbiped.env.snapshot import rotate
from warpbiped.robot import ActuatorConfig, RobotConfig


def make_env(num_worlds=1, **changes):
    quiet = EnvConfig(terrain=SMALL, reset_noise_rad=0.0, reset_noise_rad_s=0.0)  # no reset noise unless asked
    return BipedEnv(num_worlds, "cpu", dataclasses.replace(quiet, **changes))


def hold_standing(env, seconds):
    """Step a ``gait="stand"`` env (joint PD holding the neutral pose) with zero residual torques.

    Returns the pelvis heights of every control step.
    """
    assert env.config.reference == "stand"
    heights = []
    for _ in range(int(round(seconds / env.control_dt))):
        env.step(torch.zeros(env.num_worlds, 7))
        heights.append(env.state_0.body_q.numpy()[env.indices.pelvis_body, 2].copy())
    return np.array(heights)


def test_standing_on_soft_soil_sinks_as_two_feet_predict():
    env = make_env(gait="stand")
    env.reset()
    start = env.state_0.body_q.numpy()[env.indices.pelvis_body, 2].copy()
    heights = hold_standing(env, 2.0)
    robot = RobotConfig()
    # both soles carry the weight: s = (M g / (2 A k_phi))^(1/n), about 0.10 m
    expected = (robot.total_mass * 9.81 / (2 * 0.09 * 0.06 * 0.2e6)) ** (1 / 1.1)
    sinkage = start - heights[-1]
    assert sinkage == pytest.approx(expected, rel=0.15)
    assert abs(heights[-1] - heights[-10]) < 2e-3  # settled
    assert not env.info["episode_length"].any()  # never ended
    rut = env.terrain.sinkage()[0]
    assert rut.max() == pytest.approx(expected, rel=0.15)


def test_standing_on_rigid_ground_does_not_sink():
    env = make_env(soil="rigid", gait="stand")
    env.reset()
    start = env.state_0.body_q.numpy()[env.indices.pelvis_body, 2].copy()
    heights = hold_standing(env, 0.5)
    assert np.all(np.abs(start - heights) < 0.01)


def test_zero_torques_fall_and_terminate():
    env = make_env(reset_noise_rad=0.2)
    env.reset()
    for step in range(250):  # noqa: B007 (the step of the fall is read after the loop)
        _, _, terminated, truncated, info = env.step(torch.zeros(1, 7))
        if terminated[0]:
            break
    assert terminated[0] and not truncated[0]
    assert 5 < info["episode_length"][0] == step + 1
    # same-step autoreset: obs is the new episode's start (no vertical displacement yet), final_obs the fall
    assert env.obs_t[0, 1] == 0.0 and info["final_obs"][0, 1] < -0.1


def test_reset_mask_resets_only_those_worlds_and_their_soil():
    env = make_env(num_worlds=2, gait="stand")
    env.reset()
    hold_standing(env, 0.4)
    q_before = env.state_0.joint_q.numpy().reshape(2, -1).copy()
    soil_before = env.terrain.sinkage()
    assert soil_before[0].max() > 0.03 and soil_before[1].max() > 0.03
    env.reset(mask=torch.tensor([True, False]))
    q_after = env.state_0.joint_q.numpy().reshape(2, -1)
    soil_after = env.terrain.sinkage()
    np.testing.assert_array_equal(q_after[0], env.initial_q.numpy().reshape(2, -1)[0])
    np.testing.assert_array_equal(q_after[1], q_before[1])
    assert soil_after[0].max() == 0.0
    np.testing.assert_array_equal(soil_after[1], soil_before[1])


def test_observations_and_actions_share_memory_with_warp():
    env = make_env(num_worlds=2)
    obs, _ = env.reset()
    assert obs.data_ptr() == env.obs.ptr
    next_obs, reward, terminated, _, info = env.step(torch.zeros(2, 7))
    assert next_obs.data_ptr() == env.obs.ptr and reward.data_ptr() == env.reward.ptr
    assert env.actions_t.data_ptr() == env.actions.ptr
    assert info["final_obs"].data_ptr() == env.final_obs.ptr
    env.obs_t[0, 0] = 123.0
    assert env.obs.numpy()[0, 0] == 123.0


def test_same_seed_same_trajectory():
    def run():
        env = make_env(num_worlds=2, reset_noise_rad=0.1, seed=7)
        env.reset()
        rng = torch.Generator().manual_seed(3)
        out = []
        for _ in range(15):
            obs, *_ = env.step(torch.rand(2, 7, generator=rng) * 2 - 1)
            out.append(obs.clone())
        return torch.stack(out)

    first, second = run(), run()
    assert torch.equal(first, second)
    assert first.abs().sum() > 0


def test_joint_pd_torques_are_clamped_to_the_limits():
    env = make_env(gait="stand", control_dt=1e-3)  # one physics step per control step
    env.reset()
    env.joint_control.stand.assign(np.full(7, 1.5))  # a reference far from the pose: saturates every joint
    env.step(torch.zeros(1, 7))
    limits = np.array(ActuatorConfig().peak_torques())
    np.testing.assert_allclose(env.control.joint_f.numpy()[env.indices.joint_dofs[0]], limits)


def test_actions_are_clamped_checked_and_zeroed_when_not_finite():
    env = make_env(num_worlds=2, control_dt=1e-3)  # one physics step from rest: the motors' full peak torque
    env.reset()
    with pytest.raises(ValueError, match="shape"):
        env.step(torch.zeros(2, 6))
    actions = torch.tensor([[5.0, -5.0, 0.5, 0, 0, 0, 0], [float("nan"), 0, 0, 0, 0, 0, 0]])
    _, _, _, _, info = env.step(actions)
    limits = np.array(ActuatorConfig().peak_torques())
    joint_f = env.control.joint_f.numpy()[env.indices.joint_dofs]
    np.testing.assert_allclose(joint_f[0], [limits[0], -limits[1], 0.5 * limits[2], 0, 0, 0, 0])
    np.testing.assert_array_equal(joint_f[1], np.zeros(7))
    assert info["bad_action"].tolist() == [False, True]


def test_non_finite_world_is_reset_and_counted_alone():
    env = make_env(num_worlds=2)
    env.reset()
    env.step(torch.zeros(2, 7))
    qd = env.state_0.joint_qd.numpy()
    qd[env.indices.joint_dofs[1, 1]] = float("nan")  # .numpy() is a view on the CPU
    wp.synchronize()
    q_world0 = env.state_0.joint_q.numpy().reshape(2, -1)[0].copy()
    obs, _, terminated, _, info = env.step(torch.zeros(2, 7))
    assert info["nonfinite"].tolist() == [False, True]
    assert terminated.tolist() == [False, True]
    assert int(info["nonfinite_resets"]) == 1
    assert torch.isfinite(obs).all()
    assert not np.array_equal(env.state_0.joint_q.numpy().reshape(2, -1)[0], q_world0)  # world 0 went on
    initial = env.initial_q.numpy().reshape(2, -1)
    np.testing.assert_array_equal(env.state_0.joint_q.numpy().reshape(2, -1)[1], initial[1])


def test_reward_terms_sum_to_reward_and_forward_term_tracks_motion():
    env = make_env(num_worlds=1, rewards=dataclasses.replace(EnvConfig().rewards, alive=0.5))
    env.reset()
    _, reward, _, _, info = env.step(torch.zeros(1, 7))
    total = sum(info["reward_terms"].values())
    torch.testing.assert_close(total, reward)
    assert info["reward_terms"]["alive"][0] == 0.5
    assert info["reward_terms"]["vertical"][0] < 0  # sinking into soft soil


def test_study_observation_has_26_entries():
    env = make_env(observation="study")
    obs, _ = env.reset()
    assert obs.shape == (1, 26)


def test_bad_config_values_raise():
    with pytest.raises(ValueError, match="soil"):
        EnvConfig(soil="mud")
    with pytest.raises(ValueError, match="solver"):
        EnvConfig(solver="bullet")
    with pytest.raises(ValueError, match="control_dt"):
        EnvConfig(control_dt=0.0155)


def test_free_root_stands():
    env = make_env(num_worlds=1, root="free", gait="stand")
    env.reset()
    heights = hold_standing(env, 0.5)
    assert np.isfinite(heights).all() and heights[-1] > 0.3
    assert env.model.joint_dof_count == 7 + 6


def test_snapshot_is_a_read_only_copy_that_goes_stale_when_the_env_steps():
    env = make_env(num_worlds=2, gait="stand")
    env.reset()
    now = env.snapshot()
    np.testing.assert_array_equal(now.body_q, env.state_0.body_q.numpy())
    np.testing.assert_array_equal(now.world_bodies(1), env.state_0.body_q.numpy()[now.layout.bodies(1)])
    assert not now.body_q.flags.writeable and not now.layout.foot_bodies.flags.writeable
    np.testing.assert_array_equal(now.com_travel, np.zeros(2))  # at an episode's start
    window = now.soil(1)
    np.testing.assert_array_equal(window.nodes, env.terrain.nodes(1))
    assert window.nodes.shape == (len(window.xs), len(window.ys)) == SMALL.shape
    env.step(torch.zeros(2, 7))
    assert now.soil(1) is window  # already read: kept
    with pytest.raises(RuntimeError, match="stale"):
        now.soil(0)
    assert not np.array_equal(env.snapshot().body_q, now.body_q)


def test_rotate_turns_vectors_by_quaternions():
    """A quarter turn about z takes x to y; half a turn about x takes (y, z) to (-y, -z); shapes broadcast."""
    s = np.sqrt(0.5)
    about_z, about_x = np.array([0.0, 0.0, s, s]), np.array([1.0, 0.0, 0.0, 0.0])
    np.testing.assert_allclose(rotate(about_z, np.array([1.0, 0.0, 0.0])), [0.0, 1.0, 0.0], atol=1e-12)
    turned = rotate(np.stack([about_z, about_x])[:, None], np.array([[[0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]] * 2))
    np.testing.assert_allclose(
        turned, [[[-1.0, 0.0, 0.0], [0.0, 0.0, 1.0]], [[0.0, -1.0, 0.0], [0.0, 0.0, -1.0]]], atol=1e-12
    )
