"""Cycloid, leg kinematics, gait reference and PD tracking of :mod:`warpbiped.robot.gait`."""

import math
import warnings

import pytest
import torch

from warpbiped.robot import RobotConfig
from warpbiped.robot.gait import (
    GaitConfig,
    GaitReference,
    cycloid,
    leg_fk,
    leg_ik,
    standing_pose,
)

ROBOT = RobotConfig()
THIGH, SHANK = ROBOT.thigh_length, ROBOT.shank_length
GAIT = GaitConfig()


def cycle_times(samples=2001):
    return torch.linspace(0.0, GAIT.period, samples, dtype=torch.float64)


def legs(q):
    """Split joint angles ``(..., 7)`` into (hip, knee, ankle), each ``(..., 2)`` [left, right]."""
    leg = q[..., 1:].unflatten(-1, (2, 3))
    return leg[..., 0], leg[..., 1], leg[..., 2]


@pytest.mark.parametrize("pitch", [0.0, 0.3, -0.2])
def test_ik_fk_round_trip_over_workspace(pitch):
    distance = torch.linspace(0.01, THIGH + SHANK - 1e-4, 60, dtype=torch.float64)
    direction = torch.linspace(-math.pi, math.pi, 73, dtype=torch.float64)
    distance, direction = torch.meshgrid(distance, direction, indexing="ij")
    x, z = distance * torch.sin(direction), -distance * torch.cos(direction)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        hip, knee, ankle = leg_ik(x, z, THIGH, SHANK, pitch)
    fk_x, fk_z = leg_fk(hip, knee, THIGH, SHANK, pitch)
    assert torch.hypot(fk_x - x, fk_z - z).max() < 1e-6
    assert (knee >= 0.0).all()
    assert torch.allclose(pitch + hip + knee + ankle, torch.zeros_like(x), atol=1e-12)


def test_ik_clamps_out_of_reach_with_a_warning():
    x = torch.tensor([1.0, 0.0, 0.3], dtype=torch.float64)
    z = torch.tensor([-1.0, 0.0, -0.1], dtype=torch.float64)
    with pytest.warns(UserWarning, match="out of reach"):
        hip, knee, ankle = leg_ik(x, z, THIGH, SHANK)
    assert torch.isfinite(torch.stack((hip, knee, ankle))).all()
    fk_x, fk_z = leg_fk(hip, knee, THIGH, SHANK)
    reach = torch.hypot(fk_x, fk_z)
    assert reach[0] == pytest.approx(THIGH + SHANK, abs=1e-5)
    assert reach[1] == pytest.approx(0.0, abs=1e-5)
    assert torch.atan2(fk_x[0], fk_z[0]) == pytest.approx(math.atan2(1.0, -1.0))
    assert reach[2] == pytest.approx(math.hypot(0.3, 0.1))  # in reach: untouched


def test_cycloid_starts_and_ends_at_rest():
    length, height, du = 0.4, 0.04, 1e-6
    for u in (0.0, 1.0):
        x0, z0 = cycloid(u, length, height)
        x1, z1 = cycloid(u + du, length, height)
        assert abs(x1 - x0) / du < 1e-4 and abs(z1 - z0) / du < 1e-4
    assert cycloid(0.0, length, height) == (0.0, 0.0)
    assert cycloid(1.0, length, height) == pytest.approx((length, 0.0))
    u = torch.linspace(0.0, 1.0, 1001, dtype=torch.float64)
    x, z = cycloid(u, length, height)
    assert z.max() == pytest.approx(height) and u[z.argmax()] == pytest.approx(0.5)
    assert (x.diff() >= 0.0).all()


def test_gait_stays_within_joint_limits():
    q = GaitReference().positions(cycle_times())
    for joint, (low, high) in enumerate(ROBOT.joint_limits_rad()):
        assert low <= q[:, joint].min() and q[:, joint].max() <= high


def test_feet_stay_flat_and_follow_the_path():
    reference = GaitReference()
    t = cycle_times()
    hip, knee, ankle = legs(reference.positions(t))
    assert torch.allclose(hip + knee + ankle, torch.zeros_like(hip), atol=1e-12)
    x, z = leg_fk(hip, knee, THIGH, SHANK)
    target_x, target_z = reference.ankle_targets(t)
    assert torch.hypot(x - target_x, z - target_z).max() < 1e-6
    ankle_height = z + GAIT.hip_height  # above the ground
    assert ankle_height.min() == pytest.approx(ROBOT.foot_size[2])
    assert ankle_height.max() == pytest.approx(ROBOT.foot_size[2] + GAIT.step_height, abs=1e-5)


def test_stance_foot_rests_on_the_ground():
    reference = GaitReference()
    t = cycle_times()
    x, z = reference.ankle_targets(t)
    ground_x = x + GAIT.speed * t[:, None]  # hips move at the walking speed
    stance = z == z.min()
    assert stance.float().mean() == pytest.approx(1.0 - GAIT.swing_duration / GAIT.period, abs=1e-3)
    for leg in range(2):  # the cycle starts mid-stance: two stance intervals, one stride apart
        resting = ground_x[stance[:, leg], leg]
        moves = resting.diff().abs()
        assert ((moves < 1e-9) | ((moves - GAIT.step_length).abs() < 1e-9)).all()
        assert (moves > 1e-9).sum() == 1
    assert stance.any(dim=1).all()  # never both feet in the air
    assert stance.all(dim=1).float().mean() == pytest.approx(GAIT.double_support, abs=3e-3)


def test_legs_alternate_and_batched_phases_match_single_worlds():
    reference = GaitReference()
    t = torch.tensor([0.0, 0.13, 0.61, 7.9, -0.4])
    q = reference.positions(t)
    for world in range(len(t)):
        assert torch.allclose(q[world], reference.positions(t[world : world + 1])[0])
    shifted = reference.positions(t + GAIT.step_duration)
    assert torch.allclose(shifted[:, 1:4], q[:, 4:7], atol=1e-5)
    assert torch.allclose(q[:, 0], torch.full_like(t, GAIT.torso_pitch))


def test_reference_velocities_match_positions():
    reference = GaitReference()
    t = cycle_times()
    dt = 1e-7
    expected = (reference.positions(t + dt) - reference.positions(t - dt)) / (2.0 * dt)
    # The 1 ms central difference smooths the accelerations' jumps at lift-off and touch-down by ~0.02 rad/s.
    tolerance = 0.01 * expected.abs().max()
    assert torch.allclose(reference.velocities(t), expected, atol=tolerance)
    late = reference.velocities((t + 100.0 * GAIT.period).float())  # in float32
    assert torch.allclose(late.double(), expected, atol=tolerance)


def test_standing_pose():
    assert torch.equal(standing_pose(), torch.zeros(7))
    pose = standing_pose(crouch=0.03)
    hip, knee, ankle = legs(pose)
    x, z = leg_fk(hip, knee, THIGH, SHANK)
    assert torch.allclose(x, torch.zeros(2), atol=1e-6)
    assert torch.allclose(-z, torch.full((2,), THIGH + SHANK - 0.03), atol=1e-6)
    assert torch.allclose(hip + knee + ankle, torch.zeros(2), atol=1e-6) and (knee > 0.0).all()


def test_unreachable_gait_warns_at_construction():
    with pytest.warns(UserWarning, match="out of reach"):
        GaitReference(GaitConfig(hip_height=0.6))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        GaitReference()


@pytest.mark.cuda
@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs CUDA")
def test_reference_runs_on_cuda_without_host_sync():
    reference = GaitReference()
    t = torch.rand(64, device="cuda")
    torch.cuda.set_sync_debug_mode("error")
    try:
        q_ref, qd_ref = reference.positions(t), reference.velocities(t)
    finally:
        torch.cuda.set_sync_debug_mode("default")
    assert q_ref.device.type == "cuda"
    assert torch.allclose(q_ref.cpu(), reference.positions(t.cpu()), atol=1e-5)
    assert torch.allclose(qd_ref.cpu(), reference.velocities(t.cpu()), atol=1e-3)


def test_swing_progress_marks_each_swing_and_the_table_samples_one_period():
    reference = GaitReference()
    t = cycle_times()
    u = reference.swing_progress(t)
    _, z = reference.ankle_targets(t)
    swinging = u >= 0.0
    assert (swinging | (z == z.min())).all()  # a foot off the ground is in swing
    assert ((u == -1.0) | ((0.0 <= u) & (u < 1.0))).all()
    assert swinging.float().mean() == pytest.approx(GAIT.swing_duration / GAIT.period, abs=1e-3)
    assert not swinging.all(dim=1).any()  # never both legs in swing
    q, qd, swing = reference.table(100)
    assert q.shape == qd.shape == (100, 7) and swing.shape == (100, 2)
    sample_t = torch.arange(100, dtype=torch.float64) * (GAIT.period / 100)
    assert torch.allclose(torch.from_numpy(q), reference.positions(sample_t))
    assert torch.equal(torch.from_numpy(swing), reference.swing_progress(sample_t))
