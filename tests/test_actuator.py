"""The joint motors: the DC-motor envelope against its closed form, a free joint running up to its no-load speed,
the envelope in every action mode, critically damped joint stops, and the bad values they refuse."""

import dataclasses
import math

import newton
import numpy as np
import pytest
import torch
import warp as wp
from small import SMALL

from warpbiped.env import BipedEnv, EnvConfig, RewardWeights
from warpbiped.kernels.actuator import Actuators, motor_torque
from warpbiped.robot import JOINT_NAMES, ActuatorConfig, RobotConfig
from warpbiped.robot.gait import GaitConfig
from warpbiped.robot.model import build_model

DC = ActuatorConfig()
KNEE = JOINT_NAMES.index("left_knee")


def actuators(config: ActuatorConfig, device="cpu") -> Actuators:
    a = Actuators()
    a.tau_peak = wp.array(config.peak_torques(), dtype=float, device=device)  # (7,)
    a.inverse_omega_0 = wp.array([1.0 / w for w in config.no_load_speeds()], dtype=float, device=device)  # (7,)
    return a


@wp.kernel
def clip_torques(
    motors: Actuators,
    joint: wp.array(dtype=int),
    command: wp.array(dtype=float),
    qd: wp.array(dtype=float),
    out: wp.array(dtype=wp.vec2),
):
    i = wp.tid()
    out[i] = motor_torque(motors, joint[i], command[i], qd[i])


def clip(config: ActuatorConfig, joint, command, qd) -> np.ndarray:
    """(tau, on_envelope) rows of the device envelope for each (joint, command, qd)."""
    n = len(joint)
    out = wp.zeros(n, dtype=wp.vec2, device="cpu")
    arrays = [wp.array(np.asarray(v), dtype=t, device="cpu") for v, t in ((joint, int), (command, float), (qd, float))]
    wp.launch(clip_torques, n, inputs=[actuators(config), *arrays, out], device="cpu")
    return out.numpy()


def test_envelope_closed_form():
    peak, omega = DC.peak_torques()[KNEE], DC.no_load_speeds()[KNEE]
    cases = [  # (command, qd, expected torque, on the envelope)
        (peak, 0.0, peak, 1.0),  # stalled: the full peak torque
        (peak, 0.5 * omega, 0.5 * peak, 1.0),  # driving at omega_0 / 2: half of it
        (-peak, -0.5 * omega, -0.5 * peak, 1.0),
        (-peak, 0.5 * omega, -peak, 1.0),  # braking: the full peak torque
        (peak, -0.5 * omega, peak, 1.0),
        (peak, 1.5 * omega, 0.0, 1.0),  # past the no-load speed: no drive torque at all
        (0.25 * peak, 0.5 * omega, 0.25 * peak, 0.0),  # inside the envelope: untouched
    ]
    command, qd, expected, on = (np.array(column) for column in zip(*cases))
    result = clip(DC, [KNEE] * len(cases), command, qd)
    np.testing.assert_allclose(result[:, 0], expected, rtol=1e-6, atol=1e-6)
    np.testing.assert_array_equal(result[:, 1], on)
    lo, hi = DC.torque_bounds(np.outer(qd, np.ones(7)))  # the host twin (eval's envelope share)
    np.testing.assert_allclose(np.clip(command, lo[:, KNEE], hi[:, KNEE]), expected, atol=1e-9)


def test_ideal_is_the_box_clip_at_any_speed():
    ideal = dataclasses.replace(DC, model="ideal")
    peak = ideal.peak_torques()[KNEE]
    result = clip(ideal, [KNEE] * 3, [2 * peak, -2 * peak, 0.5 * peak], [100.0, 100.0, -100.0])
    np.testing.assert_allclose(result[:, 0], [peak, -peak, 0.5 * peak])


@wp.kernel
def drive_joint(
    motors: Actuators, k: int, command: float, joint_qd: wp.array(dtype=float), joint_f: wp.array(dtype=float)
):
    joint_f[0] = motor_torque(motors, k, command, joint_qd[0])[0]


def test_free_joint_runs_up_to_its_no_load_speed():
    """A link on a frictionless revolute joint, no gravity, at full command: its speed tends to omega_0."""
    builder = newton.ModelBuilder(up_axis=newton.Axis.Z, gravity=(0.0, 0.0, 0.0))
    link = builder.add_link(mass=3.5, inertia=wp.mat33(np.eye(3) * 0.1))
    builder.add_shape_box(link, hx=0.025, hy=0.025, hz=0.1)
    joint = builder.add_joint_revolute(-1, link, axis=newton.Axis.Y, armature=0.0)
    builder.add_articulation([joint])
    model = builder.finalize(device="cpu")
    solver = newton.solvers.SolverMuJoCo(model, use_mujoco_cpu=False, disable_contacts=True)
    state_0, state_1, control = model.state(), model.state(), model.control()
    motors, peak = actuators(DC), DC.peak_torques()[KNEE]
    omega = DC.no_load_speeds()[KNEE]
    seconds = 10 * 0.1 * omega / peak  # ten time constants I omega_0 / tau_peak of the approach
    for _ in range(int(seconds / 1e-3)):
        wp.launch(drive_joint, 1, inputs=[motors, KNEE, peak, state_0.joint_qd, control.joint_f], device="cpu")
        solver.step(state_0, state_1, control, None, 1e-3)
        state_0, state_1 = state_1, state_0
    assert state_0.joint_qd.numpy()[0] == pytest.approx(omega, rel=0.01)


@pytest.mark.parametrize("action, reference", [("torque", "none"), ("residual", "stand"), ("position", "gait")])
def test_envelope_holds_in_every_action_mode(action, reference):
    """One physics step per control step: each torque lies within the envelope at the joint rate it was computed
    from (the state the previous step left); torque actions are the command clipped exactly."""
    config = EnvConfig(terrain=SMALL, control_dt=1e-3, episode_seconds=1.0, action=action, reference=reference)
    env = BipedEnv(2, "cpu", config)
    env.reset(seed=3)
    rng = torch.Generator().manual_seed(0)
    dofs, peak = env.indices.joint_dofs, np.array(DC.peak_torques())
    on = []
    for _ in range(60):
        qd = env.state_0.joint_qd.numpy()[dofs]
        actions = torch.where(torch.rand(2, 7, generator=rng) < 0.5, -1.0, 1.0)
        _, _, terminated, truncated, info = env.step(actions)
        lo, hi = DC.torque_bounds(qd)
        tau = env.control.joint_f.numpy()[dofs]
        live = ~(terminated | truncated).numpy()[:, None]
        assert np.all(~live | ((tau >= lo - 1e-3) & (tau <= hi + 1e-3)))
        if action == "torque":
            np.testing.assert_allclose(tau[live[:, 0]], np.clip(actions.numpy() * peak, lo, hi)[live[:, 0]], atol=1e-3)
        on.append(info["envelope_share"].numpy().copy())
    assert np.mean(on) > 0.05  # bang-bang actions do meet the envelope


def test_joint_stop_is_critically_damped():
    """A knee swung into its upper stop (in free fall, so gravity does not turn it) rebounds at < 5 % of the
    speed it hit the stop with."""
    biped = build_model(1, "cpu")
    model, ix = biped.model, biped.indices
    solver = newton.solvers.SolverMuJoCo(model, use_mujoco_cpu=False, disable_contacts=True)
    state_0, state_1, control = model.state(), model.state(), model.control()
    upper = math.radians(RobotConfig().knee_limit_deg[1])
    q, qd = model.joint_q.numpy(), np.zeros(model.joint_dof_count)
    knee_q, knee_qd = ix.joint_coords[0, KNEE], ix.joint_dofs[0, KNEE]
    q[ix.root_coords[0, 1]] += 10.0  # high in the air
    q[knee_q], qd[knee_qd] = upper - 0.2, 8.0
    state_0.joint_q.assign(q)
    state_0.joint_qd.assign(qd)
    newton.eval_fk(model, state_0.joint_q, state_0.joint_qd, state_0)
    rates, angles = [], []
    for _ in range(300):
        solver.step(state_0, state_1, control, None, 1e-3)
        state_0, state_1 = state_1, state_0
        rates.append(state_0.joint_qd.numpy()[knee_qd])
        angles.append(state_0.joint_q.numpy()[knee_q])
    rates, angles = np.array(rates), np.array(angles)
    hit = int(np.argmax(angles >= upper))
    assert angles[hit] >= upper  # it reached the stop
    impact = rates[max(hit - 1, 0)]
    assert impact > 4.0
    assert -rates[hit:].min() < 0.05 * impact


@pytest.mark.parametrize(
    "changes, match",
    [
        ({"tau_peak": (40.0, float("nan"), 80.0, 40.0)}, "tau_peak of the hip=nan"),
        ({"omega_0": (70.0, 35.0, 0.0, 70.0)}, "omega_0 of the knee=0.0"),
        ({"omega_0": (70.0, 35.0, 35.0, -1.0)}, "omega_0 of the ankle=-1.0"),
        ({"tau_peak": (40.0, 80.0, float("inf"), 40.0)}, "tau_peak of the knee=inf"),
        ({"omega_0": (70.0, 35.0)}, "one value per joint class"),
        ({"model": "servo"}, "model='servo'"),
    ],
)
def test_bad_envelope_values_are_named(changes, match):
    with pytest.raises(ValueError, match=match.replace("(", r"\(")):
        dataclasses.replace(DC, **changes)


def test_no_load_speed_below_the_gait_is_refused():
    slow = dataclasses.replace(DC, omega_0=(70.0, 35.0, 5.0, 70.0))  # the gait's knees turn at about 7 rad/s
    with pytest.raises(ValueError, match="omega_0 of the left_knee joint = 5 rad/s is below"):
        BipedEnv(1, "cpu", EnvConfig(terrain=SMALL, gait="residual", actuator=slow, gait_config=GaitConfig()))


@pytest.mark.parametrize("ramp", [0.0, 0.002, 0.004])
def test_command_ramp_reaches_the_new_action_linearly(ramp):
    """Torque actions on the ideal actuator, 4 physics steps per control step: with the ramp T the physics step s
    (s = 1 … 4) gets a_prev + w_s (a - a_prev), w_s = min(1, s dt / T), so the step's mean squared normalised torque
    (the ``torque`` term) is mean_s (a_prev + w_s (a - a_prev))^2: from rest to a = 0.5, then to -0.5."""
    ideal = dataclasses.replace(DC, model="ideal", command_ramp=ramp)
    config = EnvConfig(
        terrain=SMALL,
        control_dt=4e-3,
        episode_seconds=1.0,
        action="torque",
        reference="none",
        actuator=ideal,
        rewards=RewardWeights(forward=0.0, lateral=0.0, vertical=0.0, alive=0.0, torque=1.0),
    )
    env = BipedEnv(1, "cpu", config)
    env.reset(seed=3)
    w = np.ones(4) if ramp == 0.0 else np.minimum(1.0, np.arange(1, 5) * 1e-3 / ramp)
    previous = 0.0
    for a in (0.5, -0.5):
        info = env.step(torch.full((1, 7), a))[-1]
        expected = np.mean((previous + w * (a - previous)) ** 2)
        assert -info["reward_terms"]["torque"].item() == pytest.approx(expected, rel=1e-5)
        previous = a


@pytest.mark.parametrize("ramp, match", [(-0.01, "command_ramp=-0.01"), (float("nan"), "command_ramp=nan")])
def test_bad_command_ramp_is_named(ramp, match):
    with pytest.raises(ValueError, match=match):
        dataclasses.replace(DC, command_ramp=ramp)


def test_command_ramp_longer_than_a_control_step_is_refused():
    with pytest.raises(ValueError, match=r"actuator.command_ramp=0.03 s is longer than a control step"):
        EnvConfig(actuator=dataclasses.replace(DC, command_ramp=0.03))
