"""``warpbiped export``: a checkpoint's deterministic policy as ONNX or TorchScript, runnable without this package.

The exported model is :class:`~warpbiped.train.networks.NormalizedPolicy`: the observation normaliser folded in
front of the actor, actions clamped to [-1, 1]. Input ``obs`` (batch, obs_dim) float32, in the order of
:func:`warpbiped.env.observation_names`; output ``action`` (batch, action_dim) float32, one column per joint of
:data:`warpbiped.robot.JOINT_NAMES`. The names, the action scaling and the env config travel with the model:
as ONNX metadata properties (and the graph's doc string), or as ``metadata.json`` beside a TorchScript module
(``torch.jit.load(path, _extra_files={"metadata.json": ""})``). Before the file is put in place, the exported
model and the checkpoint's policy are run on the same observations (ONNX: onnxruntime where installed, else
skipped with a note; TorchScript: the loaded module) and must agree to ``TOLERANCE``. The output path is checked
before anything is loaded (:func:`check_export_path`): never the checkpoint itself nor a run's checkpoint folder.
"""

from __future__ import annotations

import os
import warnings
from pathlib import Path

import torch

from warpbiped.paths import check_output_file, json_text
from warpbiped.train.algorithms import load_policy
from warpbiped.train.checkpoint import FOLDER, load_checkpoint

TOLERANCE = 1e-5
"""Largest |exported − checkpoint| action allowed by the export check."""

CHECK_OBSERVATIONS = 512
"""Observations the export check runs through both models."""


def action_scaling(trained) -> str:
    """What an action in [-1, 1] means to ``trained``, the :class:`~warpbiped.env.EnvConfig` the policy was trained
    in (None: the checkpoint holds no env config)."""
    if trained is None:
        return "actions in [-1, 1] (the env's own scaling; the checkpoint holds no env config)"
    from warpbiped.robot import RobotConfig

    peaks = trained.actuator.peak_torques(RobotConfig(name=trained.robot))
    limits = ", ".join(f"{name} {limit:g}" for name, limit in zip(trained.joint_names, peaks, strict=True))
    residual = trained.action == "residual" and trained.reference == "gait"
    base = " added to the reference gait's joint PD torques (gait residual)" if residual else ""
    fast, slow = trained.clock_reach
    band, back = trained.clock_reverse
    if not trained.clock_action:
        clock = ""
    elif band > 0.0:
        clock = (
            f"; gait_clock: the gait clock's rate x (1 + {fast:g} action) above 0, x (1 + {slow:g} action / "
            f"{1.0 - band:g}) down to action {band - 1.0:g}, then linearly to x -{back:g} at -1"
        )
    else:
        reach = f"{fast:g} action" if fast == slow else f"{fast:g} action, {slow:g} action below 0"
        clock = f"; gait_clock: the gait clock's rate x (1 + {reach})"
    return (
        f"joint torque = action x torque limit [N m] ({limits}), clamped to the limits{base}{clock}; see "
        f"env_config for the action mode"
    )


def metadata(checkpoint: str | os.PathLike) -> dict:
    """Names, scaling and provenance of a checkpoint's policy."""
    state = load_checkpoint(checkpoint)
    env_config = state.get("env_config")
    if env_config is not None:
        from warpbiped.env import observation_names
        from warpbiped.train.algorithms import load_env_config

        trained = load_env_config(checkpoint)
        obs_names, action_names = observation_names(trained), list(trained.action_names)
    else:
        trained = None
        obs_names = [f"obs_{i}" for i in range(state["obs_dim"])]
        action_names = [f"action_{i}" for i in range(state["action_dim"])]
    if (len(obs_names), len(action_names)) != (state["obs_dim"], state["action_dim"]):
        raise ValueError(
            f"checkpoint {checkpoint}: its env config names {len(obs_names)} observations and "
            f"{len(action_names)} actions, its networks take {state['obs_dim']} and give "
            f"{state['action_dim']}"
        )
    return {
        "algo": state["algo"],
        "env_step": state["env_step"],
        "observation_names": obs_names,
        "action_names": action_names,
        "action_scaling": action_scaling(trained),
        "env_config": env_config,
    }


def check_observations(obs_dim: int, policy) -> torch.Tensor:
    """Observations spread around the normaliser's statistics (or N(0, 1) without normalisation)."""
    generator = torch.Generator().manual_seed(0)
    noise = torch.randn(CHECK_OBSERVATIONS, obs_dim, generator=generator)
    inner = policy.policy
    if inner.normalize:
        return (inner.mean + 2.0 * inner.std * noise).float()
    return noise


def check_export_path(out: str | os.PathLike, checkpoint: str | os.PathLike) -> Path:
    """``out`` as a Path once it can take the export of ``checkpoint``: a writable ``.onnx`` or ``.pt`` file
    (:func:`~warpbiped.paths.check_output_file`) that is not the checkpoint and not in a run's checkpoint folder
    (where the run's checkpoints rotate, and a ``--resume`` would read it); raises ValueError naming the flag."""
    out = check_output_file(out, "--out", (".onnx", ".pt"))
    if out.resolve() == Path(checkpoint).resolve():
        raise ValueError(f"--out {out} is the --checkpoint itself: exporting would replace the checkpoint")
    if out.resolve().parent.name == FOLDER:
        raise ValueError(
            f"--out {out} is inside a run's {FOLDER}/ folder, which holds only checkpoints: write it elsewhere, "
            f"e.g. {out.resolve().parent.parent / out.name}"
        )
    return out


def export(checkpoint: str | os.PathLike, out: str | os.PathLike) -> dict:
    """Write the policy of ``checkpoint`` to ``out`` (``.onnx`` or ``.pt`` TorchScript, :func:`check_export_path`),
    checked; returns a JSON-ready report: out, format, the check's max_abs_diff and what ran it, and the names."""
    out = check_export_path(out, checkpoint)
    info = metadata(checkpoint)
    policy = load_policy(checkpoint, "cpu")
    module = policy.policy
    obs = check_observations(len(info["observation_names"]), policy)
    expected = policy(obs)
    temporary = out.with_name(f".{out.name}.tmp")
    try:
        with warnings.catch_warnings():  # the TorchScript tracer and the ONNX exporter built on it are deprecated
            warnings.simplefilter("ignore", DeprecationWarning)
            if out.suffix == ".onnx":
                checked_with, actual = _export_onnx(module, obs, info, temporary)
            else:
                checked_with, actual = _export_torchscript(module, obs, info, temporary)
        difference = None if actual is None else (actual - expected).abs().max().item()
        if difference is not None and not difference <= TOLERANCE:
            raise ValueError(
                f"the exported model's actions differ from the checkpoint's by {difference:.3g} "
                f"(> {TOLERANCE}): not written"
            )
        os.replace(temporary, out)
    finally:
        temporary.unlink(missing_ok=True)
    return {
        "out": str(out),
        "format": out.suffix[1:],
        "checked_with": checked_with,
        "max_abs_diff": difference,
        **{key: info[key] for key in ("algo", "observation_names", "action_names", "action_scaling")},
    }


def _export_onnx(module, obs: torch.Tensor, info: dict, path: Path):
    try:
        import onnx
    except ImportError:
        raise ValueError(
            "ONNX export needs the onnx package (pip install onnx onnxruntime, or the extra "
            "warpbiped[export]); --out policy.pt writes TorchScript without it"
        ) from None

    torch.onnx.export(
        module,
        (obs[:1],),
        str(path),
        dynamo=False,
        input_names=["obs"],
        output_names=["action"],
        dynamic_axes={"obs": {0: "batch"}, "action": {0: "batch"}},
    )
    model = onnx.load(str(path))
    model.doc_string = (
        f"warpbiped {info['algo']} policy. Input obs (batch, {len(info['observation_names'])}): "
        f"{', '.join(info['observation_names'])}. Output action (batch, {len(info['action_names'])}) "
        f"in [-1, 1]: {', '.join(info['action_names'])}. {info['action_scaling']}."
    )
    for key, value in info.items():
        entry = model.metadata_props.add()
        entry.key, entry.value = key, value if isinstance(value, str) else json_text(value)
    onnx.save(model, str(path))
    try:
        import onnxruntime
    except ImportError:
        return "not checked (onnxruntime is not installed)", None
    session = onnxruntime.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    return "onnxruntime", torch.from_numpy(session.run(["action"], {"obs": obs.numpy()})[0])


def _export_torchscript(module, obs: torch.Tensor, info: dict, path: Path):
    with torch.no_grad():
        traced = torch.jit.trace(module, (obs[:1],))
    with open(path, "wb") as file:  # a bad path is an OSError here, not a RuntimeError of TorchScript's writer
        torch.jit.save(traced, file, _extra_files={"metadata.json": json_text(info)})
    loaded = torch.jit.load(str(path))
    with torch.no_grad():
        return "torchscript", loaded(obs)
