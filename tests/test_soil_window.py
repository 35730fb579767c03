"""The moving soil window and the ground shapes (CPU): a long drag against a fixed grid, recycled rows,
ruts, masked resets, slopes and rough fields, and a robot standing on a slope."""

import dataclasses
import math

import numpy as np
import pytest
import torch
import warp as wp
from newton import GeoType

from warpbiped.env import BipedEnv, EnvConfig
from warpbiped.kernels import bevameter as plate_kernels
from warpbiped.soil import SOIL_PRESETS
from warpbiped.soil.ground import Ground, GroundConfig
from warpbiped.soil.terrain import MAX_WINDOW_SHIFT, ContactShapes, Terrain, TerrainConfig

DT = 1e-3
HALF = (0.045, 0.03, 0.01)
"""Half extents of the 9 x 6 x 2 cm plate [m]."""


class Plate:
    """One kinematic box plate (body 0) over one world of soil; the window follows the plate when asked."""

    def __init__(self, config: TerrainConfig, ground=GroundConfig(), num_worlds=1):
        shapes = ContactShapes.from_arrays(
            body=list(range(num_worlds)),
            transform=[[0, 0, 0, 0, 0, 0, 1]] * num_worlds,
            shape_type=[int(GeoType.BOX)] * num_worlds,
            scale=[HALF] * num_worlds,
            shape_ids=[[w] for w in range(num_worlds)],
            device="cpu",
        )
        self.terrain = Terrain(
            num_worlds, shapes, SOIL_PRESETS["soft"], config, "cpu", ground=ground, anchor_bodies=range(num_worlds)
        )
        self.body_q = wp.zeros(num_worlds, dtype=wp.transform, device="cpu")
        self.body_qd = wp.zeros(num_worlds, dtype=wp.spatial_vector, device="cpu")
        self.body_com = wp.zeros(num_worlds, dtype=wp.vec3, device="cpu")
        self.body_f = wp.zeros(num_worlds, dtype=wp.spatial_vector, device="cpu")

    def step(self, x, y, bottom, velocity=(0.0, 0.0, 0.0), follow=False, body=0):
        """Place plate ``body`` with its sole at ``bottom``, (follow,) step the soil; the wrench [N, N m]."""
        q, qd = self.body_q.numpy(), self.body_qd.numpy()
        q[body] = (x, y, bottom + HALF[2], 0, 0, 0, 1)
        qd[body] = (*velocity, 0, 0, 0)
        self.body_q.assign(q)
        self.body_qd.assign(qd)
        if follow:
            self.terrain.follow(self.body_q)
        self.body_f.zero_()
        self.terrain.step(self.body_q, self.body_qd, self.body_com, self.body_f, DT)
        return self.body_f.numpy()[body]


def drag_forces(config: TerrainConfig, follow: bool, distance: float, drift_y: float, speed: float = 2.0):
    """Press the plate 1 cm, then drag it ``distance`` along x (and ``drift_y`` along y); force per step
    (steps, 3), recorded on the device."""
    rig = Plate(config)
    depth, push = 0.01, 0.01
    for k in range(int(round(depth / (push * DT)))):
        rig.step(0.0, 0.0, -push * DT * (k + 1), (0.0, 0.0, -push), follow)
    steps = int(round(distance / (speed * DT)))
    vy = drift_y / distance * speed
    history = wp.zeros((steps, 5), dtype=float, device="cpu")
    q, qd = rig.body_q.numpy(), rig.body_qd.numpy()
    for k in range(steps):
        q[0] = (speed * DT * (k + 1), vy * DT * (k + 1), -depth + HALF[2], 0, 0, 0, 1)
        qd[0] = (speed, vy, 0.0, 0, 0, 0)
        rig.body_q.assign(q)
        rig.body_qd.assign(qd)
        if follow:
            rig.terrain.follow(rig.body_q)
        rig.terrain.step(rig.body_q, rig.body_qd, rig.body_com, rig.body_f, DT)
        wp.launch(plate_kernels.record_plate, 1, inputs=[rig.body_q, rig.body_f, k, history], device="cpu")
    return history.numpy()[:, 2:], rig


def test_a_20_m_drag_in_a_moving_window_matches_a_fixed_grid():
    origin = (-0.5, -0.5)
    fixed = TerrainConfig(length=20.6, width=1.2, origin=origin)  # holds the whole drag, never moves
    moving = TerrainConfig(length=0.6, width=0.3, origin=origin)  # follows the plate
    f_fixed, _ = drag_forces(fixed, follow=False, distance=20.0, drift_y=0.5)
    f_moving, rig = drag_forces(moving, follow=True, distance=20.0, drift_y=0.5)
    assert np.abs(f_fixed[:, 2]).min() > 0.5 * 9.81  # the plate stayed loaded throughout
    np.testing.assert_allclose(f_moving, f_fixed, rtol=1e-5, atol=1e-5 * np.abs(f_fixed).max())
    start = rig.terrain.window_start()[0]
    assert start[0] > 19.0 / 0.01 and start[1] > 0.4 / 0.01  # it moved along and across


def test_recycled_rows_ahead_are_fresh_soil_at_their_ground_level():
    ground = GroundConfig(kind="slope", slope_deg=10.0)
    rig = Plate(TerrainConfig(length=0.6, width=0.3, origin=(0.0, 0.0)), ground)
    rig.terrain.reset(body_q=rig.body_q)
    for k in range(60):  # a stamp, then walk the plate 30 cm forward above the ground
        x = 0.005 * k
        rig.step(x, 0.0, math.tan(math.radians(10.0)) * x + (-0.01 if k < 5 else 0.05), follow=True)
    nodes = rig.terrain.nodes(0)
    xs, ys = rig.terrain.node_xy(0)
    x_grid = np.broadcast_to(xs[:, None], nodes.shape)
    np.testing.assert_allclose(nodes["z0"], math.tan(math.radians(10.0)) * x_grid, atol=1e-5)
    ahead = xs > 0.1  # rows that entered the window as it moved
    assert ahead.sum() >= 25
    np.testing.assert_array_equal(nodes["level"][ahead], nodes["z0"][ahead])
    assert (nodes["plastic"][ahead] == 0).all() and (nodes["yield_pressure"][ahead] == 0).all()


def test_a_rut_stays_inside_the_window_and_is_recycled_after_it():
    config = TerrainConfig(length=0.6, width=0.3, behind_fraction=0.5, origin=(0.0, 0.0))
    rig = Plate(config)
    rig.terrain.reset(body_q=rig.body_q)
    for k in range(20):  # stamp 2 cm deep at x = 0
        rig.step(0.0, 0.0, -0.001 * (k + 1), (0.0, 0.0, -1.0))

    def rut_depth():
        nodes = rig.terrain.nodes(0)
        xs, _ = rig.terrain.node_xy(0)
        under = np.abs(xs) < 0.04
        return (nodes["z0"] - nodes["level"])[under].max() if under.any() else None

    assert rut_depth() == pytest.approx(0.02, abs=1e-3)
    x = 0.0
    while x < 0.25:  # the plate lifts off and moves on: the rut is still 5 cm or more behind it
        x += 0.01
        rig.step(x, 0.0, 0.1, follow=True)
    assert rut_depth() == pytest.approx(0.02, abs=1e-3)
    for _ in range(20):  # now the window's back edge has passed x = 0
        x += 0.01
        rig.step(x, 0.0, 0.1, follow=True)
    assert rut_depth() is None
    assert (rig.terrain.sinkage() == 0).all()  # its slots hold fresh soil ahead


def test_a_window_moves_at_most_max_shift_per_follow():
    rig = Plate(TerrainConfig(length=0.6, width=0.3, origin=(0.0, 0.0)))
    start = rig.terrain.window_start()[0].copy()
    rig.step(5.0, 0.15, 0.2, follow=True)  # the window stays centred across y
    np.testing.assert_array_equal(rig.terrain.window_start()[0] - start, (MAX_WINDOW_SHIFT, 0))


def test_reset_changes_only_the_masked_worlds():
    rig = Plate(TerrainConfig(length=0.6, width=0.3, origin=(0.0, 0.0)), num_worlds=3)
    for body in range(3):
        for k in range(10):
            rig.step(0.1 * body, 0.0, -0.002 * (k + 1), (0.0, 0.0, -1.0), body=body)
    before = rig.terrain.grid.node.numpy().copy()
    rig.terrain.reset(np.array([False, True, False]), rig.body_q)
    after = rig.terrain.grid.node.numpy()
    np.testing.assert_array_equal(after[[0, 2]], before[[0, 2]])
    assert (before[1]["level"] < 0).any() and (rig.terrain.sinkage()[1] == 0).all()


def test_slope_and_rough_ground_levels():
    slope = Ground(2, GroundConfig(kind="slope", slope_deg=-20.0, height=0.1))
    x = np.linspace(-3, 3, 7)
    np.testing.assert_allclose(slope.level(1, x, 0.4), 0.1 + math.tan(math.radians(-20.0)) * x, rtol=1e-5)

    rough = GroundConfig(kind="rough", amplitude=0.03, wavelength=0.5, seed=7)
    ground = Ground(3, rough)
    xs, ys = np.meshgrid(np.linspace(0, 40, 400), np.linspace(-20, 20, 400))
    z = ground.level(0, xs, ys)
    assert abs(z.mean()) < 0.1 * 0.03
    assert z.std() == pytest.approx(0.03, rel=0.1)
    np.testing.assert_array_equal(Ground(3, rough).level(2, xs, ys), ground.level(2, xs, ys))  # same seed
    assert not np.allclose(ground.level(1, xs, ys), z)  # each world its own field
    other = Ground(1, dataclasses.replace(rough, seed=8)).level(0, xs, ys)
    assert not np.allclose(other, z)
    # smooth: its slopes are those of waves no shorter than half the wavelength, rms sqrt(sum a^2 k^2 / 2)
    waves = rough.waves(0)
    assert (2 * math.pi / np.hypot(waves[:, 0], waves[:, 1]) >= 0.5 * 0.5).all()
    slope_x = np.diff(z, axis=1) / (xs[0, 1] - xs[0, 0])
    expected = math.sqrt(np.sum(waves[:, 3] ** 2 * waves[:, 0] ** 2) / 2)
    assert slope_x.std() == pytest.approx(expected, rel=0.15)


def test_mixed_grounds_cycle_over_the_worlds():
    grounds = (GroundConfig(), GroundConfig(kind="slope", slope_deg=5.0))
    ground = Ground(4, grounds)
    np.testing.assert_allclose(
        ground.level([0, 1, 2, 3], 1.0, 0.0), [0, math.tan(math.radians(5)), 0, math.tan(math.radians(5))], atol=1e-6
    )


@pytest.mark.parametrize(
    "make, match",
    [
        (lambda: GroundConfig(kind="slope", slope_deg=45.0), "slope_deg=45.0"),
        (lambda: GroundConfig(kind="rough", amplitude=-0.01), "amplitude=-0.01"),
        (lambda: GroundConfig(kind="hills"), "kind='hills'"),
        (lambda: TerrainConfig(length=0.0), "length=0.0"),
        (lambda: TerrainConfig(width=-1.0), "width=-1.0"),
        (lambda: TerrainConfig(behind_fraction=1.0), "behind_fraction=1.0"),
        (lambda: BipedEnv(1, "cpu", EnvConfig(terrain=TerrainConfig(length=0.8))), "length behind the robot"),
        (lambda: BipedEnv(1, "cpu", EnvConfig(terrain=TerrainConfig(width=0.15))), "half width"),
        (lambda: BipedEnv(1, "cpu", EnvConfig(soil="lete_sand", physics_dt=2e-3)), "left_foot.*largest stable dt"),
    ],
)
def test_bad_windows_and_grounds_raise(make, match):
    with pytest.raises(ValueError, match=match):
        make()


def pelvis_drop(ground: GroundConfig, seconds=0.6):
    env = BipedEnv(
        1,
        "cpu",
        EnvConfig(gait="stand", ground=ground, terrain=TerrainConfig(length=1.2, width=0.4, behind_fraction=0.5)),
    )
    env.reset()
    pelvis = env.indices.pelvis_body
    start = env.state_0.body_q.numpy()[pelvis].copy()
    for _ in range(int(round(seconds / env.control_dt))):
        env.step(torch.zeros(1, 7))
    assert not env.info["episode_length"].any()  # no episode ended
    end = env.state_0.body_q.numpy()[pelvis]
    height = [p[0, 2] - env.ground.level(0, p[0, 0], p[0, 1]) for p in (start, end)]  # above the local ground
    return height[0] - height[1], start


def test_standing_on_a_slope_sinks_as_on_flat_ground():
    """Both soles settle as deep below the local ground (0.6 s: the PD-held robot later tips down the slope)."""
    flat, _ = pelvis_drop(GroundConfig())
    raised, start = pelvis_drop(GroundConfig(kind="slope", slope_deg=5.0, height=0.2))
    assert start[0, 2] == pytest.approx(0.48 + 0.2 + math.tan(math.radians(5.0)) * start[0, 0], abs=2e-3)
    assert raised == pytest.approx(flat, rel=0.1)  # measured along the vertical
