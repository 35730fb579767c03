"""Heights from the local ground: the observation on a slope equals the one on flat ground, and a body that must
stay above the ground ends the episode when it goes below."""

import math

import newton
import numpy as np
import pytest
import torch
import warp as wp
from small import SMALL

from warpbiped.env import BipedEnv, EnvConfig, robot_state
from warpbiped.kernels import falls, world_state
from warpbiped.soil.ground import GroundConfig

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


@wp.kernel
def upper_body_check(
    tables: world_state.RobotTables,
    rules: world_state.EpisodeRules,
    state: world_state.RobotState,
    out: wp.array(dtype=int),
):
    out[0] = int(falls.upper_body_below_ground(tables, rules, state, 0))


def test_a_thigh_below_the_soil_surface_is_a_fall_unless_it_is_in_a_rut():
    """The fall rule's corner test on poses set by hand: the robot lifted 1 m clear of the soil, then its left
    thigh lowered until its lowest corner is 5 mm below the soil surface; then the soil under it dug 5 cm deep."""
    env = BipedEnv(1, "cpu", EnvConfig(terrain=SMALL, reset_noise_rad=0.0, reset_noise_rad_s=0.0))
    env.reset()
    body_q = env.state_0.body_q.numpy()
    body_q[:, 2] += 1.0
    thigh = env.indices.upper_bodies[0, 2]
    half_length = 0.5 * env.robot.thigh_length
    out = wp.zeros(1, dtype=int, device="cpu")

    def below(thigh_bottom: float) -> bool:
        body_q[thigh, 2] = thigh_bottom + half_length  # upright: the box's lowest corners at its bottom face
        env.state_0.body_q.assign(body_q)
        inputs = [env.tables, env.rules, robot_state(env.state_0), out]
        wp.launch(upper_body_check, 1, inputs=inputs, device="cpu")
        return bool(out.numpy()[0])

    assert not below(0.005)
    assert below(-0.005)
    nodes = env.terrain.grid.node.numpy()
    nodes["level"] -= 0.05  # a rut under the whole window
    env.terrain.grid.node.assign(nodes)
    assert not below(-0.005)
    assert below(-0.055)
