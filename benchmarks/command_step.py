"""A step of the command within the episode: a policy walks at FIRST m/s for --switch-s seconds, then is commanded
each speed of --then; prints per speed the falls, when they came after the step, and the mean forward speed of the
walking worlds before and after it (soft flat ground, no pushes; CPU by default); --plot draws the walking worlds'
mean speed against time, with the command.

    python benchmarks/command_step.py --checkpoint docs/results/runs/ppo_command_clock_seed2/checkpoint.pt \\
        --first 1.0 --then 1.25 1.5 --worlds 8 --seconds 10 --switch-s 4 --plot step.png
"""

import argparse

import numpy as np
import torch
import warp as wp
from checkpoint_env import soft_flat_config

from warpbiped.env import BipedEnv
from warpbiped.frontends.evaluate import controller_env_config
from warpbiped.train.algorithms import load_policy


def step_response(checkpoint: str, first: float, then: float, worlds: int, seconds: float, switch_s: float, device):
    """(fall times after the step [s] (NaN: no fall), mean speed before it, mean speed after it [m/s], the walking
    worlds' mean speed at each control step ``(step,)`` [m/s], NaN once none walks)."""
    config = soft_flat_config(checkpoint, first, seconds, seed=2)
    env = BipedEnv(worlds, device, config)
    policy = load_policy(checkpoint, torch.device(env.device))
    obs, info = env.reset()
    steps, switch = round(seconds / env.control_dt), round(switch_s / env.control_dt)
    walking = torch.ones(worlds, dtype=torch.bool, device=env.device)
    fell_at = torch.full((worlds,), float("nan"), device=env.device)
    speed = torch.full((steps - 1, worlds), float("nan"), device=env.device)  # (step, world) [m/s]
    for step in range(steps - 1):  # the last step truncates every episode
        if step == switch:
            env.set_command_range(then, then)
        commanded = info["command_m_s"].clone()  # this step's command
        with torch.no_grad():
            obs, _, terminated, _, info = env.step(policy(obs))
        fell_at = torch.where(walking & terminated, (step + 1 - switch) * env.control_dt, fell_at)
        walking &= ~terminated
        speed[step] = torch.where(walking, info["command_error_m_s"] + commanded, float("nan"))  # v_x
    settle = round(1.0 / env.control_dt)  # leave out the first second and the first second after the step
    before, after = speed[settle:switch].nanmean().item(), speed[switch + settle :].nanmean().item()
    return fell_at.cpu().numpy(), before, after, speed.nanmean(dim=1).cpu().numpy()


def plot(traces: dict[float, np.ndarray], first: float, switch_s: float, dt: float, path: str):
    """Each step's mean speed against time; dashed, its command."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 3.5))
    for (then, trace), color in zip(traces.items(), plt.rcParams["axes.prop_cycle"].by_key()["color"]):
        t = dt * np.arange(1, len(trace) + 1)
        ax.plot(t, trace, color=color, label=f"{first:g} → {then:g} m/s")
        ax.plot([0.0, switch_s, switch_s, t[-1]], [first, first, then, then], "--", color=color, lw=1)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("forward speed [m/s]\n(mean of the walking worlds)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--checkpoint", required=True)
    parser.add_argument("--first", type=float, default=1.0, help="command before the step [m/s] (default 1.0)")
    parser.add_argument("--then", type=float, nargs="+", default=[1.25, 1.5], help="commands after the step [m/s]")
    parser.add_argument("--worlds", type=int, default=8, help="episodes per speed (default 8)")
    parser.add_argument("--seconds", type=float, default=10.0, help="episode length [s] (default 10)")
    parser.add_argument("--switch-s", type=float, default=4.0, help="time of the step [s] (default 4)")
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--plot", help="image file of the speeds against time")
    args = parser.parse_args()
    wp.config.enable_backward = False
    traces = {}
    for then in args.then:
        fell_at, before, after, traces[then] = step_response(
            args.checkpoint, args.first, then, args.worlds, args.seconds, args.switch_s, args.device
        )
        falls = int(np.isfinite(fell_at).sum())
        times = ", ".join(f"{t:.2f}" for t in np.sort(fell_at[np.isfinite(fell_at)]))
        when = f" at {times} s after the step" if times else ""
        print(
            f"{args.first:g} -> {then:g} m/s: falls {falls}/{args.worlds}{when}; mean speed {before:.2f} m/s "
            f"before, {after:.2f} m/s after (walking worlds, 1 s after each start)"
        )
    if args.plot:
        dt = controller_env_config("policy", args.checkpoint).control_dt
        plot(traces, args.first, args.switch_s, dt, args.plot)
        print(f"wrote {args.plot}")


if __name__ == "__main__":
    main()
