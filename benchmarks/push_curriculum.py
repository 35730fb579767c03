"""Where each push-curriculum rule (``env.pushes.curriculum_unit``) would hold a policy's training push level: the
policy walks its own training env (random soils, grounds and commands, its pushes per episode) with every push at
a fixed level l (force l · F), one episode per world, and this prints per level the share of episodes that reach
the time limit (P_limit), that end in a fall within a push's window (P_fall; the window is the push and the
``fall_window`` after it), the mean count of pushes the robot came through (N_up, as the ``push`` rule counts
them), and the mean level change per episode, in curriculum steps s, under each rule:

    episode: P_limit - P_fall          push: N_up - P_fall

A rule holds the level where its change crosses 0 (CPU by default).

    python benchmarks/push_curriculum.py --checkpoint docs/results/runs/ppo_command_clock_seed2/checkpoint.pt \\
        --levels 0.5 0.75 1.0 --worlds 64
"""

import argparse
import dataclasses

import numpy as np
import torch

from warpbiped.env import BipedEnv
from warpbiped.train.algorithms import load_env_config, load_policy


def first_episodes(checkpoint: str, level: float, worlds: int, seed: int, device: str):
    """Each world's first episode in the checkpoint's training env with the pushes at ``level`` of their force and
    no curriculum: its push schedule ``(world, push, 4)`` (start [s], force [N]), its end time [s] and whether it
    ended in a fall, ``(world,)`` each; and the env's control step and fall window [s]."""
    train = load_env_config(checkpoint)
    pushes = dataclasses.replace(train.pushes, force=level * train.pushes.force, curriculum_step=0.0)
    env = BipedEnv(worlds, device, dataclasses.replace(train, pushes=pushes, seed=seed))
    policy = load_policy(checkpoint, torch.device(env.device))
    obs, _ = env.reset()
    schedule = env.push_schedule()
    end = np.full(worlds, np.nan)
    fell = np.zeros(worlds, dtype=bool)
    for step in range(round(train.episode_seconds / env.control_dt)):
        with torch.no_grad():
            obs, _, terminated, truncated, _ = env.step(policy(obs))
        ended = np.isnan(end) & (terminated | truncated).cpu().numpy()
        end[ended] = (step + 1) * env.control_dt
        fell |= ended & terminated.cpu().numpy()
    return schedule, end, fell, env.control_dt, pushes.duration + pushes.fall_window


def rule_counts(schedule: np.ndarray, end: np.ndarray, fell: np.ndarray, control_dt: float, window: float):
    """Per world: reached the time limit, fell within a push's window, and the count of pushes it came through (the
    ``push`` rule's: a window that ended in a control step before the one it fell in, or, at the time limit, a
    push that had begun); ``(world,)`` each."""
    start = schedule[..., 0]  # (world, push) [s]
    window_end = start + window
    t = end[:, None]
    push_fall = fell & ((start <= t) & (t <= window_end)).any(axis=1)
    came_through = np.where(fell[:, None], window_end <= t - control_dt, start <= t).sum(axis=1)
    return ~fell, push_fall, came_through


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--checkpoint", required=True)
    parser.add_argument("--levels", type=float, nargs="+", default=[0.5, 0.75, 1.0], help="push levels in (0, 1]")
    parser.add_argument("--worlds", type=int, default=64, help="episodes per level (default 64)")
    parser.add_argument("--seed", type=int, default=5)
    parser.add_argument("--device", default="cpu")
    args = parser.parse_args()
    bad = [level for level in args.levels if not 0.0 < level <= 1.0]
    if bad:
        parser.error(f"--levels {bad[0]!r} must be in (0, 1]")
    force = load_env_config(args.checkpoint).pushes.force
    print("level  force [N]  episodes  P_limit  P_fall  N_up  change per episode [steps]: episode / push rule")
    for level in args.levels:
        limit, push_fall, came_through = rule_counts(
            *first_episodes(args.checkpoint, level, args.worlds, args.seed, args.device)
        )
        p_limit, p_fall, n_up = limit.mean(), push_fall.mean(), came_through.mean()
        print(
            f"{level:5.2f}  {level * force:9.1f}  {args.worlds:8d}  {p_limit:7.2f}  {p_fall:6.2f}  {n_up:4.2f}  "
            f"{p_limit - p_fall:+.2f} / {n_up - p_fall:+.2f}",
            flush=True,
        )


if __name__ == "__main__":
    main()
