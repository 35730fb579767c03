"""Passive earth pressure (Rankine) on buried box faces, on the CPU, against the closed forms written out here."""

import dataclasses
import math

import numpy as np
import pytest
from quaternions import quat_about, quat_product
from test_scm import Bodies

from warpbiped.env import EnvConfig
from warpbiped.soil import SOIL_PRESETS, SoilParams, soil_array, soil_preset
from warpbiped.soil.terrain import TerrainConfig
from warpbiped.train.config import apply_overrides

DT = 1e-3
CONFIG = TerrainConfig(spacing=0.01, length=0.4, width=0.4, origin=(0.0, 0.0))
PLATE = (0.002, 0.05, 0.15)
"""Half extents [m] of the vertical plate: 4 mm thick along x (between two node lines: no SCM ray meets it), 10 cm
wide along y, 30 cm tall."""
CENTRE = (0.205, 0.205)
"""Plate centre (x, y) [m], half a spacing off the node lines."""
DEPTH = 0.1
"""Depth [m] of the plate's bottom below the surface (z0 = 0)."""
SANDS = {
    "c=0": SoilParams(cohesion=0.0, friction_deg=30.0, unit_weight=15e3),
    "c>0": SoilParams(cohesion=2e3, friction_deg=35.0, unit_weight=16e3),
}


def rankine(soil, width, depth):
    """F = w (K_p gamma h^2 / 2 + 2 c sqrt(K_p) h) [N] and the depth of its centre of pressure [m] below the
    surface, (K_p gamma h^3 / 3 + c sqrt(K_p) h^2) / (F / w)."""
    k_p = math.tan(math.radians(45.0 + soil.friction_deg / 2.0)) ** 2
    load = k_p * soil.unit_weight * depth**2 / 2.0 + 2.0 * soil.cohesion * math.sqrt(k_p) * depth
    moment = k_p * soil.unit_weight * depth**3 / 3.0 + soil.cohesion * math.sqrt(k_p) * depth**2
    return width * load, moment / load


class Rig(Bodies):
    """Kinematic boxes, one body each, one world each: body_q / body_qd set by hand, as in Newton's state."""

    def __init__(self, soils, half=PLATE, config=CONFIG, inv_mass=None):
        n = len(soils)
        super().__init__([half] * n, list(range(n)), list(soils), config, inv_mass=inv_mass)

    def move(self, velocity, steps=3, rotation=(0.0, 0.0, 0.0, 1.0), depth=DEPTH):
        """The plate (bottom ``depth`` below the surface) moving at ``velocity`` for ``steps`` steps; the
        wrench of the last, (body, 6)."""
        for k in range(steps):
            self.q[:, :3] = np.array([*CENTRE, PLATE[2] - depth]) + np.asarray(velocity) * DT * k
            self.q[:, 3:] = rotation
            self.qd[:, :3] = velocity
            wrench = self.step()
        return wrench


@pytest.fixture(scope="module")
def rig():
    return Rig(SANDS.values())


@pytest.mark.parametrize("direction", [1.0, -1.0])
def test_plate_pushed_along_its_normal_meets_the_rankine_force(rig, direction):
    """A 10 cm wide plate 10 cm deep moved at 1 cm/s along x: F_x = -sign(v) w (K_p gamma h^2 / 2 + 2 c sqrt(K_p) h),
    from the leading face alone (the trailing face moves out of the soil), at the centre of pressure."""
    wrench = rig.move((0.01 * direction, 0.0, 0.0))
    for world, soil in enumerate(SANDS.values()):
        force, cop_depth = rankine(soil, 2 * PLATE[1], DEPTH)
        assert -direction * wrench[world, 0] == pytest.approx(force, rel=0.02)
        np.testing.assert_allclose(wrench[world, 1:3], 0.0, atol=1e-6 * force)
        lever = -cop_depth - (PLATE[2] - DEPTH)  # centre of pressure below the centre of mass
        assert wrench[world, 4] == pytest.approx(lever * wrench[world, 0], rel=0.02)  # torque_y = r_z F_x


def test_plate_moving_in_its_own_plane_meets_only_its_thin_edge(rig):
    """Moved along y, the plate's broad faces slide (v_n = 0): only the 4 mm leading edge pushes, -t (...)."""
    wrench = rig.move((0.0, 0.01, 0.0))
    for world, soil in enumerate(SANDS.values()):
        assert -wrench[world, 1] == pytest.approx(rankine(soil, 2 * PLATE[0], DEPTH)[0], rel=0.02)
        assert wrench[world, 0] == 0.0


def test_faces_moving_out_of_the_soil_get_nothing(rig):
    """Pulled straight up, or not moving at all, no face moves into the soil: no force (never a pull)."""
    np.testing.assert_array_equal(rig.move((0.0, 0.0, 0.01)), 0.0)
    np.testing.assert_array_equal(rig.move((0.0, 0.0, 0.0)), 0.0)


def test_a_yawed_plate_is_pushed_back_along_its_normal(rig):
    """Yawed 30 deg and moved along its normal n, the plate meets the same force, along -n (what it adds to the
    SCM's own wrench: the rotated sole now covers nodes)."""
    yaw = math.radians(30.0)
    normal = np.array([math.cos(yaw), math.sin(yaw), 0.0])
    motion = dict(velocity=0.01 * normal, rotation=quat_about(2, yaw))
    scm_only = Rig(SANDS.values(), config=dataclasses.replace(CONFIG, earth_pressure=False))
    wrench = rig.move(**motion) - scm_only.move(**motion)
    for world, soil in enumerate(SANDS.values()):
        expected = -rankine(soil, 2 * PLATE[1], DEPTH)[0] * normal
        np.testing.assert_allclose(wrench[world, :3], expected, rtol=0.02, atol=1e-4 * np.linalg.norm(expected))


def test_the_force_is_mobilised_with_the_speed():
    """F = F_rankine min(1, v_n / v_ref): kinematic, v_ref = 1 mm/s; a 1 kg plate, v_ref = F_rankine dt / m, so the
    damping F / v_n stays at m / dt."""
    soil = SANDS["c=0"]
    full = rankine(soil, 2 * PLATE[1], DEPTH)[0]
    kinematic = Rig([soil])
    assert -kinematic.move((0.4e-3, 0.0, 0.0))[0, 0] == pytest.approx(0.4 * full, rel=0.02)
    mass = 1.0
    free = Rig([soil], inv_mass=[1.0 / mass])
    v_ref = full * DT / mass  # 22.5 mm/s for 22.5 N
    assert -free.move((0.5 * v_ref, 0.0, 0.0))[0, 0] == pytest.approx(mass / DT * 0.5 * v_ref, rel=0.02)
    assert -free.move((2.0 * v_ref, 0.0, 0.0))[0, 0] == pytest.approx(full, rel=0.02)


OLD_FORCES = np.array(
    [
        [-1.0193633, -0.41432932, 15.583252, 0.033682816, 0.14490139, -0.0036209372],
        [-124.1565, -42.347088, 1992.1313, 5.8538866, 23.557163, -0.46931949],
    ],
    dtype=np.float32,
)
"""The wrenches (force, torque) of :func:`dragged_box` as the SCM's node law gives them (CPU): F_z as before the
earth pressure existed (commit 9ce9f48), the shear as the Janosi build-up gives it without the damping it had."""


def dragged_box(earth_pressure):
    """A 9 x 6 x 2 cm box 2 cm deep, dragged diagonally down while it yaws and pitches for 30 steps, on bulldozing
    soft soil (world 0) and on LETE sand (world 1, contact patches): the last step's wrenches, (world, 6)."""
    config = TerrainConfig(spacing=0.01, length=0.4, width=0.3, origin=(0.0, 0.0), earth_pressure=earth_pressure)
    rig = Rig([SOIL_PRESETS["soft"].replace(bulldozing=True), SOIL_PRESETS["lete_sand"]], (0.045, 0.03, 0.01), config)
    rig.com[:] = (0.01, 0.0, 0.005)
    velocity, omega = np.array([0.05, 0.02, -0.01]), np.array([0.0, 0.3, 0.5])
    for k in range(30):
        t = k * DT
        pitch = np.array([0, math.sin(omega[1] * t / 2), 0, math.cos(omega[1] * t / 2)])
        rig.q[:, :3] = np.array([0.1, 0.15, -0.02 + 0.01]) + velocity * t
        rig.q[:, 3:] = quat_product(quat_about(2, omega[2] * t), pitch)
        rig.qd[:, :3], rig.qd[:, 3:] = velocity, omega
        wrench = rig.step()
    return wrench


def test_without_earth_pressure_the_forces_are_the_old_ones_bit_for_bit():
    np.testing.assert_array_equal(dragged_box(earth_pressure=False), OLD_FORCES)
    with_earth = dragged_box(earth_pressure=True)
    assert np.all(with_earth[:, 0] < OLD_FORCES[:, 0])  # the leading faces push back along -x


@pytest.mark.parametrize("value", [-1.0, float("nan"), float("inf")])
def test_a_bad_unit_weight_is_a_value_error_naming_it(value):
    with pytest.raises(ValueError, match="unit_weight"):
        SoilParams(unit_weight=value)


def test_unit_weight_reaches_the_soil_spec_and_the_kernels():
    soil = soil_preset("soft:unit_weight=12000")
    assert soil == SOIL_PRESETS["soft"].replace(unit_weight=12000.0)
    packed = soil_array([soil, SOIL_PRESETS["lete_sand"]], 2, "cpu").numpy()
    np.testing.assert_allclose(packed["unit_weight"], [12000.0, 16000.0])
    np.testing.assert_allclose(packed["passive_coefficient"], [3.0, math.tan(math.radians(45 + 31.1 / 2)) ** 2])


def test_earth_pressure_is_a_run_setting():
    env = apply_overrides({"env": EnvConfig()}, ["env.terrain.earth_pressure=false"])["env"]
    assert env.terrain.earth_pressure is False and EnvConfig().terrain.earth_pressure is True
    with pytest.raises(ValueError, match="earth_pressure"):
        TerrainConfig(earth_pressure="no")
