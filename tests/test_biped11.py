"""The frontal-plane biped ``biped11`` (hip and ankle roll on each leg): its asset and Newton model, the env on it,
the robot switch's errors, and its reference gait and eval measures (CPU, small)."""

from __future__ import annotations

import dataclasses
import math

import newton
import numpy as np
import pytest
import torch
from small import SMALL
from test_env_terms import expected_observation
from test_evaluate import synthetic

from warpbiped.cli import main
from warpbiped.env import BipedEnv, EnvConfig, RewardWeights, observation_names
from warpbiped.env.snapshot import rotate
from warpbiped.frontends.evaluate import metrics, record, reference_env_config, zero_policy
from warpbiped.frontends.play import build_controller
from warpbiped.robot import JOINT_NAMES, ActuatorConfig, RobotConfig
from warpbiped.robot.gait import GaitReference, standing_pose
from warpbiped.robot.model import build_model
from warpbiped.train.checkpoint import CheckpointError, check_trained_robot, trained_robot

ROBOT = RobotConfig(name="biped11")
ROLL_JOINTS = ("left_hip_roll", "left_ankle_roll", "right_hip_roll", "right_ankle_roll")
CHECKPOINT = "docs/results/runs/ppo_residual_soft_seed0/checkpoint.pt"
"""A committed biped7 checkpoint."""


@pytest.fixture(scope="module")
def free():
    return build_model(1, device="cpu", root="free", robot=ROBOT)


def test_joint_tables():
    """11 joints: biped7's pitch joints in biped7's order around the roll joints; roll limits and motor classes."""
    names = ROBOT.joint_names
    assert len(names) == 11 and set(names) - set(ROLL_JOINTS) == set(JOINT_NAMES)
    assert [n for n in names if n not in ROLL_JOINTS] == list(JOINT_NAMES)
    limits = dict(zip(names, ROBOT.joint_limits_deg(), strict=True))
    assert limits["left_hip_roll"] == limits["right_hip_roll"] == ROBOT.hip_roll_limit_deg == (-30.0, 30.0)
    assert limits["left_ankle_roll"] == ROBOT.ankle_roll_limit_deg == (-25.0, 25.0)
    peaks = dict(zip(names, ActuatorConfig().peak_torques(ROBOT), strict=True))
    speeds = dict(zip(names, ActuatorConfig().no_load_speeds(ROBOT), strict=True))
    for side in ("left", "right"):  # a roll joint has its segment's pitch motor
        for segment in ("hip", "ankle"):
            assert peaks[f"{side}_{segment}_roll"] == peaks[f"{side}_{segment}"]
            assert speeds[f"{side}_{segment}_roll"] == speeds[f"{side}_{segment}"]
    # The hip roll turns the same boxes as the hip pitch, the foot across its width instead of its length.
    inertia = dict(zip(names, ROBOT.joint_stop_inertia(), strict=True))
    f = ROBOT.foot_size
    narrower = ROBOT.foot_mass * (f[0] ** 2 - f[1] ** 2) / 12.0
    assert inertia["left_hip"] - inertia["left_hip_roll"] == pytest.approx(narrower)
    assert inertia["left_ankle"] - inertia["left_ankle_roll"] == pytest.approx(narrower)


def test_model_matches_the_config(free):
    """biped7's bodies and masses, and per actuated DOF its axis, limits, effort limit and stop damping."""
    model, ix = free.model, free.indices
    biped7 = build_model(1, device="cpu", root="free").model
    assert model.body_label == biped7.body_label
    np.testing.assert_array_equal(model.body_mass.numpy(), biped7.body_mass.numpy())
    assert model.body_mass.numpy().sum() == pytest.approx(ROBOT.total_mass)
    dofs = ix.joint_dofs[0]
    assert len(set(dofs)) == 11 and model.joint_dof_count == 6 + 11
    axes = {"y": [0.0, 1.0, 0.0], "x": [1.0, 0.0, 0.0]}
    np.testing.assert_allclose(model.joint_axis.numpy()[dofs], [axes[j.axis] for j in ROBOT.joints])
    lower, upper = np.array(ROBOT.joint_limits_rad()).T
    np.testing.assert_allclose(model.joint_limit_lower.numpy()[dofs], lower, rtol=1e-6)
    np.testing.assert_allclose(model.joint_limit_upper.numpy()[dofs], upper, rtol=1e-6)
    np.testing.assert_allclose(model.joint_effort_limit.numpy()[dofs], ActuatorConfig().peak_torques(ROBOT))
    np.testing.assert_allclose(model.joint_limit_kd.numpy()[dofs], ROBOT.joint_stop_damping(), rtol=1e-6)
    np.testing.assert_array_equal(ix.joint_coords[0] - ix.root_coords[0, -1], dofs - ix.root_dofs[0, -1])


def test_hip_roll_torque_rolls_the_leg_out_to_its_side(free):
    """Weightless, at rest, a torque tau on the left hip roll alone: q_roll'' = (M^-1)_kk tau >= tau / M_kk (M the
    joint-space inertia, positive definite; M_kk the leg's inertia about the joint axis, ``joint_stop_inertia``), so
    after t the angle is at least tau t^2 / (2 M_kk), less the joint damping's share (< 1 %: 0.5 N·m·s/rad against
    tau at under 3 rad/s). In the pelvis frame the foot's centre swings to +y (for the left leg: out) by
    l sin(q_roll), l the hip-to-foot-centre distance; the pelvis rolls the other way."""
    model, ix = free.model, free.indices
    model.gravity.assign(np.zeros((model.gravity.shape[0], 3), dtype=np.float32))
    solver = newton.solvers.SolverMuJoCo(model, use_mujoco_cpu=False, disable_contacts=True)
    state_0, state_1, control = model.state(), model.state(), model.control()
    newton.eval_fk(model, model.joint_q, model.joint_qd, state_0)
    k, tau, dt, steps = ROBOT.joint_names.index("left_hip_roll"), 4.0, 1e-3, 60
    joint_f = np.zeros(model.joint_dof_count, dtype=np.float32)
    joint_f[ix.joint_dofs[0, k]] = tau
    control.joint_f.assign(joint_f)
    foot_y0 = 0.5 * ROBOT.hip_spacing
    for _ in range(steps):
        solver.step(state_0, state_1, control, None, dt)
        state_0, state_1 = state_1, state_0
    q = state_0.joint_q.numpy()[ix.joint_coords[0, k]]
    lower_bound = tau * (steps * dt) ** 2 / (2.0 * ROBOT.joint_stop_inertia()[k])
    assert q > 0.95 * lower_bound
    body_q = state_0.body_q.numpy()
    pelvis, foot = body_q[ix.pelvis_body[0]], body_q[ix.foot_bodies[0, 0]]
    inverse = pelvis[3:] * np.array([-1.0, -1.0, -1.0, 1.0])
    relative = rotate(inverse, (foot[:3] - pelvis[:3])[None])[0]  # the foot in the pelvis frame (hip at y0, z = 0)
    reach = ROBOT.thigh_length + ROBOT.shank_length + 0.5 * ROBOT.foot_size[2]  # hip to the foot's centre
    assert relative[1] - foot_y0 == pytest.approx(reach * math.sin(q), rel=1e-3)
    assert pelvis[3] < 0.0  # the pelvis' quaternion x, sin(roll / 2): it rolls the other way


def test_env_steps_finite_with_random_actions():
    """Random actions on soft soil: finite; then every named column holds its quantity (as for biped7,
    ``test_env_terms``), the ``roll`` term is its weight times -(pelvis roll)^2 and the ``yaw`` term its weight times
    -(pelvis heading)^2."""
    config = EnvConfig(robot="biped11", gait="residual", rewards=RewardWeights(roll=2.0, yaw=3.0), terrain=SMALL)
    env = BipedEnv(3, "cpu", config)
    assert env.config.root_joint == "free" and env.action_dim == 11
    assert dataclasses.replace(EnvConfig(), robot="biped11").root_joint == "free"  # as --set env.robot=biped11 does
    names = observation_names(config)
    assert env.obs_dim == len(names) and {"pelvis_roll", "pelvis_yaw_rate", "q_left_hip_roll"} <= set(names)
    obs, _ = env.reset()
    com_start = env.episodes.com_start.numpy().copy()
    generator = torch.Generator().manual_seed(0)
    for _ in range(5):
        actions = 2.0 * torch.rand(3, 11, generator=generator) - 1.0
        obs, reward, terminated, truncated, info = env.step(actions)
        assert torch.isfinite(obs).all() and torch.isfinite(reward).all()
        assert not info["nonfinite"].any() and info["joint_power_w"].shape == (3, 11)
    assert not (terminated | truncated).any()
    for world in range(3):
        expected = expected_observation(env, world, actions[world].numpy(), com_start[world])
        for name in set(names) - {"gait_phase_sin", "gait_phase_cos"}:
            assert obs[world, names.index(name)].item() == pytest.approx(expected[name], rel=1e-4, abs=1e-5), name
    roll = obs[:, names.index("pelvis_roll")]
    assert roll.abs().max() > 1e-3  # the random roll torques roll the pelvis
    torch.testing.assert_close(info["reward_terms"]["roll"], -2.0 * roll**2)
    yaw = obs[:, names.index("pelvis_yaw")]
    assert yaw.abs().max() > 1e-3  # and turn it
    torch.testing.assert_close(info["reward_terms"]["yaw"], -3.0 * yaw**2)


def test_a_pelvis_rolled_past_the_limit_has_fallen():
    """The roll rule: with a limit of 0.03 deg the random actions' roll (above 1e-3 rad) ends the episodes, each at
    its first step past it; biped7 has no roll rule unless it is set."""
    limit = math.radians(0.03)
    env = BipedEnv(3, "cpu", EnvConfig(robot="biped11", gait="residual", terrain=SMALL, fall_roll_deg=0.03))
    column = observation_names(env.config).index("pelvis_roll")
    env.reset()
    generator = torch.Generator().manual_seed(0)
    rolled = torch.zeros(3, dtype=torch.bool)
    for _ in range(5):
        _, _, terminated, _, info = env.step(2.0 * torch.rand(3, 11, generator=generator) - 1.0)
        past = info["final_obs"][:, column].abs() > limit
        assert torch.equal(terminated & ~rolled, past & ~rolled)  # its first step past the limit ends it
        rolled |= past
    assert rolled.all()
    assert BipedEnv(1, "cpu", EnvConfig()).rules.fall_roll == math.inf
    assert BipedEnv(1, "cpu", EnvConfig(root="free", fall_roll_deg=45.0)).rules.fall_roll == pytest.approx(math.pi / 4)


def test_reference_gait_holds_the_roll_joints_at_zero():
    t = torch.linspace(0.0, 0.8, 17, dtype=torch.float64)
    biped7, biped11 = GaitReference(robot=RobotConfig()), GaitReference(robot=ROBOT)
    pitch = [ROBOT.joint_names.index(name) for name in JOINT_NAMES]
    roll = [ROBOT.joint_names.index(name) for name in ROLL_JOINTS]
    q = biped11.positions(t)
    torch.testing.assert_close(q[:, pitch], biped7.positions(t), rtol=0.0, atol=0.0)
    assert not q[:, roll].any() and not biped11.velocities(t)[:, roll].any()
    crouched = standing_pose(0.03, ROBOT)
    torch.testing.assert_close(crouched[pitch], standing_pose(0.03), rtol=0.0, atol=0.0)


def test_frontal_measures_of_a_free_root():
    """Peak |roll| and |yaw| and the final |y| drift of each episode, from the recorded pelvis."""
    steps, worlds = 4, 2
    roll = np.array([[0.1, -0.3], [-0.2, 0.1], [0.05, 0.0], [0.0, 0.0]])
    drift = np.array([[0.0, 0.0], [0.1, -0.1], [-0.2, -0.3], [0.5, 0.5]])
    alive = np.ones((steps, worlds), bool)
    alive[3:, 0] = False  # world 0's episode has 3 steps
    rec = synthetic(steps, worlds, pelvis_roll_rad=roll, pelvis_drift_m=drift, alive=alive, free_root=True)
    frontal = metrics(rec, RobotConfig())["frontal"]
    assert frontal["roll_peak_deg"]["max"] == pytest.approx(math.degrees(0.3))
    assert frontal["roll_peak_deg"]["mean"] == pytest.approx(math.degrees(0.25))
    assert frontal["yaw_peak_deg"]["max"] == 0.0
    assert frontal["lateral_drift_m"]["mean"] == pytest.approx(0.35)  # |-0.2| and |0.5|
    assert "frontal" not in metrics(synthetic(steps, worlds), RobotConfig())


def test_an_unknown_robot_is_an_error_naming_it(capsys):
    with pytest.raises(ValueError, match="biped9"):
        EnvConfig(robot="biped9")
    with pytest.raises(ValueError, match="biped9"):
        RobotConfig(name="biped9")
    with pytest.raises(ValueError, match="biped11.*biped7"):
        BipedEnv(1, "cpu", EnvConfig(), robot=ROBOT)
    assert main(["eval", "--episodes", "1", "--seconds", "0.1", "--device", "cpu", "--set", "env.robot=biped9"]) == 2
    assert "biped9" in capsys.readouterr().err


def test_a_checkpoint_of_one_robot_is_refused_on_the_other(tmp_path, capsys):
    assert trained_robot({"env_config": {"soil": "soft"}}) == "biped7"  # from before the robot variants
    assert trained_robot({"obs_dim": 30}) is None  # no env config: no robot named
    check_trained_robot("old.pt", "biped7", "biped7")
    check_trained_robot("bare.pt", None, "biped11")
    with pytest.raises(CheckpointError, match="'biped11'.*'biped7'"):
        check_trained_robot("b11.pt", trained_robot({"env_config": {"robot": "biped11"}}), "biped7")
    args = ["--checkpoint", CHECKPOINT, "--episodes", "1", "--seconds", "0.1", "--device", "cpu"]
    status = main(["eval", "--controller", "policy", *args, "--out", str(tmp_path), "--set", "env.robot=biped11"])
    assert status == 2
    error = capsys.readouterr().err
    assert "trained on robot 'biped7'" in error and "robot 'biped11'" in error


def test_train_runs_on_biped11(tmp_path, capsys):
    run = tmp_path / "run"
    args = ["train", "--device", "cpu", "--num-worlds", "2", "--total-steps", "40", "--algo", "ppo", "--out", str(run)]
    assert main([*args, "--set", "env.robot=biped11", "--set", "algo.num_mini_batches=2"]) == 0
    capsys.readouterr()
    (checkpoint,) = sorted((run / "checkpoints").glob("*.pt"))[-1:]
    env, policy = build_controller("policy", str(checkpoint), 1, "cpu")  # play on the robot it was trained on
    assert env.config.robot == "biped11" and policy(env.reset()[0]).shape == (1, 11)
    with pytest.raises(CheckpointError, match="'biped11'.*'biped7'"):
        build_controller("policy", str(checkpoint), 1, "cpu", ["env.robot=biped7"])
    assert main([*args, "--resume", "--set", "algo.num_mini_batches=2"]) == 2  # resumed on biped7
    error = capsys.readouterr().err
    assert "trained on robot 'biped11'" in error and "robot 'biped7'" in error


def test_reference_controller_on_a_free_root_records_its_frontal_excursions():
    """The reference controller does not keep biped11 up on soft soil, frontal feedback and all: it falls within a
    second; the frontal measures read the fall's last finite pose (the ended step, already reset by the env, repeats
    it)."""
    env = BipedEnv(1, "cpu", reference_env_config(EnvConfig(robot="biped11")))
    rec = record(env, zero_policy(env), seconds=1.0)
    steps = rec.alive[:, 0].sum()
    assert rec.fell[0] and 1 < steps < 50
    for values in (rec.pelvis_roll_rad, rec.pelvis_yaw_rad, rec.pelvis_drift_m):
        assert values[steps - 1, 0] == values[steps - 2, 0] != 0.0
    frontal = metrics(rec, env.robot)["frontal"]
    assert frontal["roll_peak_deg"]["max"] == pytest.approx(np.degrees(np.abs(rec.pelvis_roll_rad[:steps, 0]).max()))
    assert frontal["lateral_drift_m"]["max"] == pytest.approx(abs(rec.pelvis_drift_m[steps - 1, 0]))


def test_the_training_aid_is_its_springs_and_dampers_scaled_by_the_fade_level():
    """apply_assist against its closed form on a set pelvis state (rolled by phi, turned by psi, moved sideways),
    at fade level 0.25; off in evaluations; bad gains refused."""
    import warp as wp

    from warpbiped.env import AssistConfig, robot_state
    from warpbiped.kernels import env as kernels

    aid = AssistConfig(enabled=True, fade_step=0.5)
    env = BipedEnv(1, "cpu", EnvConfig(terrain=SMALL, robot="biped11", assist=aid))
    env.reset()
    assert env.assist.level.numpy()[0] == 0.0
    env.assist.level.assign([0.25])
    pelvis = env.tables.pelvis.numpy()[0]
    phi, psi, dy = 0.1, -0.2, 0.03
    body_q, body_qd = env.state_0.body_q.numpy(), env.state_0.body_qd.numpy()
    rotation = wp.mul(wp.quat_from_axis_angle(wp.vec3(0, 0, 1), psi), wp.quat_from_axis_angle(wp.vec3(1, 0, 0), phi))
    body_q[pelvis, 1] = env.episodes.com_start.numpy()[0][1] + dy
    body_q[pelvis, 3:] = np.array(rotation)
    body_qd[pelvis] = [0.0, 0.4, 0.0, 1.5, 0.0, -2.0]  # (v, omega): v_y 0.4 m/s, roll rate 1.5, yaw rate -2 rad/s
    env.state_0.body_q.assign(body_q)
    env.state_0.body_qd.assign(body_qd)
    body_f = wp.zeros(env.state_0.body_f.shape, dtype=wp.spatial_vector, device="cpu")
    inputs = [env.tables, env.assist, env.episodes, robot_state(env.state_0), body_f]
    wp.launch(kernels.apply_assist, 1, inputs=inputs, device="cpu")
    share = 0.75
    roll = math.atan2(math.sin(phi) * math.cos(psi), math.cos(phi))  # the up axis' roll from vertical
    expected = share * np.array(
        [
            0.0,
            -(aid.lateral_stiffness * dy + aid.lateral_damping * 0.4),
            0.0,
            -(aid.roll_stiffness * roll + aid.roll_damping * 1.5),
            0.0,
            -(aid.yaw_stiffness * psi + aid.yaw_damping * -2.0),
        ]
    )
    np.testing.assert_allclose(body_f.numpy()[pelvis], expected, rtol=1e-4, atol=1e-5)
    assert np.count_nonzero(body_f.numpy()) == 3  # the pelvis alone: f_y, tau_x, tau_z

    assert not EnvConfig(robot="biped11", assist=aid).for_evaluation().assist.enabled
    assert "assist_level" in env.curriculum_state()
    with pytest.raises(ValueError, match="assist yaw_stiffness=-1"):
        AssistConfig(yaw_stiffness=-1.0)
    with pytest.raises(ValueError, match="assist fade_step=2"):
        AssistConfig(fade_step=2.0)
