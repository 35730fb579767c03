"""How often a policy's actions sit on the tanh's bounds: the share of actions with |a| > 0.99 over the first
100 control steps (2 s) of 4 randomised episodes, counted while each episode runs, and the mean |a|.

Run: python docs/results/action_saturation.py CHECKPOINT [CHECKPOINT ...] (CPU, seconds per checkpoint).
"""

import argparse

import torch

from warpbiped.env import BipedEnv
from warpbiped.train.algorithms import load_env_config, load_policy

WORLDS, STEPS, BOUND = 4, 100, 0.99

parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
parser.add_argument("checkpoints", nargs="+", help="checkpoint files (.pt)")
for path in parser.parse_args().checkpoints:
    policy, env = load_policy(path, "cpu"), BipedEnv(WORLDS, "cpu", load_env_config(path))
    obs, _ = env.reset(seed=3)
    running = torch.ones(WORLDS, dtype=torch.bool)
    magnitudes = []
    for _ in range(STEPS):
        action = policy(obs)
        magnitudes.append(action.abs()[running])
        obs, _, terminated, truncated, _ = env.step(action)
        running &= ~(terminated | truncated)
        if not running.any():
            break
    steps, magnitudes = len(magnitudes), torch.cat(magnitudes)
    print(
        f"{path}: {(magnitudes > BOUND).float().mean():.1%} of {magnitudes.numel()} actions at |a| > {BOUND}, "
        f"mean |a| {magnitudes.mean():.2f}, over {steps} control steps"
    )
