"""The env config the checkpoint benchmarks walk a policy in: its training env on soft flat ground, no pushes, one
commanded speed."""

from __future__ import annotations

import dataclasses

from warpbiped.env import EnvConfig
from warpbiped.frontends.evaluate import controller_env_config


def soft_flat_config(checkpoint: str, command: float, seconds: float, seed: int) -> EnvConfig:
    """The checkpoint's env on soft soil, flat ground, without pushes, commanded ``command`` m/s, episodes of
    ``seconds``, seeded ``seed``."""
    base = controller_env_config("policy", checkpoint)
    return dataclasses.replace(
        base,
        soil="soft",
        ground_ranges=dataclasses.replace(base.ground_ranges, enabled=False),
        pushes=dataclasses.replace(base.pushes, count=0),
        command=dataclasses.replace(base.command, speed_range=(command, command)),
        episode_seconds=seconds,
        seed=seed,
    )
