"""The two soil laws, ours (``warpbiped``) and Chrono's SCM (``chrono``): each against closed forms, and where they
differ (a reversing drag, a lifting plate, a second contact)."""

import dataclasses
import json
import math

import numpy as np
import pytest
from test_scm import CONFIG, DT, SPACING, Bodies, plate_centre, slow_push

from warpbiped.cli import main
from warpbiped.env import EnvConfig
from warpbiped.soil import SOIL_PRESETS
from warpbiped.soil.terrain import SOIL_LAWS, TerrainConfig
from warpbiped.train.config import apply_overrides

SOIL = SOIL_PRESETS["mid"]
"""The dragged plate's soil: tau_max = 7.3 kPa at DEPTH, well above the damping's R v = 1.5 kPa at SPEED."""
HALF = (0.045, 0.03, 0.01)
"""Half extents [m] of the 9 x 6 cm plate (54 nodes at the 1 cm grid)."""
NODES = 9 * 6
DEPTH = 0.01
"""Sole depth [m] of the dragged plate."""
SPEED = 0.05
"""Drag speed [m/s]."""


def plate(law, soil=SOIL, depth=DEPTH):
    """The 9 x 6 cm plate over soil of the given law, pushed in to ``depth`` at 1 cm/s; (rig, centre)."""
    rig = Bodies([HALF], [0], soil, config=dataclasses.replace(CONFIG, soil_law=law))
    centre = plate_centre(9, 6)
    rig.press(0, centre, slow_push(depth), HALF[2], velocity=(0, 0, -0.01))
    return rig, centre


def drag(rig, centre, velocities):
    """Move the plate at DEPTH one step per velocity (vx) from ``centre``; F_x [N] of each step, ``(step,)``."""
    x, forces = centre[0], []
    for vx in velocities:
        x += vx * DT
        forces.append(rig.press(0, (x, centre[1]), [-DEPTH], HALF[2], velocity=(vx, 0, 0))[0, 0])
    return np.array(forces)


def test_chrono_drag_follows_janosi_per_node():
    """Chrono's law, dragged at v: each node's path length is j = v dt (steps it has been loaded), its shear stress
    tau_max (1 - exp(-j / K)), and F_x = -A tau_max sum (1 - exp(-j / K)) over the nodes, rows entering under the
    leading edge included (two rows enter over 2 cm)."""
    rig, centre = plate("chrono")
    x, loaded_steps = centre[0], np.zeros(rig.terrain.loaded_mask()[0].shape)
    for _ in range(int(round(0.02 / (SPEED * DT)))):
        x += SPEED * DT
        f = rig.press(0, (x, centre[1]), [-DEPTH], HALF[2], velocity=(SPEED, 0, 0))[0]
        loaded_steps += rig.terrain.loaded_mask()[0]
    loaded = rig.terrain.loaded_mask()[0]
    assert loaded.sum() == NODES and loaded_steps.max() == 400 and len(np.unique(loaded_steps[loaded])) == 3
    j = SPEED * DT * loaded_steps[loaded]
    np.testing.assert_allclose(rig.terrain.nodes(0)["shear_disp"][loaded], np.stack([j, 0 * j], axis=1), rtol=1e-5)
    tau_max = SOIL.k_phi * DEPTH**SOIL.n * math.tan(math.radians(SOIL.friction_deg))  # c = 0, no damping (v_n = 0)
    janosi = tau_max * (1 - np.exp(-j / SOIL.janosi))
    np.testing.assert_allclose(rig.terrain.shear_stress()[0][loaded], janosi, rtol=1e-3)
    assert f[0] == pytest.approx(-(SPACING**2) * janosi.sum(), rel=1e-3)


def test_chrono_shear_flips_at_once_when_the_drag_reverses_and_ours_unloads():
    """After a 2 cm drag along +x, the plate goes back at the same speed: Chrono's shear force (along the slip)
    changes sign in the first step back, at about its size; ours keeps its sign while J unwinds."""
    velocities = [SPEED] * 400 + [-SPEED] * 100
    chrono, ours = (drag(*plate(law), velocities) for law in ("chrono", "warpbiped"))
    assert chrono[399] < 0 < chrono[400] and chrono[400] == pytest.approx(-chrono[399], rel=0.01)
    assert ours[399] < 0 and ours[400] < 0.5 * ours[399]
    assert ours[399] == pytest.approx(chrono[399], rel=1e-3)  # a straight drag: both follow Janosi
    assert 1 < np.argmax(ours[400:] > 0) < 100  # ours flips within K ln 2 = 7 mm of the way back (140 steps)


@pytest.mark.parametrize("law", sorted(SOIL_LAWS))
def test_lifting_plate_is_pulled_down_in_chrono_mode_only(law):
    """A plate pressed 2 cm in, then lifted at v: the elastic pressure sigma_y - K_e v t falls by K_e v dt a step
    and the damping takes R v off it. Chrono's law keeps sigma = sigma_y - K_e v t - R v even below zero (F_z < 0
    in the last loaded steps: suction); ours clamps it at zero."""
    soil, depth, lift = SOIL_PRESETS["soft"], 0.02, 0.02
    rig, centre = plate(law, soil, depth)
    steps = np.arange(1, 5)
    elastic = soil.k_phi * depth**soil.n - soil.elastic * lift * DT * steps  # sigma_y = k_phi s^n (k_c = 0)
    assert elastic[3] < 0 < elastic[2] < soil.damping * lift < elastic[1]  # loaded 3 steps, the last under R v
    f_z = [rig.press(0, centre, [-depth + lift * DT * k], HALF[2], velocity=(0, 0, lift))[0, 2] for k in steps]
    sigma = elastic[:3] - soil.damping * lift
    expected = NODES * SPACING**2 * (sigma if law == "chrono" else np.maximum(sigma, 0.0))
    np.testing.assert_allclose(f_z[:3], expected, rtol=1e-3, atol=NODES * SPACING**2 * 5.0)  # 5 Pa: z_hit's float32
    assert f_z[3] == 0.0  # unloaded
    assert (min(f_z) < 0) == (law == "chrono")


@pytest.mark.parametrize("law", sorted(SOIL_LAWS))
def test_shear_of_a_second_contact(law):
    """Lifted off after a 1 cm drag and pressed into its rut again, the plate meets soil that Chrono still
    remembers as sheared by j = 1 cm (a node's path length is never reset) and ours as a new contact (J = 0)."""
    rig, centre = plate(law)
    drag(rig, centre, [SPEED] * 200)
    moved = (centre[0] + 0.01, centre[1])
    before = rig.terrain.nodes(0)["shear_disp"][rig.terrain.loaded_mask()[0]].copy()
    rig.press(0, moved, [0.05, -DEPTH], HALF[2])  # lifted clear for a step, then back in the rut, at rest
    again = rig.terrain.loaded_mask()[0]
    assert again.sum() == NODES
    after = rig.terrain.nodes(0)["shear_disp"][again]
    np.testing.assert_array_equal(after, before if law == "chrono" else 0.0 * before)
    assert (rig.terrain.shear_stress()[0][again].min() > 0) == (law == "chrono")


def test_soil_law_is_a_validated_terrain_field_set_by_set():
    assert TerrainConfig().soil_law == "warpbiped"
    with pytest.raises(ValueError, match="soil_law='bogus'"):
        TerrainConfig(soil_law="bogus")
    sections = apply_overrides({"env": EnvConfig()}, ["env.terrain.soil_law=chrono"])
    assert sections["env"].terrain.soil_law == "chrono"
    with pytest.raises(ValueError, match="soil_law='sand'"):
        apply_overrides({"env": EnvConfig()}, ["env.terrain.soil_law=sand"])


def test_bevameter_hold_creeps_under_chrono_law_only(capsys):
    """A free plate pushed at half its shear limit (short ramps): ours holds, Chrono's law creeps on (about
    3 mm/s), its force along the slip falling back whenever the plate stops."""
    creep = {}
    for law in sorted(SOIL_LAWS):
        args = ["--soil", "soft", "--plate", "0.09", "0.06", "--pressure", "2e4", "--lateral", "0.5", "--ramp", "0.5"]
        assert main(["bevameter", "hold", *args, "--push", "0.2", "--hold", "2", "--soil-law", law]) == 0
        creep[law] = json.loads(capsys.readouterr().out.strip().splitlines()[-1])["creep_rate_m_per_s"]
    assert abs(creep["warpbiped"]) < 1e-4 < 1e-3 < creep["chrono"]
