"""The clock action of a command-task policy over its first 0.8 s on soft soil at 1.0 m/s (16 worlds, CPU): per
checkpoint, the worlds still up every 0.2 s, the mean applied action per joint and for the clock, and the share of
control steps with the clock action below -1/1.9 (where env.clock_slow_reach=1.9 runs the clock backwards) and
below 0.

    python docs/results/runs/ppo_command_reverse_clock_seed0/clock_reverse_probe.py CHECKPOINT [CHECKPOINT ...]
"""

import sys
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[4] / "benchmarks"))
from checkpoint_env import soft_flat_config  # noqa: E402

from warpbiped.env import BipedEnv  # noqa: E402
from warpbiped.train.algorithms import load_policy  # noqa: E402

WORLDS, STEPS, REVERSE_BELOW = 16, 40, -1.0 / 1.9

for checkpoint in sys.argv[1:]:
    env = BipedEnv(WORLDS, "cpu", soft_flat_config(checkpoint, 1.0, 3.0, seed=2))
    policy = load_policy(checkpoint, torch.device("cpu"))
    obs, _ = env.reset()
    up = torch.ones(WORLDS, dtype=torch.bool)
    applied = []  # (step) arrays (worlds up, action)
    for step in range(STEPS):
        with torch.no_grad():
            action = policy(obs).clamp(-1.0, 1.0)
        applied.append(action[up].numpy())
        obs, _, terminated, _, _ = env.step(action)
        up &= ~terminated
        if step % 10 == 9:
            print(f"{checkpoint}: t = {(step + 1) * env.control_dt:.1f} s, {int(up.sum())} of {WORLDS} up")
    actions = np.concatenate(applied)
    clock = actions[:, -1]
    print("  mean applied action (joints..., clock):", np.round(actions.mean(axis=0), 2))
    print(f"  clock action < -1/1.9: {np.mean(clock < REVERSE_BELOW):.2f} of the steps; < 0: {np.mean(clock < 0):.2f}")
