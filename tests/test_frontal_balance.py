"""The reference controller's frontal-plane feedback on a robot with roll joints (``biped11``): the stance hip roll
servo and the swing leg's lateral placement against their formulas, and biped7's torques without any roll code."""

import dataclasses
import math

import newton
import numpy as np
import pytest
import torch
from quaternions import quat_about, quat_product
from small import SMALL

from warpbiped.env import BipedEnv, EnvConfig, joint_layout
from warpbiped.env.snapshot import rotate
from warpbiped.frontends.evaluate import reference_env_config
from warpbiped.robot import RobotConfig
from warpbiped.robot.gait import GaitConfig, GaitReference

QUIET = dict(reset_noise_rad=0.0, reset_noise_rad_s=0.0, random_phase=False)
T_LEFT_SWINGS = 0.2
"""A gait time [s] at which the left leg swings and the right stands alone."""
HIP_ROLL, ANKLE_ROLL = (1, 6), (5, 10)
"""biped11's (left, right) hip and ankle roll joints."""


def quaternion(roll: float, yaw: float) -> np.ndarray:
    """(x, y, z, w) of a turn by ``yaw`` about z after ``roll`` about x."""
    return quat_product(quat_about(2, yaw), quat_about(0, roll))


def one_step(gait: GaitConfig, roll: float, yaw: float, root_rate: np.ndarray):
    """One physics step of biped11 on rigid ground at ``T_LEFT_SWINGS``, the pelvis turned by ``roll`` then ``yaw``
    and its root moving at ``root_rate`` (6 free-joint rates); returns the env and the state before the step:
    (body_q, body_qd) of every body."""
    config = reference_env_config(EnvConfig(robot="biped11", soil="rigid", control_dt=1e-3, gait_config=gait, **QUIET))
    env = BipedEnv(1, "cpu", config)
    env.reset()
    env.episodes.gait_clock.fill_(T_LEFT_SWINGS)
    q, qd = env.state_0.joint_q.numpy(), env.state_0.joint_qd.numpy()  # views on the CPU
    q[env.indices.root_coords[0, 3:]] = quaternion(roll, yaw)
    q[env.indices.root_coords[0, 2]] -= 0.002  # the right sole stands 2 mm deep: loaded on rigid ground
    qd[env.indices.root_dofs[0]] = root_rate
    newton.eval_fk(env.model, env.state_0.joint_q, env.state_0.joint_qd, env.state_0)
    before = env.state_0.body_q.numpy().copy(), env.state_0.body_qd.numpy().copy()
    env.step(torch.zeros(1, 11))
    return env, before


def heading_frame(env, body_q: np.ndarray):
    """(heading h, left axis z x h, pelvis roll phi) of the pelvis at ``body_q``."""
    pelvis = body_q[env.indices.pelvis_body[0]]
    forward = rotate(pelvis[3:], np.array([1.0, 0.0, 0.0]))
    h = np.array([forward[0], forward[1], 0.0]) / math.hypot(forward[0], forward[1])
    left = np.array([-h[1], h[0], 0.0])
    up = rotate(pelvis[3:], np.array([0.0, 0.0, 1.0]))
    return h, left, math.atan2(-up @ left, up[2])


GAIT = GaitConfig(roll_kp=300.0, roll_kd=20.0, roll_world_frame=1.0, lateral_cd=0.5, lateral_cv=0.2)
ROLL, YAW = 0.05, 0.3
RATE = np.array([0.0, 0.15, 0.0, 0.4, 0.0, 0.0])
"""The root's rates: 0.15 m/s to +y, 0.4 rad/s of roll (free joint: linear, then angular)."""


def test_the_stance_hip_roll_servoes_the_pelvis_roll():
    """tau_stance hip roll = kp_r phi + kd_r omega - tau_swing hip roll, phi and omega in the heading frame, and it
    turns the pelvis back: rolled right (+) and rolling right, the pelvis rolls right slower than without it."""
    env, (body_q, body_qd) = one_step(GAIT, ROLL, YAW, RATE)
    h, _, phi = heading_frame(env, body_q)
    assert phi == pytest.approx(ROLL, abs=1e-6)  # a roll before the yaw is the heading frame's roll
    omega = body_qd[env.indices.pelvis_body[0], 3:] @ h
    assert omega == pytest.approx(0.4 * math.cos(YAW), rel=0.05)  # the world x rate seen along the heading
    tau = env.control.joint_f.numpy()[env.indices.joint_dofs[0]]
    servo = GAIT.roll_kp * phi + GAIT.roll_kd * omega - tau[HIP_ROLL[0]]  # the right hip roll stands, the left swings
    assert servo > 0.0  # pushes the pelvis back to the left
    assert tau[HIP_ROLL[1]] == pytest.approx(np.clip(servo, -80.0, 80.0), rel=1e-3)

    def pelvis_roll_rate(env):
        return env.state_0.body_qd.numpy()[env.indices.pelvis_body[0], 3:] @ h

    without, _ = one_step(dataclasses.replace(GAIT, roll_kp=0.0), ROLL, YAW, RATE)
    for _ in range(5):
        env.step(torch.zeros(1, 11))
        without.step(torch.zeros(1, 11))
    assert pelvis_roll_rate(env) < pelvis_roll_rate(without) - 0.1


def test_the_swing_leg_lands_the_foot_by_the_lateral_rule():
    """Swing hip roll target - c_r phi + w (c_d d_y + c_v v_y) / l, its ankle roll the negative: d_y the centre of
    mass's offset from half the hip spacing inside the stance (right) foot, v_y its speed, both along the heading's
    left axis; the stance leg's roll targets are the gait's (0)."""
    env, (body_q, body_qd) = one_step(GAIT, ROLL, YAW, RATE)
    _, left, phi = heading_frame(env, body_q)
    mass = env.model.body_mass.numpy()
    com_local = env.model.body_com.numpy()
    com = sum(m * (p[:3] + rotate(p[3:], c)) for m, p, c in zip(mass, body_q, com_local)) / mass.sum()
    velocity = (mass[:, None] * body_qd[:, :3]).sum(0) / mass.sum()
    stance = body_q[env.indices.foot_bodies[0, 1], :3]
    d = (com - stance) @ left - 0.5 * RobotConfig().hip_spacing  # s = -1: the right foot stands
    placement = GAIT.lateral_cd * d + GAIT.lateral_cv * velocity @ left
    assert abs(placement) > 0.01  # a test of the rule, not of zeros
    g = GAIT
    u = (T_LEFT_SWINGS - g.double_support * g.step_duration) / g.swing_duration
    w = 0.5 * (1.0 - math.cos(math.pi * u))
    hip_roll = -g.roll_world_frame * phi + w * placement / (g.hip_height - 0.02)
    q_ref = env.buffers.q_ref.numpy()[0]
    assert q_ref[HIP_ROLL[0]] == pytest.approx(hip_roll, abs=2e-4)
    assert q_ref[ANKLE_ROLL[0]] == pytest.approx(-hip_roll, abs=2e-4)
    assert q_ref[HIP_ROLL[1]] == 0.0 and q_ref[ANKLE_ROLL[1]] == 0.0
    q_gait = GaitReference(g, RobotConfig(name="biped11")).positions(torch.tensor([T_LEFT_SWINGS]))[0].numpy()
    assert not q_gait[[*HIP_ROLL, *ANKLE_ROLL]].any()


def test_biped7_has_no_roll_code():
    """biped7's layout has no roll joints, and its torques do not change with the roll gains (bit for bit)."""
    layout = joint_layout(RobotConfig())
    assert (layout.hip_roll, layout.ankle_roll, layout.has_roll) == (-1, -1, False)
    assert joint_layout(RobotConfig(name="biped11")).hip_roll == 1
    wild = GaitConfig(roll_kp=1e4, roll_kd=1e3, roll_world_frame=5.0, lateral_cd=10.0, lateral_cv=10.0)
    torques = []
    for gait in (GaitConfig(roll_kp=0.0, roll_kd=0.0, roll_world_frame=0.0, lateral_cd=0.0, lateral_cv=0.0), wild):
        env = BipedEnv(2, "cpu", reference_env_config(EnvConfig(terrain=SMALL, seed=4, gait_config=gait)))
        env.reset()
        for _ in range(10):
            env.step(torch.zeros(2, 7))
        torques.append(env.control.joint_f.numpy().copy())
    assert np.array_equal(*torques)


def test_frontal_balance_off_is_the_open_loop_gait():
    """biped11 with every balance gain 0: q_ref is the gait's, roll joints 0."""
    off = dict(pitch_kp=0.0, pitch_kd=0.0, placement_kv=0.0, swing_lift=0.0, world_frame=0.0)
    gait = GaitConfig(roll_kp=0.0, roll_kd=0.0, roll_world_frame=0.0, lateral_cd=0.0, lateral_cv=0.0, **off)
    config = reference_env_config(EnvConfig(robot="biped11", soil="rigid", gait_config=gait, **QUIET))
    env = BipedEnv(1, "cpu", config)
    env.reset()
    steps = 5
    for _ in range(steps):
        env.step(torch.zeros(1, 11))
    last = torch.tensor([steps * env.control_dt - env.config.physics_dt], dtype=torch.float64)
    reference = GaitReference(gait, RobotConfig(name="biped11")).positions(last)[0].numpy()
    np.testing.assert_allclose(env.buffers.q_ref.numpy()[0], reference, atol=2e-4)
