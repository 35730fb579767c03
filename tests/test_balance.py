"""The reference controller's balance feedback: its terms against their formulas, and a short walk."""

import dataclasses
import math

import newton
import numpy as np
import pytest
import torch

from warpbiped.env import BipedEnv, EnvConfig
from warpbiped.frontends.evaluate import reference_env_config
from warpbiped.robot.gait import GaitConfig, GaitReference

QUIET = dict(reset_noise_rad=0.0, reset_noise_rad_s=0.0, random_phase=False)


def centre_of_mass_velocity(env):
    body_qd = env.state_0.body_qd.numpy()
    mass = env.model.body_mass.numpy()
    return (mass[:, None] * body_qd[:, :3]).sum(0) / mass.sum()


def test_feedback_terms_follow_their_formulas():
    """One physics step from a known state: left leg in swing, the pelvis pitched forward by 0.05 rad."""
    env = BipedEnv(1, "cpu", reference_env_config(EnvConfig(soil="rigid", control_dt=1e-3, **QUIET)))
    env.reset()
    g, theta, t = env.config.gait_config, 0.05, 0.2  # at t = 0.2 s the left leg swings, the right stands alone
    u = (t - g.double_support * g.step_duration) / g.swing_duration
    assert GaitReference(g).swing_progress(torch.tensor([t], dtype=torch.float64))[0].tolist() == [u, -1.0]
    env.episodes.gait_clock.fill_(t)
    q = env.state_0.joint_q.numpy()
    q[env.indices.root_coords[0, 2]] = theta  # the planar root's pitch (numpy() is a view on the CPU)
    newton.eval_fk(env.model, env.state_0.joint_q, env.state_0.joint_qd, env.state_0)
    error = centre_of_mass_velocity(env)[0] - g.speed
    depth = max(-(env.state_0.body_q.numpy()[env.indices.foot_bodies[0, 1], 2] - 0.01), 0.0)  # right sole (pitched)
    env.step(torch.zeros(1, 7))

    reference = GaitReference(g).positions(torch.tensor([t], dtype=torch.float64))[0].numpy()
    q_ref = env.buffers.q_ref.numpy()[0]
    assert q_ref[0] == pytest.approx(reference[0] - theta, abs=1e-4)  # torso upright in the world
    w = 0.5 * (1.0 - math.cos(math.pi * u))
    hip = -theta - w * g.placement_kv * error / (g.hip_height - 0.02)  # world frame + foot placement
    bend = g.swing_lift * depth * 0.5 * (1.0 - math.cos(2 * math.pi * u)) / (0.23 * math.sin(reference[2] / 2))
    assert q_ref[1] == pytest.approx(reference[1] + hip - bend / 2, abs=1e-3)  # swing hip
    assert q_ref[2] == pytest.approx(reference[2] + bend, abs=1e-3)  # swing knee: lifts out of the stance depth
    assert q_ref[3] == pytest.approx(reference[3] - hip - bend / 2, abs=1e-3)  # swing ankle keeps the sole level
    np.testing.assert_allclose(q_ref[4:], reference[4:], atol=1e-3)  # the stance leg's targets are the gait's
    tau = env.control.joint_f.numpy()[env.indices.joint_dofs[0]]
    servo = g.pitch_kp * theta - tau[1] - tau[0]  # the pelvis starts at rest: omega = 0
    assert tau[4] == pytest.approx(np.clip(servo, -80.0, 80.0), rel=1e-4)


def test_reference_controller_walks_on_rigid_ground():
    config = reference_env_config(EnvConfig(soil="rigid", episode_seconds=4.0, seed=2))
    env = BipedEnv(1, "cpu", config)
    env.reset()
    steps = 75  # 1.5 s from a random phase with reset noise
    for _ in range(steps):
        _, _, terminated, _, _ = env.step(torch.zeros(1, 7))
        assert not terminated[0]
    distance = env.episodes.com_prev.numpy()[0, 0] - env.episodes.com_start.numpy()[0, 0]
    assert distance > 0.6 * steps * env.control_dt * config.gait_config.speed


def test_balance_off_is_the_open_loop_gait():
    gait = dataclasses.replace(
        GaitConfig(), pitch_kp=0.0, pitch_kd=0.0, placement_kv=0.0, swing_lift=0.0, world_frame=0.0
    )
    env = BipedEnv(1, "cpu", reference_env_config(EnvConfig(soil="rigid", gait_config=gait, **QUIET)))
    env.reset()
    steps = 5
    for _ in range(steps):
        env.step(torch.zeros(1, 7))
    last = torch.tensor([steps * env.control_dt - env.config.physics_dt], dtype=torch.float64)
    np.testing.assert_allclose(env.buffers.q_ref.numpy()[0], GaitReference(gait).positions(last)[0].numpy(), atol=2e-4)
