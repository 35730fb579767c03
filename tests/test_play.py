"""`warpbiped play`: starts and stops headless (Newton's USD viewer, a file read back), the soil mesh, bad input."""

import importlib.util
import types

import numpy as np
import pytest
from pxr import Usd, UsdGeom

from warpbiped.cli import main
from warpbiped.env.snapshot import SoilWindow
from warpbiped.frontends.play import SoilMeshes, build_controller, check_viewer


def test_play_writes_the_walk_to_a_usd_viewer_and_exits_0(tmp_path, capsys):
    """0.2 s of the reference gait on soft soil: frames 0..10 at 50 fps, the robot moving, the soil mesh flat at
    the start (fresh soil, level z0 = 0) and rutted at the end."""
    out = tmp_path / "play.usda"
    args = ["play", "--viewer", "usd", "--out", str(out), "--seconds", "0.2", "--worlds", "1", "--device", "cpu"]
    assert main(args) == 0
    assert "played 0.20 s of 1 worlds (reference) in the usd viewer" in capsys.readouterr().out
    stage = Usd.Stage.Open(str(out))
    assert (stage.GetStartTimeCode(), stage.GetEndTimeCode(), stage.GetTimeCodesPerSecond()) == (0, 10, 50)
    soil = UsdGeom.Mesh(stage.GetPrimAtPath("/root/soil/world_0"))
    start, end = (np.array(soil.GetPointsAttr().Get(t)) for t in (0, 10))
    assert start.shape == (126 * 31, 3)  # the default 251 x 61 node window, every 2nd line
    assert np.all(start[:, 2] == 0.0) and end[:, 2].min() < -0.01
    assert np.allclose(np.diff(np.unique(start[:, 0])), 0.02, atol=1e-6)
    moved = [
        p
        for p in stage.Traverse()
        if p.IsA(UsdGeom.Xform) and "instance" in p.GetName() and len(UsdGeom.Xformable(p).GetTimeSamples()) > 1
    ]
    assert len(moved) >= 7  # the robot's boxes (pelvis, torso, legs)


def test_soil_mesh_triangles_face_up_and_cover_the_window():
    """A flat 5 x 4 window at stride 1: 2 triangles per cell, counter-clockwise from +z, points in lattice order."""
    nodes = np.zeros((5, 4), dtype=[("level", np.float32)])
    window = SoilWindow(0.1 * np.arange(5), 0.1 * np.arange(4), nodes, np.zeros(2, int), (0.0, 0.0), 0.1)
    now = types.SimpleNamespace(soil=lambda w: window)
    mesh = SoilMeshes(nodes.shape, offsets=np.array([[0.0, 1.0, 0.0]]), stride=1, device="cpu")
    points = mesh.points(now, 0)
    assert points[4 * 2 + 3] == pytest.approx([0.2, 1.3, 0.0])  # node (i, j) = (2, 3), shifted by the offset
    triangles = mesh.indices.numpy().reshape(-1, 3)
    assert len(triangles) == 2 * 4 * 3 and sorted(set(triangles.ravel())) == list(range(20))
    a, b, c = (points[triangles[:, k]] for k in range(3))
    normal_z = np.cross(b - a, c - a)[:, 2]
    assert np.allclose(normal_z, 0.1 * 0.1)  # twice the area of half a 0.1 x 0.1 cell: each faces +z


def test_bad_viewer_and_values_exit_2(tmp_path, capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(["play", "--viewer", "vr"])
    assert exit_info.value.code == 2 and "vr" in capsys.readouterr().err
    assert main(["play", "--viewer", "null", "--seconds", "-1"]) == 2
    assert "--seconds=-1" in capsys.readouterr().err
    assert main(["play", "--viewer", "usd", "--out", str(tmp_path / "play.txt")]) == 2
    assert "play.txt" in capsys.readouterr().err
    assert main(["play", "--viewer", "null", "--controller", "policy"]) == 2
    assert "--checkpoint" in capsys.readouterr().err
    assert main(["play", "--viewer", "null", "--set", "env.soil=mud", "--device", "cpu"]) == 2
    assert "mud" in capsys.readouterr().err
    assert main(["play", "--viewer", "null", "--soil", "mud", "--device", "cpu"]) == 2
    assert "unknown soil 'mud'" in capsys.readouterr().err
    with pytest.raises(ValueError, match="x.pt is for --controller policy"):
        build_controller("reference", "x.pt", 1, "cpu")
    with pytest.raises(ValueError, match="'mpc'; choose reference or policy"):
        build_controller("mpc", None, 1, "cpu")
    with pytest.raises(ValueError, match="vr"):
        check_viewer("vr")
    if importlib.util.find_spec("rerun") is None:
        with pytest.raises(ValueError, match="rerun-sdk"):
            check_viewer("rerun")
    assert not any(tmp_path.iterdir())
