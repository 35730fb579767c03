"""The clock action of command-task policies walking at 1.0 m/s on flat ground of --soil (16 worlds, 6 s, CPU): per
checkpoint, the worlds still up every 0.4 s, the mean applied action per joint and for the clock over the first
0.8 s, and the share of control steps with the clock action below 0, -1/1.9 (where env.clock_slow_reach=1.9 runs the
clock backwards), -0.8 and -0.9, over the first 0.8 s and over the rest (the worlds still up).

    python docs/results/runs/ppo_command_reverse_clock_seed0/clock_reverse_probe.py --soil soft CHECKPOINT [...]
"""

import argparse
import dataclasses
import sys
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[4] / "benchmarks"))
from checkpoint_env import soft_flat_config  # noqa: E402

from warpbiped.env import BipedEnv  # noqa: E402
from warpbiped.train.algorithms import load_policy  # noqa: E402

WORLDS, SECONDS, START_S = 16, 6.0, 0.8
BELOW = (0.0, -1.0 / 1.9, -0.8, -0.9)

parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
parser.add_argument("checkpoints", nargs="+")
parser.add_argument("--soil", default="soft")
args = parser.parse_args()
for checkpoint in args.checkpoints:
    config = dataclasses.replace(soft_flat_config(checkpoint, 1.0, SECONDS + 1.0, seed=2), soil=args.soil)
    env = BipedEnv(WORLDS, "cpu", config)
    policy = load_policy(checkpoint, torch.device("cpu"))
    obs, _ = env.reset()
    up = torch.ones(WORLDS, dtype=torch.bool)
    start, rest = [], []  # per control step, the actions of the worlds still up (world, action)
    for step in range(round(SECONDS / env.control_dt)):
        with torch.no_grad():
            action = policy(obs).clamp(-1.0, 1.0)
        (start if step * env.control_dt < START_S else rest).append(action[up].numpy())
        obs, _, terminated, _, _ = env.step(action)
        up &= ~terminated
        if (step + 1) % 20 == 0:
            t = (step + 1) * env.control_dt
            print(f"{checkpoint} on {args.soil}: t = {t:.1f} s, {int(up.sum())} of {WORLDS} up")
    print(f"  mean applied action over the first {START_S} s (joints..., clock):", end=" ")
    print(np.round(np.concatenate(start).mean(axis=0), 2))
    for name, part in ((f"first {START_S} s", start), (f"{START_S} to {SECONDS:g} s", rest)):
        clock = np.concatenate(part)[:, -1] if part else np.zeros(0)
        shares = ", ".join(f"< {b:.2f}: {np.mean(clock < b):.2f}" for b in BELOW) if clock.size else "no world up"
        print(f"  clock action, {name}: {shares}")
