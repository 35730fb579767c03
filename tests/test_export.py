"""`warpbiped export`: ONNX and TorchScript policies with the normaliser folded in, for every algorithm."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest
import torch
from toy_env import ReachEnv

from warpbiped.cli import main
from warpbiped.env import EnvConfig
from warpbiped.train.algorithms import algorithm_module, load_policy
from warpbiped.train.config import LoopConfig
from warpbiped.train.export import action_scaling

pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning")  # torch.jit.load

SMALL = {
    "ddpg": {"hidden_sizes": (8, 8), "obs_norm": True, "batch_size": 8, "learning_starts": 0},
    "td3": {"hidden_sizes": (8, 8), "batch_size": 8, "learning_starts": 0},
    "ppo": {"actor_hidden_sizes": (8, 8), "critic_hidden_sizes": (8, 8), "num_steps_per_env": 4},
}


@pytest.fixture(scope="module")
def checkpoints(tmp_path_factory):
    """A short run of each algorithm on the toy env."""
    found = {}
    for algo, changes in SMALL.items():
        module = algorithm_module(algo)
        config = dataclasses.replace(module.configure(algo, "cpu", 4), **changes)
        summary = module.train(
            ReachEnv(4), config, tmp_path_factory.mktemp(algo), LoopConfig(total_transitions=4 * 8), progress=False
        )
        found[algo] = summary["checkpoint"]
    return found


@pytest.mark.parametrize("algo", ["ddpg", "td3", "ppo"])
def test_exported_models_give_the_checkpoints_actions(tmp_path, capsys, checkpoints, algo):
    obs = torch.randn(64, 2) * 2.0
    expected = load_policy(checkpoints[algo], "cpu")(obs).numpy()
    script_path = tmp_path / "policy.pt"
    assert main(["export", "--checkpoint", checkpoints[algo], "--out", str(script_path)]) == 0
    report = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert report["checked_with"] == "torchscript" and report["max_abs_diff"] <= 1e-5
    extra = {"metadata.json": ""}
    scripted = torch.jit.load(str(script_path), _extra_files=extra)
    np.testing.assert_allclose(scripted(obs).detach().numpy(), expected, atol=1e-5, rtol=0)
    assert json.loads(extra["metadata.json"])["action_names"] == report["action_names"]

    onnx = pytest.importorskip("onnx")
    onnxruntime = pytest.importorskip("onnxruntime")
    onnx_path = tmp_path / "policy.onnx"
    assert main(["export", "--checkpoint", checkpoints[algo], "--out", str(onnx_path)]) == 0
    report = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert report["checked_with"] == "onnxruntime" and report["max_abs_diff"] <= 1e-5 and report["algo"] == algo
    session = onnxruntime.InferenceSession(str(onnx_path), providers=["CPUExecutionProvider"])
    assert [i.name for i in session.get_inputs()] == ["obs"] and [o.name for o in session.get_outputs()] == ["action"]
    np.testing.assert_allclose(session.run(["action"], {"obs": obs.numpy()})[0], expected, atol=1e-5, rtol=0)
    properties = {p.key: p.value for p in onnx.load(str(onnx_path)).metadata_props}
    assert json.loads(properties["observation_names"]) == report["observation_names"]


def test_export_refuses_a_bad_out_path(checkpoints, tmp_path, capsys):
    assert main(["export", "--checkpoint", checkpoints["td3"], "--out", str(tmp_path / "p.txt")]) == 2
    assert ".onnx" in capsys.readouterr().err and not (tmp_path / "p.txt").exists()
    assert main(["export", "--checkpoint", str(tmp_path / "missing.pt"), "--out", str(tmp_path / "p.onnx")]) == 2
    assert not (tmp_path / "p.onnx").exists()


def test_export_never_replaces_a_checkpoint(checkpoints, tmp_path, capsys):
    """--out the checkpoint itself, or any file in a run's checkpoints/ folder, is refused; so is a path that
    cannot be written (before: TorchScript's RuntimeError), all before anything is loaded or written."""
    checkpoint = Path(checkpoints["ddpg"])
    before = checkpoint.read_bytes()
    a_file = tmp_path / "a_file"
    a_file.write_text("")
    for out, named in [
        (checkpoint, "is the --checkpoint itself"),
        (checkpoint.with_name("policy.pt"), "checkpoints/ folder"),
        (a_file / "policy.pt", "cannot write"),
    ]:
        assert main(["export", "--checkpoint", str(checkpoint), "--out", str(out)]) == 2
        assert named in capsys.readouterr().err
    assert checkpoint.read_bytes() == before and not checkpoint.with_name("policy.pt").exists()
    load_policy(checkpoint, "cpu")  # still a checkpoint


def test_action_scaling_names_each_joints_limit_and_the_residual_base():
    """The metadata's action scaling: each joint's torque limit, in the robot's joint order, and the reference gait's
    PD base of a residual policy (``gait`` is a constructor shorthand, not a stored field)."""
    residual = action_scaling(EnvConfig(gait="residual"))
    assert "left_hip 80, left_knee 80, left_ankle 40" in residual and "(gait residual)" in residual
    assert "(gait residual)" not in action_scaling(EnvConfig(gait="off"))
    assert "left_hip_roll 80" in action_scaling(EnvConfig(robot="biped11", gait="residual"))
    assert "no env config" in action_scaling(None)
    clock = EnvConfig(gait="residual", clock_action=0.4)
    assert "gait_clock: the gait clock's rate x (1 + 0.4 action)" in action_scaling(clock)
    assert "gait_clock" not in residual and clock.action_names[-1] == "gait_clock"
    band = action_scaling(dataclasses.replace(clock, clock_slow_reach=1.0, clock_reverse=(0.1, 0.9)))
    assert "x (1 + 1 action / 0.9) down to action -0.9, then linearly to x -0.9 at -1" in band
