"""Bulldozing: soil pushed out of the footprint heaps up around it and flows to the repose angle, volume conserved."""

import math

import numpy as np
import pytest
import warp as wp
from test_scm import Bodies, slow_push

from warpbiped.soil import SOIL_PRESETS
from warpbiped.soil.terrain import BULLDOZING_MARGIN, TerrainConfig

SPACING = 0.01
CONFIG = TerrainConfig(spacing=SPACING, length=0.5, width=0.4, origin=(0.0, 0.0))
FOOT = (0.045, 0.03, 0.01)
DOZING = SOIL_PRESETS["soft"].replace(bulldozing=True)
START = (0.15, 0.205)
"""Foot centre: its 9 x 6 cm sole covers nodes 11..19 x 18..23, edges between nodes."""


def _volume(levels):
    """Soil above (+) and below (-) the undeformed level 0 [m^3]: sum of level * spacing^2."""
    return float(np.sum(levels, dtype=np.float64)) * SPACING**2


def _levels(rig, world=0):
    return rig.terrain.nodes(world)["level"].copy()  # nodes() is a view of the CPU array


def _slopes_within_repose(levels, loaded, soil):
    """Every pair of unloaded 4-neighbours differs by at most spacing tan(repose)."""
    limit = SPACING * math.tan(math.radians(soil.repose_deg)) * (1 + 1e-4) + 1e-7
    for axis in (0, 1):
        free = ~loaded & ~np.roll(loaded, -1, axis)
        steps = np.abs(np.diff(levels, axis=axis))
        if not np.all(steps[(free[:-1] if axis == 0 else free[:, :-1])] <= limit):
            return False
    return True


def test_a_stamp_conserves_volume_raises_a_rim_and_relaxes_to_the_repose_angle():
    """Two worlds, the same 3 cm stamp: one soil bulldozes, one does not. Pressed, the bulldozing world's rut
    volume is all on its rim (within 1 %); after the foot lifts and the soil settles (the rut's walls slump
    too) the volume is still conserved and no slope between unloaded nodes exceeds the repose angle. The
    other world keeps SCM's compaction: no soil above the surface."""
    rig = Bodies([FOOT, FOOT], [0, 1], [DOZING, SOIL_PRESETS["soft"]], config=CONFIG)
    path = slow_push(0.03, speed=0.1)
    for bottom in path:
        for body in (0, 1):
            rig.q[body, :3] = (*START, bottom + FOOT[2])
            rig.qd[body, :3] = (0, 0, -0.1)
        f = rig.step()
    assert f[0, 2] == pytest.approx(f[1, 2], rel=1e-6)  # the rim lies outside the sole: the same pressure
    pressed = _levels(rig)
    rut = -_volume(np.minimum(pressed, 0.0))
    assert rut == pytest.approx(54 * SPACING**2 * 0.03, rel=1e-3)
    assert abs(_volume(pressed)) < 0.01 * rut
    rim = pressed[10:21, 17:25].copy()
    rim[1:-1, 1:-1] = 0  # the ring of nodes just outside the sole
    assert np.all(rim[1:-1, [0, -1]] > 0) and np.all(rim[[0, -1], 1:-1] > 0)
    assert np.all(_levels(rig, 1) <= 0)

    for bottom in np.concatenate([np.linspace(-0.03, 0.05, 100), np.full(300, 0.05)]):  # lift, then settle
        for body in (0, 1):
            rig.q[body, :3] = (*START, bottom + FOOT[2])
            rig.qd[body, :3] = 0
        rig.step()
    settled = _levels(rig)
    assert abs(_volume(settled)) < 0.01 * rut
    assert settled.max() > 0 and settled.min() < 0
    assert _slopes_within_repose(settled, rig.terrain.loaded_mask()[0], DOZING)


def test_a_drag_conserves_volume_and_heaps_soil_ahead_of_the_foot():
    """A foot pressed 2 cm, then dragged 5.5 cm along x: the displaced soil is conserved (within 1 %) and
    heaps up highest ahead of the foot, higher than the side berms."""
    rig = Bodies([FOOT], [0], DOZING, config=CONFIG)
    rig.press(0, START, slow_push(0.02, speed=0.1), FOOT[2], velocity=(0, 0, -0.1))
    steps = 550
    for k in range(1, steps + 1):
        rig.press(0, (START[0] + 1e-4 * k, START[1]), [-0.02], FOOT[2], velocity=(0.1, 0, 0))
    levels = _levels(rig)
    trench = -_volume(np.minimum(levels, 0.0))
    assert trench > 0.5 * 54 * SPACING**2 * 0.02
    assert abs(_volume(levels)) < 0.01 * trench
    front = START[0] + 1e-4 * steps + FOOT[0]
    xs, _ = rig.terrain.node_xy()
    peak = np.unravel_index(np.argmax(levels), levels.shape)
    assert xs[peak[0]] > front and 18 <= peak[1] <= 23  # straight ahead of the sole
    side = levels[xs < front][:, [16, 17, 24, 25]].max()
    assert levels.max() > 2 * side > 0


def test_reset_restores_the_undeformed_ground():
    rig = Bodies([FOOT], [0], DOZING, config=CONFIG)
    rig.press(0, START, slow_push(0.02, speed=0.1), FOOT[2], velocity=(0, 0, -0.1))
    nodes = rig.terrain.nodes(0)
    assert nodes["z0"].max() > 0  # deposited soil is fresh ground
    rig.terrain.reset()
    nodes = rig.terrain.nodes(0)
    assert np.all(nodes["z0"] == 0) and np.all(nodes["level"] == 0)


def test_bulldozing_windows_reach_the_rim():
    rig = Bodies([FOOT], [0], DOZING, config=CONFIG)
    rig.press(0, START, [-0.001], FOOT[2])
    own, wide = rig.terrain.windows.start.numpy()[0, 0], rig.terrain.wide_windows.start.numpy()[0, 0]
    assert tuple(own[2:]) == (9, 6)  # the soil law visits the sole's nodes only
    assert tuple(wide) == (own[0] - BULLDOZING_MARGIN, own[1] - BULLDOZING_MARGIN, *(own[2:] + 2 * BULLDOZING_MARGIN))


def test_repose_angle_is_validated():
    with pytest.raises(ValueError, match="repose_deg"):
        DOZING.replace(repose_deg=90.0)
    with pytest.raises(ValueError, match="bulldozing"):
        DOZING.replace(bulldozing=1)


@pytest.mark.cuda
@pytest.mark.skipif(not wp.is_cuda_available(), reason="needs CUDA")
def test_bulldozing_step_is_capturable():
    """The bulldozing step replays from a CUDA graph and gives what it gives uncaptured."""
    from newton import GeoType

    from warpbiped.soil.terrain import ContactShapes, Terrain

    levels = []
    for captured in (False, True):
        shapes = ContactShapes.from_arrays(
            body=[0],
            transform=[[0, 0, 0, 0, 0, 0, 1]],
            shape_type=[int(GeoType.BOX)],
            scale=[FOOT],
            shape_ids=[[0]],
            device="cuda:0",
        )
        terrain = Terrain(1, shapes, DOZING, CONFIG, "cuda:0")
        q = wp.array([[*START, FOOT[2] - 0.02, 0, 0, 0, 1]], dtype=wp.transform, device="cuda:0")
        qd = wp.zeros(1, dtype=wp.spatial_vector, device="cuda:0")
        com = wp.zeros(1, dtype=wp.vec3, device="cuda:0")
        body_f = wp.zeros(1, dtype=wp.spatial_vector, device="cuda:0")
        terrain.step(q, qd, com, body_f, 1e-3)  # compile
        if captured:
            with wp.ScopedCapture("cuda:0") as capture:
                terrain.step(q, qd, com, body_f, 1e-3)
            for _ in range(20):
                wp.capture_launch(capture.graph)
        else:
            for _ in range(21):
                terrain.step(q, qd, com, body_f, 1e-3)
        levels.append(terrain.nodes(0)["level"])
    np.testing.assert_allclose(levels[0], levels[1], atol=1e-6)
