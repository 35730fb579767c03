"""``warpbiped train``: the configs from the preset, the flags and ``--set``, the env(s), and the algorithm's run."""

from __future__ import annotations

import argparse
import dataclasses
import os
import signal
import sys

import torch.distributed

from warpbiped.cli.common import check_numbers, default_device, naming_flags, soil_help
from warpbiped.env import BipedEnv, EnvConfig
from warpbiped.env.memory import check_env_fits
from warpbiped.paths import check_output_folder, json_text
from warpbiped.train import distributed
from warpbiped.train.algorithms import ALGORITHMS, algorithm_module
from warpbiped.train.config import TASKS, LoopConfig, apply_overrides
from warpbiped.train.evaluator import Evaluator

CPU_TRAIN = {"num_worlds": 16, "total_steps": 16 * 400, "preset": "cpu"}
"""Defaults of ``warpbiped train`` on a machine without CUDA: a run of a few minutes on 2 cores."""
CUDA_TRAIN = {"num_worlds": 4096, "total_steps": 4096 * 15_000, "preset": "fast"}
"""Defaults of ``warpbiped train`` on CUDA."""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--algo",
        choices=sorted(ALGORITHMS),
        help="algorithm (default: ppo with the fast preset, the CUDA default; ddpg with paper and cpu)",
    )
    parser.add_argument(
        "--device", default=None, help="cuda:0 when present, else cpu (under torchrun: cuda:LOCAL_RANK)"
    )
    parser.add_argument(
        "--num-worlds",
        type=int,
        help=f"parallel worlds per process (cpu {CPU_TRAIN['num_worlds']}, cuda {CUDA_TRAIN['num_worlds']})",
    )
    parser.add_argument(
        "--soil",
        default="soft",
        help=f"{soil_help()}, rigid or random (drawn per world; default soft)",
    )
    parser.add_argument(
        "--task",
        choices=sorted(TASKS),
        default="study",
        help="the env's task, its changes applied before --set: study (the study's, the default) or command "
        "(commanded walking: a commanded forward speed observed and tracked; docs/training.md, Commanded walking)",
    )
    parser.add_argument(
        "--gait",
        choices=["off", "track", "residual"],
        help="reference gait: residual (its joint PD is the base, the policy adds torques; the "
        "default), track (reward term only) or off (the study's setup; the default with --preset "
        "paper)",
    )
    parser.add_argument(
        "--total-steps",
        type=int,
        help=f"transitions to collect over all processes, env steps x worlds (cpu "
        f"{CPU_TRAIN['total_steps']}, cuda {CUDA_TRAIN['total_steps']})",
    )
    parser.add_argument(
        "--preset",
        help="hyperparameters: paper, fast or cpu for ddpg/td3; fast or cpu for ppo "
        "(default cpu on the CPU, fast on CUDA)",
    )
    parser.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="SECTION.FIELD=VALUE",
        help="set any hyperparameter after the preset and the flags, e.g. algo.batch_size=1024, "
        "env.rewards.alive=1.0, train.checkpoint_every=1000 (sections: algo, env, train); repeatable",
    )
    parser.add_argument("--out", default="runs/default", help="run folder: checkpoints, logs (default runs/default)")
    parser.add_argument("--resume", action="store_true", help="continue from the newest checkpoint in --out")
    parser.add_argument(
        "--init-from",
        metavar="CHECKPOINT",
        help="start a new run from this checkpoint's networks and observation normaliser (fine-tuning: the same "
        "algorithm, robot, observation and actions; this run's hyperparameters and env, counters from 0)",
    )
    parser.add_argument(
        "--seed",
        type=int,
        default=0,
        help="seed of the networks (default 0); each process and resumed session explores with its "
        "own stream drawn from it and its rank",
    )
    parser.add_argument(
        "--eval-worlds",
        type=int,
        help="evaluate during training on this many worlds of a separate env (default: no evaluation)",
    )
    parser.add_argument(
        "--eval-every-s", type=float, default=60.0, help="seconds of training between evaluations (default 60)"
    )
    parser.add_argument("--eval-seconds", type=float, default=30.0, help="evaluation episode length [s] (default 30)")
    parser.add_argument(
        "--eval-set",
        action="append",
        default=[],
        metavar="env.FIELD=VALUE",
        help="change the evaluation's env after the run's own, as --set does (default: the training env with full "
        "pushes), e.g. env.soil=soft env.ground_ranges.enabled=false env.command.speed_range=1,1; repeatable",
    )
    parser.add_argument(
        "--eval-distance",
        type=float,
        default=25.0,
        help="distance an evaluation episode must walk to succeed [m] (default 25; not used when the command is "
        "observed, e.g. --task command: an episode succeeds by reaching its time limit, and the best checkpoint has "
        "the lowest speed-tracking error among the highest success rates)",
    )


def _check_train_args(args) -> None:
    """Every numeric train flag given must be positive (the seed non-negative); ``--init-from`` names a file and
    comes without ``--resume``."""
    positive = ("num_worlds", "total_steps", "eval_worlds", "eval_every_s", "eval_seconds", "eval_distance")
    check_numbers(args, positive, ("seed",))
    if args.init_from is not None:
        if args.resume:
            raise ValueError(f"--init-from {args.init_from!r} starts a new run and --resume continues one: give one")
        if not os.path.isfile(args.init_from):
            raise FileNotFoundError(f"--init-from {args.init_from!r}: no such checkpoint file")


def run(args) -> int:
    """Train; the exit status: 0, or 128 + the signal's number for a run a signal stopped (it wrote a
    checkpoint: 130 Ctrl-C, 143 SIGTERM, 129 SIGHUP)."""
    _check_train_args(args)
    if distributed.launched_by_torchrun():
        device = distributed.init_from_environment(args.device)
    else:
        device = default_device(args.device)
    try:
        summary = _train(args, device)
    finally:
        if distributed.world_size() > 1:
            distributed.barrier()
            torch.distributed.destroy_process_group()
    if not summary["interrupted"]:
        return 0
    stopped_by = summary["signal"] or "SIGINT"  # a KeyboardInterrupt without a signal is Ctrl-C's
    if distributed.is_main():
        print(f"warpbiped: {stopped_by}: wrote {summary['checkpoint']}; continue with --resume", file=sys.stderr)
    return 128 + signal.Signals[stopped_by]


def _eval_config(args, env_config: EnvConfig) -> EnvConfig | None:
    """The env of the evaluations during training (None without ``--eval-worlds``): ``env_config`` with full pushes,
    ``--eval-seconds`` long episodes and the ``--eval-set`` changes; a ValueError names a bad one, or one that
    changes the robot or the observation."""
    if not args.eval_worlds:
        if args.eval_set:
            raise ValueError(f"--eval-set {args.eval_set[0]!r} needs --eval-worlds: there is no evaluation to change")
        return None
    eval_config = apply_overrides({"env": env_config.for_evaluation()}, args.eval_set, "--eval-set")["env"]
    with naming_flags({"episode_seconds": "--eval-seconds"}):
        eval_config = dataclasses.replace(eval_config, episode_seconds=args.eval_seconds)
    if (eval_config.action_names, eval_config.obs_dim) != (env_config.action_names, env_config.obs_dim):
        raise ValueError(
            f"--eval-set {' '.join(args.eval_set)}: the evaluation's robot, actions or observation "
            f"({eval_config.robot}, {len(eval_config.action_names)} actions, {eval_config.obs_dim} columns) differs "
            f"from the training's ({env_config.robot}, {len(env_config.action_names)} actions, "
            f"{env_config.obs_dim} columns): the policy cannot run there"
        )
    return eval_config


def _train(args, device) -> dict:
    """Build the configs (preset, flags, then --set), the env(s), and run the algorithm; its summary."""
    defaults = CUDA_TRAIN if device.startswith("cuda") else CPU_TRAIN
    preset = args.preset or defaults["preset"]
    num_worlds = args.num_worlds or defaults["num_worlds"]
    # each preset's default algorithm: PPO for fast, DDPG for paper (the study's) and cpu
    module = algorithm_module(args.algo or ("ppo" if preset == "fast" else "ddpg"))
    gait = args.gait or ("off" if preset == "paper" else "residual")  # paper: the study's setup
    sections = {
        "algo": module.configure(args.algo, preset, num_worlds),
        "env": EnvConfig(soil=args.soil, gait=gait, seed=args.seed),
        "train": LoopConfig(total_transitions=args.total_steps or defaults["total_steps"], seed=args.seed),
    }
    sections = apply_overrides(sections, [*TASKS[args.task], *args.set])
    env_config = sections["env"]
    eval_config = _eval_config(args, env_config)
    check_env_fits(env_config, num_worlds + (args.eval_worlds or 0), device, "--num-worlds (and --eval-worlds)")
    if distributed.is_main():
        check_output_folder(args.out, "--out")
    evaluator = None
    if eval_config is not None and distributed.is_main():
        evaluator = Evaluator(
            BipedEnv(args.eval_worlds, device, eval_config),
            args.eval_seconds,
            args.eval_distance,
            tracking=env_config.command.observed,
        )
    env = BipedEnv(num_worlds, device, env_config)
    summary = module.train(
        env,
        sections["algo"],
        args.out,
        sections["train"],
        resume=args.resume,
        init_from=args.init_from,
        env_config=env_config,
        evaluator=evaluator,
        eval_every_s=args.eval_every_s,
    )
    if distributed.is_main():
        print(json_text(summary))
    return summary
