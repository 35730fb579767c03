"""Heights from the local ground: the observation on a slope equals the one on flat ground, and a body that must
stay above the ground ends the episode when it goes below."""

import math

import newton
import numpy as np
import pytest
import torch
from small import SMALL

from warpbiped.env import BipedEnv, EnvConfig
from warpbiped.ground import GroundConfig

SLOPE_DEG = 5.0


def held_observation(ground: GroundConfig, moved_x: float, lift: float) -> np.ndarray:
    """The observation after one physics step of a robot that started its episode standing, then was carried
    ``moved_x`` [m] forward and held ``lift`` [m] above the ground it stood on, at rest."""
    config = EnvConfig(terrain=SMALL, ground=ground, control_dt=1e-3, reset_noise_rad=0.0, reset_noise_rad_s=0.0)
    env = BipedEnv(1, "cpu", config)
    env.reset()
    grade = math.tan(math.radians(ground.slope_deg)) if ground.kind == "slope" else 0.0
    q = env.state_0.joint_q.numpy()
    x, z = env.indices.root_coords[0, 0], env.indices.root_coords[0, 1]
    q[x] += moved_x
    q[z] += lift + grade * moved_x
    env.state_0.joint_q.assign(q)
    env.state_0.joint_qd.zero_()
    newton.eval_fk(env.model, env.state_0.joint_q, env.state_0.joint_qd, env.state_0)
    obs, _, terminated, *_ = env.step(torch.zeros(1, 7))
    assert not terminated.any()
    return obs[0].numpy().copy()


def test_a_robot_held_on_a_slope_reads_what_it_reads_on_flat_ground():
    flat = held_observation(GroundConfig(), moved_x=1.0, lift=0.05)
    slope = held_observation(GroundConfig(kind="slope", slope_deg=SLOPE_DEG), moved_x=1.0, lift=0.05)
    np.testing.assert_allclose(slope, flat, atol=1e-3)
    assert flat[1] == pytest.approx(0.05, abs=5e-3)  # the height change it was held at (less 1 ms of fall)


@pytest.mark.parametrize("sunk, fallen", [(0.1, False), (0.3, True)])
def test_a_thigh_below_the_ground_is_a_fall(sunk, fallen):
    """The robot pushed ``sunk`` [m] into the soil: its thighs' lower ends (0.25 m above the soles) stay above the
    ground at 0.1 m and go below it at 0.3 m. The pelvis-height and tilt rules are set so that they cannot fire."""
    config = EnvConfig(
        terrain=SMALL, control_dt=1e-3, fall_height=0.01, fall_tilt_deg=89.0, reset_noise_rad=0.0, reset_noise_rad_s=0.0
    )
    env = BipedEnv(1, "cpu", config)
    env.reset()
    q = env.state_0.joint_q.numpy()
    q[env.indices.root_coords[0, 1]] -= sunk
    env.state_0.joint_q.assign(q)
    newton.eval_fk(env.model, env.state_0.joint_q, env.state_0.joint_qd, env.state_0)
    _, _, terminated, *_ = env.step(torch.zeros(1, 7))
    assert bool(terminated[0]) is fallen
