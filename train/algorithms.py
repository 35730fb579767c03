"""The registry of training algorithms, and loading a checkpoint of any of them.

Each name maps to the module that implements it; a module provides ``PRESETS`` (name -> config factory),
``configure(algorithm, preset, num_worlds) -> config``, ``algorithm_name(config)``,
``train(env, config, out_dir, loop, ...) -> summary`` and ``checkpoint_policy(state, device) -> NormalizedPolicy``.
Modules (and torch) are imported only when used, so that the CLI imports no algorithm it does not run.
"""

from __future__ import annotations

import importlib
import os
from types import ModuleType

ALGORITHMS = {
    "ddpg": "warpbiped.train.ddpg",
    "td3": "warpbiped.train.ddpg",  # the DDPG code with td3=True
    "ppo": "warpbiped.train.ppo",
}
"""Algorithm name -> module."""


def algorithm_module(name: str) -> ModuleType:
    if name not in ALGORITHMS:
        raise ValueError(f"unknown algorithm {name!r}; choose one of {sorted(ALGORITHMS)}")
    return importlib.import_module(ALGORITHMS[name])


def load_policy(checkpoint_path: str | os.PathLike, device):
    """The deterministic policy of a checkpoint of any algorithm, with its observation normaliser folded in:
    obs (..., obs_dim) -> action (..., action_dim) in [-1, 1], on ``device``, in eval mode, called without
    gradients and without exploration noise (a :class:`~warpbiped.train.networks.CheckedPolicy`)."""
    import torch

    from warpbiped.train.checkpoint import CheckpointError, load_checkpoint
    from warpbiped.train.networks import CheckedPolicy

    state = load_checkpoint(checkpoint_path)
    algorithm = state.get("algo")
    if state["format"] == 1 and isinstance(state.get("config"), dict):  # DDPG/TD3 checkpoints had no tag
        algorithm = "td3" if state["config"].get("td3") else "ddpg"
    if algorithm not in ALGORITHMS:
        raise CheckpointError(f"checkpoint {checkpoint_path} names no known algorithm (algo={algorithm!r})")
    try:
        policy = algorithm_module(algorithm).checkpoint_policy(state, torch.device(device))
    except (KeyError, TypeError, ValueError, RuntimeError) as error:
        raise CheckpointError(f"checkpoint {checkpoint_path} holds an unusable {algorithm} policy: {error}") from error
    return CheckedPolicy(policy.eval().requires_grad_(False), state["obs_dim"])


def load_env_config(checkpoint_path: str | os.PathLike):
    """The :class:`warpbiped.env.EnvConfig` a checkpoint's run was trained with (``train(..., env_config=...)``)."""
    from warpbiped.env import EnvConfig  # here, not at the top: training itself does not need the simulator
    from warpbiped.train.checkpoint import CheckpointError, load_checkpoint
    from warpbiped.train.config import dataclass_from_dict

    values = load_checkpoint(checkpoint_path).get("env_config")
    if values is None:
        raise CheckpointError(f"checkpoint {checkpoint_path} holds no env config (train was called without env_config)")
    try:
        return dataclass_from_dict(EnvConfig, values)
    except (TypeError, ValueError) as error:
        raise CheckpointError(f"checkpoint {checkpoint_path} holds an unusable env config: {error}") from error
