"""Solver comparison and environment throughput: a PD-held standing biped on each soil with each solver.

    python benchmarks/env_throughput.py --device cpu --worlds 4 --seconds 10
    python benchmarks/env_throughput.py --device cuda:0 --worlds 4096 --seconds 10

For every (solver, soil) pair: ``gait="stand"`` (joint PD at the physics rate holding the neutral pose,
zero residual torques) for ``--seconds`` of simulated time in ``--worlds`` worlds, then one JSON line:
whether every world stayed finite and standing, the pelvis drop (sinkage), and physics world-steps per
second (worlds x physics steps / wall time, after a warm-up control step; on CUDA the control step is a
replayed CUDA graph).
"""

from __future__ import annotations

import argparse
import json
import time

import torch
import warp as wp

from warpbiped.env import SOLVERS, BipedEnv, EnvConfig


def run(solver: str, soil: str, worlds: int, seconds: float, device) -> dict:
    config = EnvConfig(soil=soil, solver=solver, gait="stand", episode_seconds=seconds + 1.0)
    env = BipedEnv(worlds, device, config)
    env.reset()
    zeros = torch.zeros(worlds, 7, device=env.device)
    pelvis = torch.as_tensor(env.indices.pelvis_body, device=env.device).long()
    start = wp.to_torch(env.state_0.body_q)[pelvis, 2].clone()
    env.step(zeros)  # warm-up: compiles, captures the graph on CUDA
    steps = int(round(seconds / env.control_dt)) - 1
    ended = torch.zeros(worlds, dtype=torch.bool, device=env.device)
    wp.synchronize_device(env.wp_device)
    began = time.perf_counter()
    for _ in range(steps):
        _, _, terminated, truncated, _ = env.step(zeros)
        ended |= terminated | truncated
    wp.synchronize_device(env.wp_device)
    elapsed = time.perf_counter() - began
    height = wp.to_torch(env.state_0.body_q)[pelvis, 2]
    return {
        "device": env.wp_device.name,
        "solver": solver,
        "soil": soil,
        "worlds": worlds,
        "sim_seconds": seconds,
        "stood_all": bool(not ended.any()),
        "finite": bool(torch.isfinite(height).all()),
        "pelvis_drop_m": float((start - height).mean()),
        "world_steps_per_s": worlds * steps * config.substeps / elapsed,
    }


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--device", default=None)
    parser.add_argument("--worlds", type=int, default=4)
    parser.add_argument("--seconds", type=float, default=10.0, help="simulated time per case [s]")
    parser.add_argument("--solvers", nargs="+", default=list(SOLVERS))
    parser.add_argument("--soils", nargs="+", default=["soft", "mid", "lete_sand", "rigid"])
    args = parser.parse_args()
    for solver in args.solvers:
        for soil in args.soils:
            print(json.dumps(run(solver, soil, args.worlds, args.seconds, args.device)), flush=True)


if __name__ == "__main__":
    main()
