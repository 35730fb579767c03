"""Training throughput against env-only throughput, per algorithm, in one run.

    python benchmarks/train_throughput.py --device cuda:0 --num-worlds 4096 --seconds 60 --algos td3,ppo
    python benchmarks/train_throughput.py --device cuda:0 --algos td3 --set algo.cuda_graph=true
    python benchmarks/train_throughput.py --device cpu --num-worlds 4 --seconds 10 --algos ddpg,td3,ppo
    python benchmarks/train_throughput.py --device cuda:0 --algos ppo --task command --set env.robot=biped11
    python benchmarks/train_throughput.py --device cuda:0 --algos ppo --task command --seconds 10 --profile 25

For each algorithm, on one env (``--soil``, ``--gait``, ``--task``, the algorithm's ``--preset``, then ``--set``
overrides of the ``algo``, ``train`` and ``env`` sections, as in ``warpbiped train``): first ``--seconds`` of env
steps with uniformly random actions (env only), then ``--seconds`` of training (the full loop: collector, learner,
metrics; no checkpoints but the last). Prints one JSON line per algorithm: the device's name, the task and robot,
transitions/s and physics world-steps/s (transitions × physics steps per control step) of both, and their ratio.
Training throughput is that of the metrics rows after the first (which holds compilation, graph capture and the
random-action warm-up). ``--profile ROWS`` runs the training measurement under ``torch.profiler`` and prints, before
its JSON line, the ROWS operators with the most self CUDA time and the ROWS with the most self CPU time (the env's
CUDA graph replays as kernels of its own names).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import tempfile
import time
from pathlib import Path

import torch
import warp as wp
from timing import device_name, steady_training_rate

from warpbiped.env import BipedEnv, EnvConfig
from warpbiped.train.algorithms import algorithm_module
from warpbiped.train.config import TASKS, LoopConfig, apply_overrides


def env_only(env: BipedEnv, seconds: float) -> float:
    """Transitions per second of env.step under uniformly random actions."""
    env.reset(seed=0)
    action = torch.rand(env.num_worlds, env.action_dim, device=env.device) * 2 - 1
    env.step(action)  # warm-up: compiles, captures the graph on CUDA
    wp.synchronize_device(env.wp_device)
    steps, began = 0, time.perf_counter()
    while time.perf_counter() - began < seconds:
        env.step(torch.rand(env.num_worlds, env.action_dim, device=env.device) * 2 - 1)
        steps += 1
        if steps % 10 == 0:
            wp.synchronize_device(env.wp_device)
    wp.synchronize_device(env.wp_device)
    return steps * env.num_worlds / (time.perf_counter() - began)


def training(
    env: BipedEnv, algo: str, preset: str, overrides: list[str], env_config: EnvConfig, seconds: float, log_every: int
) -> tuple[float, dict]:
    """Steady transitions per second of a training run of ``seconds``, and its summary."""
    module = algorithm_module(algo)
    loop = LoopConfig(total_transitions=10**15, log_every=log_every, checkpoint_every=10**9, max_wall_s=seconds)
    sections = {"algo": module.configure(algo, preset, env.num_worlds), "train": loop}
    sections = apply_overrides(sections, overrides)
    with tempfile.TemporaryDirectory() as out:
        summary = module.train(env, sections["algo"], out, sections["train"], env_config=env_config, progress=False)
        rate = steady_training_rate(Path(out) / "metrics.jsonl")
    return (summary["transitions_per_s"] if rate is None else rate), summary


@contextlib.contextmanager
def profiled(rows: int):
    """Profile CPU and CUDA activity inside the block and print the ``rows`` top operators by self CUDA time and by
    self CPU time when it closes; ``rows`` 0: no profiling."""
    if rows == 0:
        yield
        return
    activities, keys = [torch.profiler.ProfilerActivity.CPU], ["self_cpu_time_total"]
    if torch.cuda.is_available():
        activities.append(torch.profiler.ProfilerActivity.CUDA)
        keys.insert(0, "self_cuda_time_total")
    with torch.profiler.profile(activities=activities) as profiler:
        yield
    averages = profiler.key_averages()
    for key in keys:
        print(averages.table(sort_by=key, row_limit=rows), flush=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--device", default="cuda:0" if torch.cuda.is_available() else "cpu")
    parser.add_argument("--num-worlds", type=int, default=4096)
    parser.add_argument("--seconds", type=float, default=30.0, help="seconds of each measurement")
    parser.add_argument("--algos", default="td3,ppo", help="comma-separated: ddpg, td3, ppo")
    parser.add_argument("--preset", help="default: fast on CUDA, cpu on the CPU")
    parser.add_argument("--soil", default="soft")
    parser.add_argument("--gait", default="residual")
    parser.add_argument("--log-every", type=int, default=20, help="env steps per metrics row")
    parser.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="SECTION.FIELD=VALUE",
        help="algo.*, train.* or env.* overrides, as in warpbiped train",
    )
    parser.add_argument(
        "--task", default="study", choices=sorted(TASKS), help="the training task, as in warpbiped train"
    )
    parser.add_argument(
        "--profile", type=int, default=0, metavar="ROWS", help="print the training's top ROWS operators (0: off)"
    )
    args = parser.parse_args()
    if args.num_worlds < 1 or args.seconds <= 0 or args.log_every < 1:
        parser.error("--num-worlds, --seconds and --log-every must be positive")
    if args.profile < 0:
        parser.error(f"--profile must be >= 0, got {args.profile}")
    preset = args.preset or ("fast" if args.device.startswith("cuda") else "cpu")
    assignments = [*TASKS[args.task], *args.set]
    env_assignments = [a for a in assignments if a.startswith("env.")]
    learner_assignments = [a for a in assignments if not a.startswith("env.")]
    try:
        env_config = apply_overrides({"env": EnvConfig(soil=args.soil, gait=args.gait)}, env_assignments)["env"]
    except ValueError as error:
        parser.error(str(error))
    env = BipedEnv(args.num_worlds, args.device, env_config)
    substeps = env_config.substeps
    for algo in args.algos.split(","):
        env_rate = env_only(env, args.seconds)
        with profiled(args.profile):
            train_rate, summary = training(
                env, algo, preset, learner_assignments, env_config, args.seconds, args.log_every
            )
        print(
            json.dumps(
                {
                    "algo": algo,
                    "preset": preset,
                    "task": args.task,
                    "robot": env_config.robot,
                    "set": args.set,
                    "device": device_name(args.device),
                    "num_worlds": args.num_worlds,
                    "env_transitions_per_s": env_rate,
                    "env_world_steps_per_s": env_rate * substeps,
                    "train_transitions_per_s": train_rate,
                    "train_world_steps_per_s": train_rate * substeps,
                    "train_over_env": train_rate / env_rate,
                    "train_transitions": summary["transitions"],
                    "train_updates": summary["updates"],
                }
            ),
            flush=True,
        )


if __name__ == "__main__":
    main()
