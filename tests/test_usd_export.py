"""USD export of a run (CPU, 2 small worlds, a few frames): layout, metadata, samples against the sim, paths."""

import dataclasses
import os

import numpy as np
import pytest
import torch
from pxr import Usd, UsdGeom, UsdValidation
from small import SMALL

from warpbiped.cli import main
from warpbiped.env import BipedEnv, EnvConfig
from warpbiped.frontends.evaluate import reference_env_config
from warpbiped.frontends.usd_export import FOOT_FORCE_ATTRS, UsdRecorder

STEPS = 12
"""Control steps recorded (after the reset); the reference gait is in single support by then."""


def make_env(num_worlds=2):
    return BipedEnv(num_worlds, "cpu", reference_env_config(EnvConfig(soil="soft", terrain=SMALL)))


@dataclasses.dataclass
class Run:
    """One simulated run recorded twice: every control step to ``.usdc``, every other one to ``.usda``."""

    env: BipedEnv
    usdc: str
    usda: str
    body_q: list
    """``env.state_0.body_q`` after the reset and after each step."""
    sinkage: list
    """``env.terrain.sinkage()`` at the same calls, ``(world, nx, ny)``."""
    window_start: list
    """``env.terrain.window_start()`` at the same calls, ``(world, 2)``."""
    foot_force: list
    usdc_bytes: list
    """Size of the ``.usdc`` file after each call (saved at every frame: ``flush_bytes=1``)."""


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    folder = tmp_path_factory.mktemp("usd")
    env = make_env()
    env.reset()
    zeros = torch.zeros(env.num_worlds, env.action_dim)
    body_q, sinkage, starts, foot_force, sizes = [], [], [], [], []
    usdc, usda = str(folder / "run.usdc"), str(folder / "sub" / "run.usda")
    with (
        UsdRecorder(usdc, env, worlds=(0, 1), flush_bytes=1) as every,
        UsdRecorder(usda, env, worlds=(1,), fps=25) as half,
    ):
        for call in range(STEPS + 1):
            if call:
                env.step(zeros)
            body_q.append(env.state_0.body_q.numpy().copy())
            sinkage.append(env.terrain.sinkage())
            starts.append(env.terrain.window_start())
            foot_force.append(env.info["foot_force_n"].numpy().copy())
            last = call == STEPS  # world 1 sits out the last frame of the .usdc file
            every.record_frame(np.array([True, not last]))
            half.record_frame()
            sizes.append(os.path.getsize(usdc))
    return Run(env, usdc, usda, body_q, sinkage, starts, foot_force, sizes)


def bodies(stage, world):
    return [
        UsdGeom.Xformable(p)
        for p in stage.GetPrimAtPath(f"/World/world_{world}").GetChildren()
        if p.GetTypeName() == "Xform"
    ]


def soil_points(stage, world, frame):
    meshes = [
        UsdGeom.Mesh(p) for p in Usd.PrimRange(stage.GetPrimAtPath(f"/World/world_{world}/soil")) if p.IsA(UsdGeom.Mesh)
    ]
    return np.concatenate([np.asarray(m.GetPointsAttr().Get(frame)) for m in meshes])


def test_stage_metadata_and_validation(run):
    for path, frames, fps in ((run.usdc, STEPS + 1, 50.0), (run.usda, STEPS // 2 + 1, 25.0)):
        stage = Usd.Stage.Open(path)
        assert UsdGeom.GetStageUpAxis(stage) == UsdGeom.Tokens.z
        assert UsdGeom.GetStageMetersPerUnit(stage) == 1.0
        assert stage.GetTimeCodesPerSecond() == fps and stage.GetFramesPerSecond() == fps
        assert (stage.GetStartTimeCode(), stage.GetEndTimeCode()) == (0.0, frames - 1.0)
        assert stage.GetDefaultPrim().GetPath() == "/World"
        # usd-core 26 replaced UsdUtils.ComplianceChecker (usdchecker's engine) by UsdValidation
        validators = UsdValidation.ValidationRegistry().GetOrLoadAllValidators()
        errors = UsdValidation.ValidationContext(validators).Validate(stage)
        assert [e.GetMessage() for e in errors if e.GetType() == UsdValidation.ValidationErrorType.Error] == []


def test_frames_stream_to_the_file(run):
    assert np.all(np.diff(run.usdc_bytes) > 0)


def test_every_body_is_a_sampled_transform_carrying_its_boxes(run):
    stage = Usd.Stage.Open(run.usdc)
    model = run.env.model
    per_world = model.body_count // run.env.num_worlds
    for world, frames in ((0, STEPS + 1), (1, STEPS)):  # world 1 was inactive at the last frame
        xforms = bodies(stage, world)
        assert [x.GetPrim().GetName() for x in xforms] == [
            label.rsplit("/", 1)[-1] for label in model.body_label[:per_world]
        ]
        for b, xform in enumerate(xforms):
            translate, orient = xform.GetOrderedXformOps()
            assert translate.GetNumTimeSamples() == orient.GetNumTimeSamples() == frames
            for k in (0, 5, frames - 1):
                pose = run.body_q[k][world * per_world + b]
                np.testing.assert_array_equal(np.array(translate.Get(k)), pose[:3])
                q = orient.Get(k)
                np.testing.assert_array_equal([*q.GetImaginary(), q.GetReal()], pose[3:])
            (cube,) = xform.GetPrim().GetChildren()
            assert cube.IsA(UsdGeom.Cube)
            world_box = UsdGeom.Xformable(cube).ComputeLocalToWorldTransform(3)
            np.testing.assert_allclose(
                np.array(world_box.ExtractTranslation()), run.body_q[3][world * per_world + b][:3], atol=1e-6
            )
    # the .usda file: every other control step, world 1 only
    stage = Usd.Stage.Open(run.usda)
    assert not stage.GetPrimAtPath("/World/world_0")
    translate = bodies(stage, 1)[0].GetOrderedXformOps()[0]
    assert translate.GetNumTimeSamples() == STEPS // 2 + 1
    np.testing.assert_array_equal(np.array(translate.Get(4)), run.body_q[8][per_world, :3])


def test_foot_forces_are_sampled_on_the_world_prim(run):
    stage = Usd.Stage.Open(run.usdc)
    prim = stage.GetPrimAtPath("/World/world_0")
    for foot, name in enumerate(FOOT_FORCE_ATTRS):
        attr = prim.GetAttribute(name)
        assert attr.GetNumTimeSamples() == STEPS + 1
        forces = [attr.Get(k) for k in range(STEPS + 1)]
        np.testing.assert_allclose(forces, [f[0, foot] for f in run.foot_force], rtol=1e-6)
    assert max(prim.GetAttribute(FOOT_FORCE_ATTRS[0]).Get(k) for k in range(STEPS + 1)) > 50.0  # [N]


def test_soil_points_are_lowered_by_the_simulated_sinkage(run):
    stage = Usd.Stage.Open(run.usdc)
    config = run.env.terrain.config
    for world in (0, 1):
        for frame in (4, STEPS - 1):
            points = soil_points(stage, world, frame)
            i0, j0 = run.window_start[frame][world]
            i = np.rint((points[:, 0] - config.origin[0]) / config.spacing).astype(int) - i0
            j = np.rint((points[:, 1] - config.origin[1]) / config.spacing).astype(int) - j0
            inside = (i >= 0) & (i < run.env.terrain.nx) & (j >= 0) & (j < run.env.terrain.ny)
            points, i, j = points[inside], i[inside], j[inside]
            sinkage = run.sinkage[frame][world]
            np.testing.assert_allclose(0.0 - points[:, 2], sinkage[i, j], atol=1e-6)  # flat ground at z = 0
            loaded = sinkage > 0.01
            assert loaded.any(), "the feet should have sunk by now"
            exported = np.zeros_like(loaded)
            exported[i, j] = True
            assert exported[loaded].all(), "a sunk node is missing from the export"
    # soil samples are sparse: a tile away from the feet keeps its first one
    counts = [
        UsdGeom.Mesh(p).GetPointsAttr().GetNumTimeSamples()
        for p in Usd.PrimRange(stage.GetPrimAtPath("/World/world_0/soil"))
        if p.IsA(UsdGeom.Mesh)
    ]
    assert min(counts) == 1 and max(counts) > 1


@pytest.mark.parametrize(
    "name, match", [("run.txt", "extension"), ("folder.usd", "is a folder"), ("file/run.usdc", "cannot write")]
)
def test_bad_paths_fail_before_any_step(tmp_path, name, match):
    (tmp_path / "folder.usd").mkdir()
    (tmp_path / "file").write_text("not a folder")
    env = make_env(1)
    with pytest.raises(ValueError, match=match) as error:
        UsdRecorder(tmp_path / name, env)
    assert str(tmp_path / name) in str(error.value)
    assert int(env.terrain.step_counter.numpy()[0]) == 0


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only folders")
def test_unwritable_folder_fails(tmp_path):
    folder = tmp_path / "locked"
    folder.mkdir(mode=0o500)
    with pytest.raises(ValueError, match="cannot write"):
        UsdRecorder(folder / "run.usdc", make_env(1))


@pytest.mark.parametrize("worlds, fps", [((2,), 50.0), ((0, 0), 50.0), ((0,), 30.0), ((0,), 100.0)])
def test_bad_worlds_and_frame_rates_raise(tmp_path, worlds, fps):
    with pytest.raises(ValueError):
        UsdRecorder(tmp_path / "run.usdc", make_env(1), worlds=worlds, fps=fps)


def test_cli_checks_the_usd_path_before_building_the_env(tmp_path, monkeypatch, capsys):
    def no_env(*args, **kwargs):
        raise AssertionError("the env was built before the USD path was checked")

    monkeypatch.setattr("warpbiped.env.BipedEnv", no_env)
    bad = tmp_path / "run.obj"
    assert main(["eval", "--episodes", "1", "--seconds", "0.1", "--device", "cpu", "--usd", str(bad)]) == 2
    assert str(bad) in capsys.readouterr().err
    assert (
        main(["eval", "--episodes", "2", "--device", "cpu", "--usd", str(tmp_path / "a.usdc"), "--worlds", "0,2"]) == 2
    )
    assert "worlds" in capsys.readouterr().err


def test_cli_eval_writes_the_usd_file(tmp_path, capsys):
    path = tmp_path / "eval.usdc"
    args = [
        "eval",
        "--episodes",
        "1",
        "--seconds",
        "0.1",
        "--device",
        "cpu",
        "--out",
        str(tmp_path / "eval"),
        "--usd",
        str(path),
        "--fps",
        "25",
    ]
    assert main(args) == 0
    stage = Usd.Stage.Open(str(path))
    assert stage.GetTimeCodesPerSecond() == 25.0
    translate = bodies(stage, 0)[0].GetOrderedXformOps()[0]
    assert translate.GetNumTimeSamples() == 3  # the reset and control steps 2 and 4 (step 5 ends the episode)
    assert f"wrote {path}" in capsys.readouterr().out


def test_the_exported_soil_keeps_the_ruts_the_window_has_left(tmp_path):
    """The soil window follows the robot; the file keeps every tile's last surface, so it shows the whole walk."""
    import newton

    env = BipedEnv(1, "cpu", EnvConfig(soil="soft", gait="stand", terrain=SMALL))
    env.reset()
    zeros = torch.zeros(1, env.action_dim)
    path = tmp_path / "walk.usdc"
    with UsdRecorder(path, env) as recorder:
        for _ in range(25):  # stand: both soles sink about 10 cm at x = 0
            env.step(zeros)
            recorder.record_frame()
        rut = env.terrain.sinkage()[0].max()
        q = env.state_0.joint_q.numpy()
        q[env.indices.root_coords[0, 0]] += 1.5  # carry the robot 1.5 m forward
        env.state_0.joint_q.assign(q)
        newton.eval_fk(env.model, env.state_0.joint_q, env.state_0.joint_qd, env.state_0)
        for _ in range(12):  # the window follows it (16 nodes per step), leaving x = 0 behind
            env.step(zeros)
            recorder.record_frame()
        frames = recorder.frames
    xs, _ = env.terrain.node_xy(0)
    assert xs.min() > 0.3 and rut > 0.05
    points = soil_points(Usd.Stage.Open(str(path)), 0, frames - 1)
    near_start = np.abs(points[:, 0]) < 0.05
    assert -points[near_start, 2].min() == pytest.approx(rut, abs=1e-3)  # still in the file at the last frame
    assert points[:, 0].max() > 1.5  # and the ground it walked on since
