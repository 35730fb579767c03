"""How much of the training aid a free-root policy still needs: the checkpoint walks with the aid (``env.assist``) held
at each fade level of --levels (1: no aid; evaluations run without it), on soft flat ground at --command m/s, and
prints per level the falls and when they came, and the RMS of the aid's roll torque, yaw torque and lateral force on
the walking worlds after their first second (the aid's own kernel at each control step's state; CPU by default).

    python benchmarks/assist_levels.py --checkpoint RUN/checkpoints/best.pt --levels 0 0.5 0.75 0.9 1 \\
        --worlds 16 --seconds 10
"""

import argparse
import dataclasses

import numpy as np
import torch
import warp as wp
from checkpoint_env import soft_flat_config

from warpbiped.env import BipedEnv, robot_state
from warpbiped.kernels import env as kernels
from warpbiped.train.algorithms import load_policy


def aid_run(checkpoint: str, level: float, command: float, worlds: int, seconds: float, device):
    """Each world's fall time [s] (NaN: no fall within ``seconds``) with the aid held at ``level``, and the aid's
    wrench on the walking worlds' pelvis after the first second, ``(sample, 6)``: (force, torque) [N, N·m], world
    frame (:func:`~warpbiped.kernels.env.apply_assist` at each control step's end)."""
    config = soft_flat_config(checkpoint, command, seconds, seed=3)
    config = dataclasses.replace(config, assist=dataclasses.replace(config.assist, enabled=True, fade_step=0.0))
    env = BipedEnv(worlds, device, config)
    env.load_curriculum_state({"assist_level": torch.full((worlds,), level)})
    policy = load_policy(checkpoint, torch.device(env.device))
    obs, _ = env.reset()
    walking = torch.ones(worlds, dtype=torch.bool, device=env.device)
    fell_at = torch.full((worlds,), float("nan"), device=env.device)
    aid = wp.zeros(env.state_0.body_f.shape, dtype=wp.spatial_vector, device=env.wp_device)  # (body,)
    pelvis = torch.tensor(env.layout.pelvis_body.copy(), device=env.device)  # (world,)
    wrenches = []
    for step in range(round(seconds / env.control_dt) - 1):  # the last step truncates every episode
        with torch.no_grad():
            obs, _, terminated, _, _ = env.step(policy(obs))
        fell_at = torch.where(walking & terminated, (step + 1) * env.control_dt, fell_at)
        walking &= ~terminated
        aid.zero_()
        inputs = [env.tables, env.assist, env.episodes, robot_state(env.state_0), aid]
        wp.launch(kernels.apply_assist, worlds, inputs=inputs, device=env.wp_device)
        if (step + 1) * env.control_dt > 1.0:
            wrenches.append(wp.to_torch(aid)[pelvis][walking])
    return fell_at.cpu().numpy(), torch.cat(wrenches).cpu().numpy()


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--checkpoint", required=True, help="a checkpoint of a robot with the free root (biped11)")
    parser.add_argument("--levels", type=float, nargs="+", default=[0.0, 0.5, 0.75, 0.9, 1.0])
    parser.add_argument("--command", type=float, default=1.0, help="commanded speed [m/s] (default 1.0)")
    parser.add_argument("--worlds", type=int, default=16)
    parser.add_argument("--seconds", type=float, default=10.0)
    parser.add_argument("--device", default="cpu")
    args = parser.parse_args()
    for level in args.levels:
        if not 0.0 <= level <= 1.0:
            parser.error(f"--levels {level!r}: a fade level must be in [0, 1]")
    for level in args.levels:
        times, wrench = aid_run(args.checkpoint, level, args.command, args.worlds, args.seconds, args.device)
        fell = times[np.isfinite(times)]
        when = f", after {np.percentile(fell, 10):.2f} / {np.median(fell):.2f} s (p10 / median)" if fell.size else ""
        aid = "no world walked past 1 s"
        if len(wrench):
            roll, yaw, lateral = np.sqrt((wrench**2).mean(axis=0))[[3, 5, 1]]
            aid = f"the aid's RMS roll torque {roll:.1f} N·m, yaw torque {yaw:.1f} N·m, lateral force {lateral:.1f} N"
        falls = f"{fell.size} of {args.worlds} fell within {args.seconds:g} s{when}"
        print(f"aid level {level:g}: {falls}; {aid}", flush=True)


if __name__ == "__main__":
    main()
