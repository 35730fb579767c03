"""SCM kernel tests on the CPU, each against numbers computed here from the spec's formulas."""

import math
import re

import numpy as np
import pytest
import warp as wp
from newton import GeoType

from warpbiped.soil import SOIL_PRESETS, SoilParams, soil_preset
from warpbiped.soil.terrain import ContactShapes, Terrain, TerrainConfig

DT = 1e-3
SPACING = 0.01
CONFIG = TerrainConfig(spacing=SPACING, length=0.6, width=0.3, origin=(0.0, 0.0), earth_pressure=False)
"""The node law alone: no earth pressure on the boxes' side faces (tests/test_earth_pressure.py)."""
COHESIVE = SoilParams(k_phi=0.2e6, k_c=2e4, n=1.1)


class Bodies:
    """Kinematic boxes, one body each, placed by hand: arrays laid out as Newton's state."""

    def __init__(
        self, half_extents, world_of_body, soil, config=CONFIG, shape_types=None, com=None, inv_mass=None, device="cpu"
    ):
        n = len(half_extents)
        num_worlds = max(world_of_body) + 1
        ids = [[s for s in range(n) if world_of_body[s] == w] for w in range(num_worlds)]
        types = shape_types or [int(GeoType.BOX)] * n
        self.shapes = ContactShapes.from_arrays(
            body=list(range(n)),
            transform=[[0, 0, 0, 0, 0, 0, 1]] * n,
            shape_type=types,
            scale=half_extents,
            shape_ids=ids,
            device=device,
            body_inv_mass=inv_mass,
        )
        self.device = device
        self.terrain = Terrain(num_worlds, self.shapes, soil, config, device)
        self.q = np.tile(np.array([0, 0, 0, 0, 0, 0, 1], dtype=np.float32), (n, 1))
        self.qd = np.zeros((n, 6), dtype=np.float32)
        self.com = np.zeros((n, 3), dtype=np.float32) if com is None else np.asarray(com, dtype=np.float32)
        self.body_f = wp.zeros(n, dtype=wp.spatial_vector, device=device)

    def step(self):
        self.body_f.zero_()
        self.terrain.step(
            wp.array(self.q, dtype=wp.transform, device=self.device),
            wp.array(self.qd, dtype=wp.spatial_vector, device=self.device),
            wp.array(self.com, dtype=wp.vec3, device=self.device),
            self.body_f,
            DT,
        )
        return self.body_f.numpy()

    def press(self, body, xy, bottom_path, half_z, velocity=(0.0, 0.0, 0.0)):
        """Move ``body`` along the sole heights ``bottom_path``, one step each; the wrench after the last."""
        for bottom in bottom_path:
            self.q[body, :3] = (xy[0], xy[1], bottom + half_z)
            self.qd[body, :3] = velocity
            f = self.step()
        return f


def plate_centre(n_x, n_y, first=(5, 5)):
    """Centre of a plate that covers n_x x n_y nodes starting at node ``first`` (edges between nodes)."""
    return (SPACING * (first[0] + 0.5 * (n_x - 1)), SPACING * (first[1] + 0.5 * (n_y - 1)))


def slow_push(depth, speed=0.01):
    """Sole heights of a push from the surface to ``depth`` at ``speed``."""
    steps = int(round(depth / (speed * DT)))
    return -speed * DT * np.arange(1, steps + 1)


@pytest.mark.parametrize("soil_name", ["soft", "lete_sand"])
def test_pressure_sinkage_matches_bekker(soil_name):
    """p(s) = (k_c / b + k_phi) s^n + R v for a 9 x 6 cm plate at 1 cm grid (k_c = 0 and k_c > 0)."""
    soil = SOIL_PRESETS[soil_name]
    b = 0.09 * 0.06 / (0.09 + 0.06)
    rig = Bodies([(0.045, 0.03, 0.01)], [0], soil)
    path = slow_push(0.05)
    f = rig.press(0, plate_centre(9, 6), path, 0.01, velocity=(0, 0, -0.01))
    expected = (soil.k_c / b + soil.k_phi) * 0.05**soil.n + soil.damping * 0.01
    assert f[0, 2] / (0.09 * 0.06) == pytest.approx(expected, rel=0.02)


def test_unload_reload_slope_is_elastic_stiffness():
    soil = SOIL_PRESETS["soft"]
    rig = Bodies([(0.045, 0.03, 0.01)], [0], soil)
    xy = plate_centre(9, 6)
    area = 0.09 * 0.06
    p_loaded = rig.press(0, xy, slow_push(0.04), 0.01)[0, 2] / area
    lift = 2e-5
    p_unloaded = rig.press(0, xy, [-0.04 + lift], 0.01)[0, 2] / area
    assert (p_loaded - p_unloaded) / lift == pytest.approx(soil.elastic, rel=0.02)
    p_reloaded = rig.press(0, xy, [-0.04], 0.01)[0, 2] / area
    assert p_reloaded == pytest.approx(p_loaded, rel=1e-3)
    assert p_loaded == pytest.approx(soil.k_phi * 0.04**soil.n, rel=0.02)  # yield memory kept


HALF_PRECISION = 2e-3
"""Relative tolerance of the per-node sigma and tau outputs, stored in half precision (2^-11 each)."""


def _drag(soil, path, probe_at=()):
    """Sink a 9 x 6 cm plate 1 cm, then move it along the (dx, dy) offsets of ``path``, one step each, at the
    velocity of each move; (offset, sigma, tau, J) of a node near the plate's front at each ``probe_at`` step."""
    config = TerrainConfig(spacing=SPACING, length=1.0, width=0.3, origin=(0, 0))
    rig = Bodies([(0.045, 0.03, 0.01)], [0], soil, config=config)
    x0, y0 = plate_centre(9, 6)
    rig.press(0, (x0, y0), slow_push(0.01), 0.01)
    front_node = (5 + 8, 5 + 2)  # under the plate from the start until d = 8.5 cm
    samples = []
    previous = np.zeros(2)
    for k, offset in enumerate(np.asarray(path), start=1):
        velocity = (offset - previous) / DT
        previous = offset
        rig.press(0, (x0 + offset[0], y0 + offset[1]), [-0.01], 0.01, velocity=(*velocity, 0))
        if k in probe_at:
            t = rig.terrain
            shear_disp = t.nodes(0)[front_node]["shear_disp"].copy()  # nodes() is a view of the CPU array
            samples.append((offset, t.pressure()[0][front_node], t.shear_stress()[0][front_node], shear_disp))
    return samples


def _straight(distance, speed=0.05, direction=(1.0, 0.0), start=(0.0, 0.0)):
    """Offsets of a drag at ``speed`` along ``direction`` from ``start``, one per step."""
    steps = int(round(distance / (speed * DT)))
    return np.asarray(start) + np.outer(speed * DT * np.arange(1, steps + 1), direction)


def _tau_max(soil, sigma):
    return soil.cohesion + sigma * math.tan(math.radians(soil.friction_deg))


def test_janosi_build_up():
    """A node under the plate from the start, dragged at v: J = K (1 - exp(-d / K)) exactly (integrated over
    each step), and tau = tau_max J / K: the Janosi-Hanamoto curve, undamped while J builds up."""
    soil = SOIL_PRESETS["lete_sand"]
    speed, k = 0.05, soil.janosi
    for (d, _), sigma, tau, shear_disp in _drag(soil, _straight(0.008, speed), probe_at=(20, 60, 100, 160)):
        assert shear_disp[0] == pytest.approx(k * (1 - math.exp(-d / k)), rel=1e-4) and shear_disp[1] == 0
        assert tau == pytest.approx(_tau_max(soil, sigma) * (1 - math.exp(-d / k)), rel=HALF_PRECISION)


def test_mohr_coulomb_limit():
    """After sliding 40 K the shear stress is the Mohr-Coulomb limit c + sigma tan phi."""
    soil = SOIL_PRESETS["lete_sand"].replace(janosi=0.001)
    ((_, sigma, tau, _),) = _drag(soil, _straight(0.04), probe_at=(800,))
    assert sigma > 0
    assert tau == pytest.approx(_tau_max(soil, sigma), rel=HALF_PRECISION)


def test_shear_displacement_reverses_and_turns():
    """J relaxes towards K v / |v| over the slip: after a slide along +x (J = K x), a slide back d' gives
    J_x = -K + 2 K exp(-d' / K) (tau reverses after K ln 2), and a slide along +y from there turns J:
    J = (J_x exp(-d / K), K (1 - exp(-d / K)))."""
    soil = SOIL_PRESETS["soft"].replace(janosi=0.004)
    k = soil.janosi
    forward = _straight(0.04)
    back = _straight(0.01, direction=(-1, 0), start=forward[-1])
    turn = _straight(0.01, direction=(0, 1), start=back[-1])
    probes = (800 + 20, 800 + 56, 800 + 200, 1000 + 40, 1000 + 200)
    samples = _drag(soil, np.concatenate([forward, back, turn]), probe_at=probes)
    for step, ((x, y), sigma, tau, shear_disp) in zip(probes, samples):
        if step <= 1000:
            d_back = 0.04 - x
            np.testing.assert_allclose(shear_disp, (k * (2 * math.exp(-d_back / k) - 1), 0), rtol=1e-3, atol=1e-7)
        else:
            j_x = k * (2 * math.exp(-0.01 / k) - 1)
            expected = (j_x * math.exp(-y / k), k * (1 - math.exp(-y / k)))
            np.testing.assert_allclose(shear_disp, expected, rtol=1e-3, atol=1e-7)
        assert tau <= _tau_max(soil, sigma) * (1 + HALF_PRECISION)
    assert abs(samples[1][3][0]) < 0.02 * k  # 2.8 mm = K ln 2 back: J (and the elastic stress) crosses zero


def test_a_turned_plate_resists_with_the_janosi_torque():
    """A 9 x 6 cm plate pressed 3 cm into soft soil, then turned about z at 0.5 rad/s: each node under it slips
    r theta along a fixed direction (r: its distance from the centre), so the yaw torque is
    T = -sum_i A sigma_i tan(phi) r_i (1 - exp(-r_i theta / K)) while every node stays under the plate (to 5 deg),
    with no net horizontal force."""
    soil = SOIL_PRESETS["soft"]
    rig = Bodies([(0.045, 0.03, 0.01)], [0], soil)
    centre = plate_centre(9, 6)
    rig.press(0, centre, slow_push(0.03), 0.01)
    omega, theta = 0.5, 0.0
    nodes = np.indices(rig.terrain.pressure()[0].shape) * SPACING
    r = np.hypot(nodes[0] - centre[0], nodes[1] - centre[1])
    for target_deg in (1, 2, 5):
        while theta < math.radians(target_deg) - 1e-9:
            theta += omega * DT
            rig.q[0, 3:] = (0, 0, math.sin(theta / 2), math.cos(theta / 2))
            rig.qd[0] = (0, 0, 0, 0, 0, omega)
            wrench = rig.step()[0].copy()
        sigma = rig.terrain.pressure()[0]
        shear = np.tan(np.radians(soil.friction_deg)) * sigma * r * (1 - np.exp(-r * theta / soil.janosi))
        assert np.count_nonzero(sigma) == 54
        assert wrench[5] == pytest.approx(-np.sum(SPACING**2 * shear), rel=2e-3)
        assert np.abs(wrench[:2]).max() < 1e-4 * wrench[2]


def test_node_state_is_one_32_byte_sector():
    rig = Bodies([(0.045, 0.03, 0.01)], [0], SOIL_PRESETS["soft"])
    assert rig.terrain.nodes().dtype.itemsize == 32


def test_wrench_is_sum_of_node_forces_off_centre():
    """Tilted plate, centre of mass 2 cm behind the geometric centre: force and torque about the COM."""
    soil = SOIL_PRESETS["soft"]
    com = [(-0.02, -0.005, 0.0)]
    rig = Bodies([(0.045, 0.03, 0.01)], [0], soil, com=com)
    angle = 0.1
    q = np.array([0, math.sin(angle / 2), 0, math.cos(angle / 2)])  # pitch about +y: front (+x) end lower
    rig.q[0, 3:] = q
    x, y = plate_centre(9, 6)
    z = 0.01 - 0.002  # sole 2 mm deep at the centre: only the front part is loaded
    rig.q[0, :3] = (x, y, z)
    rig.qd[0] = (0.01, 0.0, -0.02, 0.0, 0.3, 0.0)  # moving and turning: damping and shear both act
    f = rig.step()[0]
    t = rig.terrain
    sigma, tau = t.pressure()[0], t.shear_stress()[0]
    loaded = sigma > 0
    assert 10 < loaded.sum() < 54
    xs, ys = t.node_xy()
    X, Y = np.meshgrid(xs, ys, indexing="ij")
    p = np.stack([X, Y, t.nodes(0)["level"]], axis=-1)[loaded]
    rot = _rotation(q)
    x_com = np.array([x, y, z]) + rot @ np.array(com[0])
    v = rig.qd[0, :3] + np.cross(rig.qd[0, 3:], p - x_com)
    v_t = v * np.array([1, 1, 0])
    direction = -v_t / np.linalg.norm(v_t, axis=1, keepdims=True)  # a new contact: J and tau along v_t
    forces = SPACING**2 * (sigma[loaded][:, None] * np.array([0, 0, 1]) + tau[loaded][:, None] * direction)
    scale = np.abs(forces).sum() * HALF_PRECISION
    np.testing.assert_allclose(f[:3], forces.sum(axis=0), rtol=HALF_PRECISION, atol=scale)
    np.testing.assert_allclose(f[3:], np.cross(p - x_com, forces).sum(axis=0), rtol=HALF_PRECISION, atol=0.1 * scale)
    # the loaded front end is ahead of the COM: pressure there pitches the plate nose-up (negative about +y)
    assert f[4] < 0


def _rotation(q):
    x, y, z, w = q
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def test_two_separate_feet_make_two_patches_with_their_own_width():
    """k_c > 0: each plate's pressure uses its own b = 2 A / L."""
    plates = [(9, 6), (4, 4)]
    half = [(0.5 * SPACING * nx, 0.5 * SPACING * ny, 0.01) for nx, ny in plates]
    rig = Bodies(half, [0, 0], COHESIVE)
    centres = [plate_centre(9, 6, first=(5, 5)), plate_centre(4, 4, first=(30, 5))]
    for bottom in slow_push(0.03):
        for body in range(2):
            rig.q[body, :3] = (*centres[body], bottom + 0.01)
        f = rig.step()
    labels = rig.terrain.patches.label.numpy()[0][rig.terrain.loaded_mask()[0]]
    assert len(np.unique(labels)) == 2
    for body, (nx, ny) in enumerate(plates):
        lx, ly = nx * SPACING, ny * SPACING
        b = lx * ly / (lx + ly)
        assert f[body, 2] / (lx * ly) == pytest.approx((COHESIVE.k_c / b + COHESIVE.k_phi) * 0.03**1.1, rel=0.02)


def four_connected_minima(mask: np.ndarray) -> np.ndarray:
    """Flood fill of a ``(nx, ny)`` bool mask: each True node's smallest flat index i * ny + j over its
    4-connected component, -1 elsewhere."""
    ny = mask.shape[1]
    minimum = np.full(mask.shape, -1)
    for start in zip(*np.nonzero(mask)):
        if minimum[start] >= 0:
            continue
        component, frontier = [start], [start]
        minimum[start] = 0
        while frontier:
            i, j = frontier.pop()
            for n in ((i - 1, j), (i + 1, j), (i, j - 1), (i, j + 1)):
                if 0 <= n[0] < mask.shape[0] and 0 <= n[1] < ny and mask[n] and minimum[n] < 0:
                    minimum[n] = 0
                    component.append(n)
                    frontier.append(n)
        minimum[tuple(np.transpose(component))] = min(i * ny + j for i, j in component)
    return minimum


CUDA = pytest.param(
    "cuda:0", marks=[pytest.mark.cuda, pytest.mark.skipif(not wp.is_cuda_available(), reason="needs CUDA")]
)


@pytest.mark.parametrize("device", ["cpu", CUDA])
def test_patch_labels_are_the_connected_components(device):
    """Plates of six bodies per world: in world 0 a U, a bar across its open end (not touching it), a square
    touching the U only at a corner (diagonal: another patch) and a lone square; in world 1 a snake of five bars
    each touching the last, and a lone square. Each loaded node's label is its 4-connected component's smallest
    flat index (a flood fill of the loaded nodes), and each patch's area sum is its node count times spacing^2; on
    CUDA too, where the union-find's threads race."""
    plates = [  # nodes covered (n_x, n_y), first node, world
        ((20, 2), (5, 5), 0),
        ((2, 12), (5, 5), 0),
        ((2, 12), (23, 5), 0),
        ((20, 2), (5, 20), 0),
        ((3, 3), (25, 17), 0),
        ((3, 3), (40, 10), 0),
        ((10, 2), (5, 5), 1),
        ((2, 10), (13, 7), 1),
        ((10, 2), (15, 15), 1),
        ((2, 10), (23, 5), 1),
        ((10, 2), (25, 5), 1),
        ((3, 3), (40, 20), 1),
    ]
    half = [(0.5 * SPACING * n[0], 0.5 * SPACING * n[1], 0.01) for n, _, _ in plates]
    rig = Bodies(half, [world for _, _, world in plates], COHESIVE, device=device)
    for body, (n, first, _) in enumerate(plates):
        rig.q[body, :3] = (*plate_centre(*n, first=first), 0.0)
    rig.step()
    loaded = rig.terrain.loaded_mask()
    label, area = rig.terrain.patches.label.numpy(), rig.terrain.patches.area.numpy()
    ny = loaded.shape[2]
    for world, patches in ((0, 4), (1, 2)):
        expected = four_connected_minima(loaded[world])
        roots = np.unique(expected[loaded[world]])
        assert len(roots) == patches
        np.testing.assert_array_equal(label[world][loaded[world]], expected[loaded[world]])
        for root in roots:
            nodes = np.count_nonzero(expected == root)
            assert area[world, root // ny, root % ny] == pytest.approx(nodes * SPACING**2, rel=1e-5)


@pytest.mark.parametrize("yaw_deg,mean_tolerance", [(0, 1e-6), (30, 0.05), (45, 0.05)])
def test_patch_width_of_a_yawed_plate(yaw_deg, mean_tolerance):
    """b = 2 A / L of a 6 x 6 cm plate (0.03 m) pressed into lete_sand at yaw 0, 30, 45 deg, read back from the
    patch sums. Averaged over 4 x 4 placements within a node spacing (which nodes the plate covers varies by
    some 10 % at 45 deg) it is within 5 %; at 0 deg, exact at every placement."""
    offsets = [((a + 0.5) / 4 * SPACING, (c + 0.5) / 4 * SPACING) for a in range(4) for c in range(4)]
    config = TerrainConfig(spacing=SPACING, length=0.2, width=0.2, origin=(0.0, 0.0))
    rig = Bodies([(0.03, 0.03, 0.01)] * len(offsets), list(range(len(offsets))), SOIL_PRESETS["lete_sand"], config)
    yaw = math.radians(yaw_deg)
    for body, (dx, dy) in enumerate(offsets):
        rig.q[body] = (0.1 + dx, 0.1 + dy, 0.01 - 0.01, 0, 0, math.sin(yaw / 2), math.cos(yaw / 2))
    rig.step()
    loaded, width = rig.terrain.loaded_mask(), rig.terrain.patch_width()
    b = np.array([np.unique(width[w][loaded[w]]) for w in range(len(offsets))])  # one patch, one b per world
    assert b.shape == (len(offsets), 1)
    assert np.mean(b) == pytest.approx(0.03, rel=mean_tolerance)
    assert np.all(np.abs(b / 0.03 - 1) < 0.15)


@pytest.mark.parametrize("lower_first", [True, False])
def test_overlapping_windows_load_each_node_once_for_the_lowest_shape(lower_first):
    """Two plates of two bodies overlap by 6 x 6 nodes: the lower one takes the shared nodes, whichever
    slot owns them (slot order swapped by ``lower_first``), and no node is counted twice."""
    soil = SOIL_PRESETS["soft"]
    half = (0.045, 0.03, 0.01)
    rig = Bodies([half, half], [0, 0], soil)
    depth = {0: 0.02, 1: 0.01} if lower_first else {0: 0.01, 1: 0.02}
    lower = 0 if lower_first else 1
    centres = {lower: plate_centre(9, 6, first=(5, 5)), 1 - lower: plate_centre(9, 6, first=(8, 5))}
    for body in (0, 1):
        rig.q[body, :3] = (*centres[body], -depth[body] + 0.01)
    f = rig.step()
    area = SPACING**2
    assert f[lower, 2] == pytest.approx(54 * area * soil.k_phi * 0.02**soil.n, rel=1e-4)
    assert f[1 - lower, 2] == pytest.approx(18 * area * soil.k_phi * 0.01**soil.n, rel=1e-4)
    assert rig.terrain.loaded_mask()[0].sum() == 54 + 18


def test_ruts_persist_after_lift_off():
    soil = SOIL_PRESETS["soft"]
    rig = Bodies([(0.045, 0.03, 0.01)], [0], soil)
    xy = plate_centre(9, 6)
    rig.press(0, xy, slow_push(0.05), 0.01)
    f = rig.press(0, xy, np.linspace(-0.05, 0.2, 50), 0.01)
    assert np.all(f[0] == 0)
    sinkage = rig.terrain.sinkage()[0]
    under = sinkage[5:14, 5:11]
    plastic = 0.05 - soil.k_phi * 0.05**soil.n / soil.elastic
    assert np.all(under >= plastic - 1e-6) and np.all(under <= 0.05 + 1e-6)
    assert np.count_nonzero(sinkage) == 54


def test_two_worlds_with_different_soils_sink_differently_and_reset_alone():
    soils = [SOIL_PRESETS["soft"], SOIL_PRESETS["mid"]]
    rig = Bodies([(0.045, 0.03, 0.01)] * 2, [0, 1], soils)
    xy = plate_centre(9, 6)
    for bottom in slow_push(0.02):
        for body in range(2):
            rig.q[body, :3] = (*xy, bottom + 0.01)
        f = rig.step()
    for body, soil in enumerate(soils):
        assert f[body, 2] / 0.0054 == pytest.approx(soil.k_phi * 0.02**soil.n, rel=0.02)
    rig.terrain.reset(np.array([True, False]))
    sinkage = rig.terrain.sinkage()
    assert np.count_nonzero(sinkage[0]) == 0 and np.count_nonzero(sinkage[1]) == 54


def test_capsule_sphere_and_mesh_rays():
    """Lowest points: capsule lying along x and sphere at c_z - r; a box mesh acts like the box."""
    soil = SOIL_PRESETS["mid"]
    types = [int(GeoType.CAPSULE), int(GeoType.SPHERE)]
    rig = Bodies([(0.02, 0.05, 0.0), (0.03, 0.0, 0.0)], [0, 0], soil, shape_types=types)
    lying = np.array([0, math.sin(math.pi / 4), 0, math.cos(math.pi / 4)])  # capsule axis z -> x
    rig.q[0] = (0.2, 0.15, 0.02 - 0.005, *lying)
    rig.q[1] = (0.45, 0.15, 0.03 - 0.004, 0, 0, 0, 1)
    rig.step()
    t = rig.terrain
    sink = t.sinkage()[0] * t.loaded_mask()[0]
    assert sink[20, 15] == pytest.approx(0.005, abs=1e-6)  # under the capsule's axis
    assert sink[45, 15] == pytest.approx(0.004, abs=1e-6)  # under the sphere's centre
    assert np.count_nonzero(sink[:32]) > np.count_nonzero(sink[32:])  # the capsule is longer

    mesh_rig, mesh = _box_mesh_rig(soil, (0.045, 0.03, 0.01))
    mesh_f = mesh_rig.press(0, plate_centre(9, 6), slow_push(0.01), 0.01)
    box = Bodies([(0.045, 0.03, 0.01)], [0], soil)
    box_f = box.press(0, plate_centre(9, 6), slow_push(0.01), 0.01)
    np.testing.assert_allclose(mesh_f, box_f, rtol=1e-4, atol=1e-5)


def _box_mesh_rig(soil, half):
    """A rig whose one body is a closed triangle mesh of the box with ``half`` extents (outward normals); the
    ``wp.Mesh`` is returned too and must be kept alive while the rig is used."""
    corners = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], dtype=np.float32)
    faces = [
        (0, 1, 3),
        (0, 3, 2),
        (4, 6, 7),
        (4, 7, 5),
        (0, 4, 5),
        (0, 5, 1),
        (2, 3, 7),
        (2, 7, 6),
        (0, 2, 6),
        (0, 6, 4),
        (1, 5, 7),
        (1, 7, 3),
    ]
    mesh = wp.Mesh(
        points=wp.array(corners, dtype=wp.vec3, device="cpu"),
        indices=wp.array(np.array(faces).ravel(), dtype=int, device="cpu"),
    )
    shapes = ContactShapes.from_arrays(
        body=[0],
        transform=[[0, 0, 0, 0, 0, 0, 1]],
        shape_type=[int(GeoType.MESH)],
        scale=[half],
        shape_ids=[[0]],
        vertices={0: corners},
        source=[mesh.id],
        device="cpu",
    )
    rig = Bodies([half], [0], soil)
    rig.shapes = shapes
    rig.terrain = Terrain(1, shapes, soil, CONFIG, "cpu")
    return rig, mesh


def test_rays_that_start_inside_a_shape_miss_it_alike_for_boxes_and_meshes():
    """A 40 cm long box pitched 14 deg, its sole from 35 to 45 cm below fresh soil: where it reaches below a
    node's ray start (RAY_BELOW = 0.4 m under the surface) the ray starts inside and the node is not loaded
    (no 0.4 m jump), for the box and for the same box as a triangle mesh; the rest loads alike."""
    soil = SOIL_PRESETS["mid"]
    half = (0.2, 0.03, 0.05)
    pitch = math.atan2(0.1, 0.4)
    q = np.array([0, math.sin(pitch / 2), 0, math.cos(pitch / 2)])  # about +y: the +x end goes down
    centre = np.array([0.3, 0.15, -0.4]) + _rotation(q) @ np.array([0, 0, half[2]])  # sole centre 0.4 m deep
    box = Bodies([half], [0], soil)
    mesh_rig, mesh = _box_mesh_rig(soil, half)
    forces = []
    for rig in (box, mesh_rig):
        rig.q[0] = (*centre, *q)
        forces.append(rig.step()[0])
        loaded = rig.terrain.loaded_mask()[0]
        sinkage = rig.terrain.sinkage()[0][loaded]
        assert 0.34 < sinkage.min() and sinkage.max() < 0.4 + 1e-6  # never deeper than the ray start
        xs, _ = rig.terrain.node_xy()
        deep_sole = (xs > 0.3 + 0.005) & (xs < 0.3 + 0.2 * math.cos(pitch) - 0.05 * math.sin(pitch))
        assert loaded[xs < 0.3].any() and not loaded[deep_sole].any()  # the shallow half of the sole only
    np.testing.assert_allclose(forces[0], forces[1], rtol=1e-4, atol=1e-3)
    assert forces[0][2] > 0


@pytest.mark.parametrize(
    "field,value",
    [
        ("k_phi", -1.0),
        ("k_c", -5.0),
        ("n", 0.0),
        ("cohesion", -1.0),
        ("friction_deg", 90.0),
        ("janosi", 0.0),
        ("elastic", -4e7),
        ("damping", -1.0),
        ("k_phi", float("nan")),
    ],
)
def test_invalid_soil_values_raise_naming_the_field(field, value):
    with pytest.raises(ValueError, match=field):
        SOIL_PRESETS["soft"].replace(**{field: value})


def test_a_soil_spec_changes_the_named_fields_of_its_preset():
    assert soil_preset("soft:k_phi=1e5,n=1.0") == SOIL_PRESETS["soft"].replace(k_phi=1e5, n=1.0)
    assert soil_preset("mid:bulldozing=true").bulldozing and not soil_preset("mid:bulldozing=False").bulldozing
    assert soil_preset("mid:bulldozing=on").bulldozing and not soil_preset("mid:bulldozing=0").bulldozing  # as --set
    assert soil_preset("lete_sand") is SOIL_PRESETS["lete_sand"]


@pytest.mark.parametrize(
    "spec,named",
    [
        ("sofft:k_phi=1e5", "'sofft'"),  # unknown preset
        ("soft:kphi=1e5", "'kphi=1e5'"),  # unknown field
        ("soft:k_phi", "'k_phi'"),  # no value
        ("soft:", "''"),  # nothing changed after the colon
        ("soft:k_phi=soft", "k_phi='soft'"),  # not a number
        ("soft:bulldozing=maybe", "bulldozing='maybe'"),  # not a flag value
        ("soft:k_phi=-1", "k_phi=-1.0"),  # out of the field's range
    ],
)
def test_bad_soil_specs_raise_naming_the_bad_part(spec, named):
    with pytest.raises(ValueError, match=re.escape(named)):
        soil_preset(spec)


def test_zero_total_modulus_raises():
    with pytest.raises(ValueError, match="k_phi \\+ k_c"):
        SoilParams(k_phi=0.0, k_c=0.0)


@pytest.mark.cuda
@pytest.mark.skipif(not wp.is_cuda_available(), reason="needs CUDA")
def test_cpu_and_cuda_agree():
    results = []
    for device in ("cpu", "cuda:0"):
        from warpbiped.soil import bevameter

        results.append(bevameter.sinkage_test(COHESIVE, 0.09, 0.06, depth=0.02, device=device).series["pressure_pa"])
    np.testing.assert_allclose(results[0], results[1], rtol=1e-4)
