"""A step of the command within the episode: a policy walks at FIRST m/s for --switch-s seconds, then is commanded
each speed of --then; prints per speed the falls, when they came after the step, and the mean forward speed of the
walking worlds before and after it (soft flat ground, no pushes; CPU by default).

    python benchmarks/command_step.py --checkpoint docs/results/runs/ppo_command_curriculum_seed2/checkpoint.pt \\
        --first 1.0 --then 1.25 1.5 --worlds 8 --seconds 10 --switch-s 4
"""

import argparse
import dataclasses

import numpy as np
import torch
import warp as wp

from warpbiped.env import BipedEnv
from warpbiped.frontends.evaluate import controller_env_config
from warpbiped.train.algorithms import load_policy


def step_response(checkpoint: str, first: float, then: float, worlds: int, seconds: float, switch_s: float, device):
    """(fall times after the step [s] (NaN: no fall), mean speed before it, mean speed after it) [m/s]."""
    base = controller_env_config("policy", checkpoint)
    config = dataclasses.replace(
        base,
        soil="soft",
        ground_ranges=dataclasses.replace(base.ground_ranges, enabled=False),
        pushes=dataclasses.replace(base.pushes, count=0),
        command=dataclasses.replace(base.command, speed_range=(first, first)),
        episode_seconds=seconds,
        seed=2,
    )
    env = BipedEnv(worlds, device, config)
    policy = load_policy(checkpoint, torch.device(env.device))
    obs, _ = env.reset()
    steps, switch = round(seconds / env.control_dt), round(switch_s / env.control_dt)
    walking = torch.ones(worlds, dtype=torch.bool, device=env.device)
    fell_at = torch.full((worlds,), float("nan"), device=env.device)
    speed = torch.full((steps, worlds), float("nan"), device=env.device)  # (step, world) [m/s]
    for step in range(steps - 1):  # the last step truncates every episode
        if step == switch:
            env.set_command_range(then, then)
        with torch.no_grad():
            obs, _, terminated, _, info = env.step(policy(obs))
        fell_at = torch.where(walking & terminated, (step + 1 - switch) * env.control_dt, fell_at)
        walking &= ~terminated
        v = info["command_error_m_s"] + info["command_m_s"]  # the step's v_x (the command is the coming step's)
        speed[step] = torch.where(walking, v, float("nan"))
    settle = round(1.0 / env.control_dt)  # leave out the first second and the first second after the step
    before, after = speed[settle:switch].nanmean().item(), speed[switch + settle :].nanmean().item()
    return fell_at.cpu().numpy(), before, after


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--checkpoint", required=True)
    parser.add_argument("--first", type=float, default=1.0, help="command before the step [m/s] (default 1.0)")
    parser.add_argument("--then", type=float, nargs="+", default=[1.25, 1.5], help="commands after the step [m/s]")
    parser.add_argument("--worlds", type=int, default=8, help="episodes per speed (default 8)")
    parser.add_argument("--seconds", type=float, default=10.0, help="episode length [s] (default 10)")
    parser.add_argument("--switch-s", type=float, default=4.0, help="time of the step [s] (default 4)")
    parser.add_argument("--device", default="cpu")
    args = parser.parse_args()
    wp.config.enable_backward = False
    for then in args.then:
        fell_at, before, after = step_response(
            args.checkpoint, args.first, then, args.worlds, args.seconds, args.switch_s, args.device
        )
        falls = int(np.isfinite(fell_at).sum())
        times = ", ".join(f"{t:.2f}" for t in np.sort(fell_at[np.isfinite(fell_at)]))
        when = f" at {times} s after the step" if times else ""
        print(
            f"{args.first:g} -> {then:g} m/s: falls {falls}/{args.worlds}{when}; mean speed {before:.2f} m/s "
            f"before, {after:.2f} m/s after (walking worlds, 1 s after each start)"
        )


if __name__ == "__main__":
    main()
