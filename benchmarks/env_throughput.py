"""Environment throughput and solver comparison: a PD-held standing biped on each soil with each solver, and
the contact-free articulation alone, in one run.

    python benchmarks/env_throughput.py --device cpu --worlds 4 --seconds 10 --solvers mujoco featherstone
    python benchmarks/env_throughput.py --device cuda:0 --worlds 4096 16384 --profile
    python benchmarks/env_throughput.py --device cuda:0 --worlds 4096 --set env.terrain.earth_pressure=false
    python benchmarks/env_throughput.py --device cuda:0 --worlds 4096 --soils soft --robots biped7 biped11

For every (robot, solver, soil, worlds): ``gait="stand"`` (joint PD at the physics rate holding the neutral pose,
zero residual torques) for ``--seconds`` of simulated time, then one JSON line: whether every world stayed
finite and standing, the pelvis drop (sinkage), the soil memory per world and physics world-steps per second
(worlds x physics steps / wall time, after a warm-up control step; on CUDA the control step is a replayed
CUDA graph). Soil ``articulation`` is the floor under all of them: the solver stepping the robots with no
contact and no soil (free fall, no env bookkeeping), same worlds, same physics step, also as a graph.
``--profile`` adds the per-kernel GPU times of one uncaptured control step (the largest first). ``--set
env.FIELD=VALUE`` changes the env as ``warpbiped train --set`` does (e.g. the model's switches, to measure what a
model feature costs in the same run); each line names its changes. ``--robots`` measures each robot variant
(``env.robot``, each with its default root) in the same run; each line names its robot.
"""

from __future__ import annotations

import argparse
import collections
import itertools
import json
import time

import newton
import torch
import warp as wp
from timing import timed

from warpbiped.env import SOLVERS, BipedEnv, EnvConfig
from warpbiped.robot import ROBOTS, RobotConfig
from warpbiped.robot.model import build_model
from warpbiped.train.config import apply_overrides

ARTICULATION = "articulation"
"""The contact-free case: the solver alone."""


def kernel_profile(step, device, top: int = 12) -> list[tuple[str, float]]:
    """(kernel, total ms) of one call of ``step``, the ``top`` largest (CUDA only)."""
    if not device.is_cuda:
        return []
    wp.timing_begin(cuda_filter=wp.TIMING_KERNEL)
    step()
    results = wp.timing_end()
    totals = collections.Counter()
    for r in results:
        totals[r.name.split("_", 1)[0] if r.name.startswith("sm") else r.name] += r.elapsed
    return [(name, round(ms, 4)) for name, ms in totals.most_common(top)]


def run_env(
    robot: str, solver: str, soil: str, worlds: int, seconds: float, device, profile: bool, changes: list[str]
) -> dict:
    config = EnvConfig(
        robot=robot,
        soil=soil,
        solver=solver,
        gait="stand",
        episode_seconds=seconds + 1.0,
        reset_noise_rad=0.0,
        reset_noise_rad_s=0.0,
    )
    config = apply_overrides({"env": config}, changes)["env"]
    env = BipedEnv(worlds, device, config)
    env.reset()
    zeros = torch.zeros(worlds, env.action_dim, device=env.device)
    pelvis = torch.as_tensor(env.indices.pelvis_body, device=env.device).long()
    start = wp.to_torch(env.state_0.body_q)[pelvis, 2].clone()
    env.step(zeros)  # warm-up: compiles, captures the graph on CUDA
    kernels = kernel_profile(env._control_step, env.wp_device) if profile else []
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
        "robot": robot,
        "solver": solver,
        "soil": soil,
        "worlds": worlds,
        "sim_seconds": seconds,
        "stood_all": bool(not ended.any()),
        "finite": bool(torch.isfinite(height).all()),
        "pelvis_drop_m": float((start - height).mean()),
        "soil_bytes_per_world": 0 if env.terrain is None else env.terrain.bytes_per_world,
        "world_steps_per_s": worlds * steps * config.substeps / elapsed,
        "set": changes,
        **({"kernel_ms_per_control_step": kernels} if profile else {}),
    }


def run_articulation(robot: str, solver: str, worlds: int, seconds: float, device, profile: bool) -> dict:
    """The solver alone on the robots, no contacts (the env's physics step without soil, ground or env
    kernels)."""
    config = EnvConfig(robot=robot, solver=solver)
    model = build_model(worlds, device, root=config.root_joint, robot=RobotConfig(name=robot)).model
    if solver == "mujoco":
        solver_ = newton.solvers.SolverMuJoCo(
            model, use_mujoco_cpu=False, use_mujoco_contacts=True, disable_contacts=True
        )
    else:
        solver_ = newton.solvers.SolverFeatherstone(model)
    states = [model.state(), model.state()]
    control = model.control()

    def control_step():
        for _ in range(config.substeps):
            states[0].clear_forces()
            solver_.step(states[0], states[1], control, None, config.physics_dt)
            states[0], states[1] = states[1], states[0]

    device = wp.get_device(device)
    kernels = kernel_profile(control_step, device) if profile else []
    steps = int(round(seconds / config.control_dt))
    elapsed = timed(control_step, steps, device)
    return {
        "robot": robot,
        "solver": solver,
        "soil": ARTICULATION,
        "worlds": worlds,
        "sim_seconds": seconds,
        "world_steps_per_s": worlds * steps * config.substeps / elapsed,
        **({"kernel_ms_per_control_step": kernels} if profile else {}),
    }


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--device", default=None)
    parser.add_argument("--worlds", type=int, nargs="+", default=[4])
    parser.add_argument("--seconds", type=float, default=10.0, help="simulated time per case [s]")
    parser.add_argument("--solvers", nargs="+", default=["mujoco"], choices=list(SOLVERS))
    parser.add_argument(
        "--soils",
        nargs="+",
        default=["soft", "rigid", ARTICULATION],
        help=f"soft, mid, lete_sand, rigid and/or {ARTICULATION} (the contact-free solver alone)",
    )
    parser.add_argument("--robots", nargs="+", default=["biped7"], choices=list(ROBOTS), help="robot variants")
    parser.add_argument("--profile", action="store_true", help="per-kernel GPU times of one control step")
    parser.add_argument("--set", action="append", default=[], metavar="env.FIELD=VALUE", help="change the env")
    args = parser.parse_args()
    device = wp.get_device(args.device)
    name = torch.cuda.get_device_name(device.ordinal) if device.is_cuda else "cpu"
    print(f"# {name} ({device.alias})", flush=True)
    for robot, worlds, solver, soil in itertools.product(args.robots, args.worlds, args.solvers, args.soils):
        if soil == ARTICULATION:
            result = run_articulation(robot, solver, worlds, args.seconds, device, args.profile)
        else:
            result = run_env(robot, solver, soil, worlds, args.seconds, device, args.profile, args.set)
        print(json.dumps({"device": name, **result}), flush=True)


if __name__ == "__main__":
    main()
