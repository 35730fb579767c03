"""Observation and reward terms: each named column and each named reward term holds what its name says."""

import dataclasses

import newton
import numpy as np
import pytest
import torch
from small import SMALL

from warpbiped.env import (
    REWARD_TERMS,
    BipedEnv,
    EnvConfig,
    RewardWeights,
    observation_names,
)
from warpbiped.env.snapshot import rotate
from warpbiped.kernels.terms import HEEL_CLEARANCE, OBSERVATION_TERMS, STANCE_WEIGHT_SHARE
from warpbiped.robot import GRAVITY, JOINT_NAMES, RobotConfig


def host_measurements(env, world):
    """The quantities the terms are made of, computed on the host from the env's Newton state."""
    ix = env.indices
    body_q, body_qd = env.state_0.body_q.numpy(), env.state_0.body_qd.numpy()
    per_world = env.model.body_count // env.num_worlds
    bodies = slice(world * per_world, (world + 1) * per_world)
    mass = env.model.body_mass.numpy()[bodies]
    com_local = env.model.body_com.numpy()[bodies]
    points = np.array([rotate(q[3:], c) + q[:3] for q, c in zip(body_q[bodies], com_local)])
    torso = ix.torso_body[world]
    up = rotate(body_q[torso, 3:], np.array([0.0, 0.0, 1.0]))
    pelvis = ix.pelvis_body[world]
    feet = ix.foot_bodies[world]
    length, _, thickness = env.robot.foot_size
    heel = np.array([-length / 2, 0.0, -thickness / 2])  # the foot's box is centred at its body's origin
    return {
        "com": (mass[:, None] * points).sum(0) / mass.sum(),
        "com_v": (mass[:, None] * body_qd[bodies, :3]).sum(0) / mass.sum(),
        "up": up,
        "pitch_rate": body_qd[torso, 4],
        "pelvis_up": rotate(body_q[pelvis, 3:], np.array([0.0, 0.0, 1.0])),
        "pelvis_roll_rate": body_qd[pelvis, 3],
        "pelvis_forward": rotate(body_q[pelvis, 3:], np.array([1.0, 0.0, 0.0])),
        "pelvis_yaw_rate": body_qd[pelvis, 5],
        "q": env.state_0.joint_q.numpy()[ix.joint_coords[world]],
        "qd": env.state_0.joint_qd.numpy()[ix.joint_dofs[world]],
        "foot_v": body_qd[feet, :3],
        "sole_z": body_q[feet, 2] - env.robot.foot_size[2] / 2,
        "heel": np.array([rotate(q[3:], heel) + q[:3] for q in body_q[feet]]),  # (foot, 3)
    }


def heel_margin(env, m) -> float:
    """xi - x_heel [m]: the extrapolated centre of mass x_c + v_x / sqrt(g / l) ahead of the rear heel, l the
    centre of mass's height above the lower heel."""
    omega_0 = np.sqrt(GRAVITY / (m["com"][2] - m["heel"][:, 2].min()))
    return m["com"][0] + m["com_v"][0] / omega_0 - m["heel"][:, 0].min()


def expected_observation(env, world, action, com_start):
    """Each observation column's value (of ``env.robot``'s joints; its pelvis roll and yaw terms where it has them)."""
    m = host_measurements(env, world)
    values = {"com_y": m["com"][1] - com_start[1], "com_z": m["com"][2] - com_start[2]}
    for axis, value in zip("xyz", m["com_v"]):
        values[f"com_v_{axis}"] = value
    for k, joint in enumerate(env.robot.joint_names):
        values[f"q_{joint}"], values[f"qd_{joint}"], values[f"prev_action_{joint}"] = m["q"][k], m["qd"][k], action[k]
    values["torso_pitch"] = np.arctan2(m["up"][0], m["up"][2])
    values["torso_pitch_rate"] = m["pitch_rate"]
    force = env.info["foot_force_n"][world].numpy() / RobotConfig().weight
    values["foot_force_left"], values["foot_force_right"] = force
    if env.robot.has_roll:
        values["pelvis_roll"] = np.arctan2(-m["pelvis_up"][1], m["pelvis_up"][2])
        values["pelvis_roll_rate"] = m["pelvis_roll_rate"]
        values["pelvis_yaw"] = np.arctan2(m["pelvis_forward"][1], m["pelvis_forward"][0])
        values["pelvis_yaw_rate"] = m["pelvis_yaw_rate"]
    return values


def test_named_columns_hold_the_named_quantities():
    env = BipedEnv(2, "cpu", EnvConfig(terrain=SMALL, reset_noise_rad=0.1, seed=3))
    env.reset()
    com_start = env.episodes.com_start.numpy().copy()
    actions = torch.tensor([[0.3, -0.2, 0.5, 0.1, -0.4, 2.0, -0.1]] * 2)  # 2.0 is clamped to 1
    for _ in range(3):
        obs, *_ = env.step(actions)
    names = observation_names(env.config)
    assert len(names) == env.obs_dim == obs.shape[1] == 30
    for world in range(2):
        expected = expected_observation(env, world, actions[world].clamp(-1, 1).numpy(), com_start[world])
        assert sorted(expected) == sorted(names)
        for column, name in enumerate(names):
            assert obs[world, column].item() == pytest.approx(expected[name], rel=1e-4, abs=1e-5), name


def test_the_observed_foot_force_is_the_step_means_through_the_sensor_filter():
    """foot_force_filter beta = 0.4: F_seen,t = beta F_t + (1 - beta) F_seen,t-1 from 0 at the reset, F_t the control
    step's mean soil force (info["foot_force_n"]), observed in body weights; beta = 1 observes F_t itself."""
    config = EnvConfig(terrain=SMALL, seed=3, foot_force_filter=0.4)
    env = BipedEnv(2, "cpu", config)
    obs, _ = env.reset()
    columns = [observation_names(config).index(f"foot_force_{side}") for side in ("left", "right")]
    assert torch.all(obs[:, columns] == 0.0)
    seen = np.zeros((2, 2))
    for _ in range(5):
        obs, *_, info = env.step(torch.zeros(2, env.action_dim))
        seen = 0.4 * info["foot_force_n"].numpy() / RobotConfig().weight + 0.6 * seen
        np.testing.assert_allclose(obs[:, columns].numpy(), seen, rtol=1e-5, atol=1e-7)
    assert seen.min() > 0.05  # the robot stands on its feet: the filter has something to filter
    with pytest.raises(ValueError, match="foot_force_filter=0.0 must be in"):
        EnvConfig(foot_force_filter=0.0)


def test_study_observation_is_the_studys_26_values_in_order():
    names = observation_names(EnvConfig(observation="study"))
    joints = list(JOINT_NAMES)
    assert names == (
        ["com_y", "com_z"]
        + [f"q_{j}" for j in joints]
        + [f"qd_{j}" for j in joints]
        + ["com_v_x", "com_v_y", "com_v_z"]
        + [f"prev_action_{j}" for j in joints]
    )
    assert EnvConfig(observation="study").obs_dim == 26
    assert len({t.name for t in OBSERVATION_TERMS}) == len(OBSERVATION_TERMS)


def test_reward_weights_follow_the_term_table():
    assert [f.name for f in dataclasses.fields(RewardWeights)] == list(REWARD_TERMS)
    study = RewardWeights()
    assert (study.forward, study.lateral, study.vertical) == (1.0, 1.0, 1.0)
    assert all(getattr(study, name) == 0.0 for name in REWARD_TERMS if name not in ("forward", "lateral", "vertical"))
    for name in ("alive", "action_rate", "torque", "foot_slip", "orientation", "gait"):
        assert name in REWARD_TERMS


def test_each_reward_term_is_its_weight_times_its_formula():
    weights = RewardWeights(**{name: 0.5 + i for i, name in enumerate(REWARD_TERMS)})
    env = BipedEnv(1, "cpu", EnvConfig(terrain=SMALL, rewards=weights, reset_noise_rad=0.1, seed=1))
    env.reset()
    a1 = torch.tensor([[0.2, -0.3, 0.4, 0.1, 0.0, -0.5, 0.3]])
    a2 = torch.tensor([[-0.1, 0.2, 0.1, 0.3, -0.2, 0.1, -0.4]])
    env.step(a1)
    command = env.info["command_m_s"][0].item()  # in force over the next step
    com_start = env.episodes.com_start.numpy()[0].copy()
    com_prev = env.episodes.com_prev.numpy()[0].copy()
    _, reward, _, _, info = env.step(a2)
    m = host_measurements(env, 0)
    loaded = info["foot_force_n"][0].numpy() > 1.0
    in_stance = info["foot_force_n"][0].numpy() > STANCE_WEIGHT_SHARE * RobotConfig().weight
    raw = {
        "forward": (m["com"][0] - com_prev[0]) / env.control_dt,
        "lateral": -abs(m["com"][1] - com_start[1]),
        "vertical": -abs(m["com"][2] - com_start[2]),
        "alive": 1.0,
        "torque": -(a2.numpy() ** 2).mean(),  # torque actions: tau / tau_max = a
        "gait": -(m["q"] ** 2).mean(),  # no reference: q_ref = 0
        "action_rate": -((a2 - a1).numpy() ** 2).mean(),
        "foot_slip": -(loaded * (m["foot_v"][:, :2] ** 2).sum(1)).sum(),
        "orientation": -(m["up"][0] ** 2 + m["up"][1] ** 2),
        "tracking": np.exp(-(((m["com"][0] - com_prev[0]) / env.control_dt - command) ** 2) / 0.5**2),
        "power": -info["joint_power_w"][0].sum().item() / (RobotConfig().weight * max(abs(command), 0.5)),
        "flight": -float(not in_stance.any()),
        "airborne": -info["airborne_share"][0].item(),
        "roll": -(np.arctan2(-m["pelvis_up"][1], m["pelvis_up"][2]) ** 2),  # planar root: 0
        "yaw": -(np.arctan2(m["pelvis_forward"][1], m["pelvis_forward"][0]) ** 2),  # planar root: 0
        "heel_margin": -max(0.0, HEEL_CLEARANCE - heel_margin(env, m)),
    }
    assert sorted(raw) == sorted(REWARD_TERMS)
    assert loaded.any() and raw["foot_slip"] < 0 and raw["orientation"] < 0
    for name in REWARD_TERMS:
        value = info["reward_terms"][name][0].item()
        assert value == pytest.approx(getattr(weights, name) * raw[name], rel=1e-4, abs=1e-6), name
    torch.testing.assert_close(sum(info["reward_terms"].values()), reward)


def test_the_heel_margin_term_penalises_an_extrapolated_centre_of_mass_near_or_behind_the_rear_heel():
    """World 0 starts moving backwards at 2 m/s, world 1 forwards at 1 m/s: after a control step world 0's xi lies
    behind its rear heel (-(d_0 - (xi - x_heel)) per m, d_0 = ``HEEL_CLEARANCE``), world 1's well ahead (0)."""
    weights = RewardWeights(forward=0.0, lateral=0.0, vertical=0.0, heel_margin=2.0)
    env = BipedEnv(2, "cpu", EnvConfig(terrain=SMALL, rewards=weights, seed=1))
    env.reset()
    qd = env.state_0.joint_qd.numpy()  # a view on the CPU
    qd[env.indices.root_dofs[:, 0]] = (-2.0, 1.0)
    newton.eval_fk(env.model, env.state_0.joint_q, env.state_0.joint_qd, env.state_0)
    _, reward, *_, info = env.step(torch.zeros(2, env.action_dim))
    margins = [heel_margin(env, host_measurements(env, world)) for world in range(2)]
    assert margins[0] < 0.0 < HEEL_CLEARANCE < margins[1]
    term = info["reward_terms"]["heel_margin"].numpy()
    assert term[0] == pytest.approx(-2.0 * (HEEL_CLEARANCE - margins[0]), rel=1e-4)
    assert term[1] == 0.0
    np.testing.assert_allclose(reward.numpy(), term, rtol=1e-6)
