"""What one push does to a walking policy: each world walks at --command m/s on soft flat soil and is pushed once,
--force N for the push's duration, forwards or backwards (random), at a uniform time after --after s; prints per
direction the falls, when they came after the push began, the slowest forward speed and the largest pelvis pitch
after it (CPU by default).

    python benchmarks/push_response.py --checkpoint docs/results/runs/ppo_command_clock_seed2/checkpoint.pt \\
        --force 80 --worlds 12 --seconds 5 --after 3
"""

import argparse
import dataclasses

import numpy as np
import torch
from checkpoint_env import soft_flat_config

from warpbiped.env import BipedEnv
from warpbiped.env.snapshot import rotate
from warpbiped.train.algorithms import load_policy


def pelvis_pitch(env: BipedEnv) -> np.ndarray:
    """Each world's pelvis pitch atan2(up_x, up_z) [deg] (+: leaning forward), ``(world,)``."""
    pose = env.snapshot().body_q[env.layout.pelvis_body]  # (world, 7)
    up = rotate(pose[:, 3:], np.array([0.0, 0.0, 1.0]))
    return np.degrees(np.arctan2(up[:, 0], up[:, 2]))


def push_response(checkpoint: str, force: float, command: float, worlds: int, seconds: float, after: float, device):
    """Per world: the push's start [s] and direction (+1 forwards, -1 backwards), the fall time after the push's
    start [s] (NaN: no fall), and, from the push's start to the fall or the end, the slowest forward speed [m/s] and
    the pitch [deg] farthest from upright, signed."""
    config = soft_flat_config(checkpoint, command, seconds, seed=5)
    config = dataclasses.replace(
        config, pushes=dataclasses.replace(config.pushes, count=1, force=force, earliest=after, curriculum_step=0.0)
    )
    env = BipedEnv(worlds, device, config)
    policy = load_policy(checkpoint, torch.device(env.device))
    obs, info = env.reset()
    schedule = env.push_schedule()[:, 0]  # (world, 4): start [s], force (x, y, z) [N]
    start, direction = schedule[:, 0], np.sign(schedule[:, 1])
    walking = np.ones(worlds, dtype=bool)
    fell_after = np.full(worlds, np.nan)
    slowest = np.full(worlds, np.inf)
    pitch_peak = np.zeros(worlds)
    for step in range(round(seconds / env.control_dt) - 1):  # the last step truncates every episode
        pitch = pelvis_pitch(env)  # the state this step starts from
        with torch.no_grad():
            obs, _, terminated, _, info = env.step(policy(obs))
        t = (step + 1) * env.control_dt
        speed = (info["command_error_m_s"] + info["command_m_s"]).cpu().numpy()  # v_x [m/s]
        pushed = walking & (t >= start)
        slowest = np.where(pushed, np.minimum(slowest, speed), slowest)
        pitch_peak = np.where(pushed & (np.abs(pitch) > np.abs(pitch_peak)), pitch, pitch_peak)
        fell = walking & terminated.cpu().numpy()
        fell_after = np.where(fell, t - start, fell_after)
        walking &= ~fell
    return start, direction, fell_after, slowest, pitch_peak


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--checkpoint", required=True)
    parser.add_argument("--force", type=float, default=80.0, help="push force [N] (default 80)")
    parser.add_argument("--command", type=float, default=1.0, help="commanded speed [m/s] (default 1.0)")
    parser.add_argument("--worlds", type=int, default=12)
    parser.add_argument("--seconds", type=float, default=5.0, help="episode length [s] (default 5)")
    parser.add_argument("--after", type=float, default=3.0, help="earliest push start [s] (default 3)")
    parser.add_argument("--device", default="cpu")
    args = parser.parse_args()
    if not 0.0 <= args.after < args.seconds:
        parser.error(f"--after {args.after!r} must be in [0, --seconds={args.seconds!r})")
    start, direction, fell_after, slowest, pitch_peak = push_response(
        args.checkpoint, args.force, args.command, args.worlds, args.seconds, args.after, args.device
    )
    for sign, name in ((-1.0, "backwards"), (1.0, "forwards")):
        mine = direction == sign
        if not mine.any():
            continue
        fell = np.isfinite(fell_after) & mine
        times = fell_after[fell]
        when = f", {times.min():.2f} to {times.max():.2f} s after it began" if fell.any() else ""
        print(
            f"{name}: {int(mine.sum())} pushed of {args.force:g} N, {int(fell.sum())} fell{when}; slowest forward "
            f"speed {np.median(slowest[mine]):.2f} m/s (median), pelvis pitch peak {np.median(pitch_peak[mine]):.0f} "
            "deg (median; + forwards)"
        )


if __name__ == "__main__":
    main()
