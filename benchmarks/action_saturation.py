"""How a policy uses its action range: it walks at --command m/s on flat ground of --soil (default soft), and for
the control steps after the first 2 s this prints per action (each joint's torque or residual, and the gait
clock's with a clock action) the exploration noise σ the training sampled with (PPO's learned σ; none for DDPG and
TD3), the share of steps with the applied action at its bound (|a| > 0.99: PPO's Gaussian mean μ(s) beyond it,
which the env clamps, or DDPG's tanh near ±1), the median |μ(s)| before the clamp, the mean applied action (a bias
the policy holds: its sign and size), the share of steps whose applied action moves by more than 1 (half its
range) from the step before, and the share of steps that reverse the step before (chatter at the control rate:
Δa_t Δa_{t-1} < 0 with both |Δa| > ``CHATTER_STEP``) (CPU by default).

    python benchmarks/action_saturation.py --checkpoint docs/results/runs/ppo_command_clock_seed2/checkpoint.pt \\
        --command 1.0 --worlds 16 --seconds 6
"""

import argparse
import dataclasses

import numpy as np
import torch
from checkpoint_env import soft_flat_config

from warpbiped.env import BipedEnv
from warpbiped.frontends.evaluate import ACTION_AT_BOUND
from warpbiped.train.algorithms import load_policy
from warpbiped.train.checkpoint import load_checkpoint

SETTLE_S = 2.0
"""Seconds left out at the start of each episode [s]."""
CHATTER_STEP = 0.2
"""Smallest change of an applied action per control step that counts towards a reversal (a tenth of its range)."""


def raw_actions(checkpoint: str, command: float, worlds: int, seconds: float, device: str, soil: str):
    """The policy's actions μ(s) before the clamp per control step after ``SETTLE_S``, ``(step, world, action)``,
    the env's action names, and PPO's σ ``(action,)`` (None for the other algorithms)."""
    config = dataclasses.replace(soft_flat_config(checkpoint, command, seconds, seed=5), soil=soil)
    env = BipedEnv(worlds, device, config)
    policy = load_policy(checkpoint, torch.device(env.device)).policy  # the NormalizedPolicy
    log_std = load_checkpoint(checkpoint).get("agent", {}).get("model", {}).get("actor.log_std")
    obs, _ = env.reset()
    means = []
    for step in range(round(seconds / env.control_dt) - 1):  # the last step truncates every episode
        with torch.no_grad():
            mu = policy.raw_action(obs)
            obs, *_ = env.step(mu.clamp(-1.0, 1.0))
        if step * env.control_dt >= SETTLE_S:
            means.append(mu.cpu().numpy())
    return np.array(means), env.config.action_names, None if log_std is None else log_std.exp().cpu().numpy()


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--checkpoint", required=True)
    parser.add_argument("--command", type=float, default=1.0, help="commanded speed [m/s] (default 1.0)")
    parser.add_argument("--worlds", type=int, default=16)
    parser.add_argument("--seconds", type=float, default=6.0, help="episode length [s] (default 6)")
    parser.add_argument("--soil", default="soft", help="soil preset of the flat ground (default soft)")
    parser.add_argument("--device", default="cpu")
    args = parser.parse_args()
    if args.seconds <= SETTLE_S:
        parser.error(f"--seconds {args.seconds!r} must exceed the {SETTLE_S:g} s left out at the start")
    mu, names, sigma = raw_actions(args.checkpoint, args.command, args.worlds, args.seconds, args.device, args.soil)
    applied = mu.clip(-1.0, 1.0)
    change = np.diff(applied, axis=0)  # (step - 1, world, action)
    jumps = np.abs(change) > 1.0
    moved = np.abs(change) > CHATTER_STEP
    reversals = (change[1:] * change[:-1] < 0.0) & moved[1:] & moved[:-1]  # (step - 2, world, action)
    sigma = np.full(len(names), np.nan) if sigma is None else sigma
    print(f"{mu.shape[0]} control steps x {mu.shape[1]} worlds at {args.command:g} m/s on flat {args.soil} soil")
    print(f"{'action':16s}  sigma  at bound  median |mu|  mean a  jumps > 1  reversals")
    rows = [(name, sigma[k], mu[..., k], jumps[..., k], reversals[..., k]) for k, name in enumerate(names)]
    for name, s, m, j, r in [*rows, ("all", sigma.mean(), mu, jumps, reversals)]:
        at_bound = (np.abs(m) > ACTION_AT_BOUND).mean()
        noise = "    -" if np.isnan(s) else f"{s:5.2f}"
        mean = m.clip(-1.0, 1.0).mean()
        print(
            f"{name:16s}  {noise}  {at_bound:8.2f}  {np.median(np.abs(m)):11.2f}  {mean:+6.2f}  {j.mean():9.2f}"
            f"  {r.mean():9.2f}"
        )


if __name__ == "__main__":
    main()
