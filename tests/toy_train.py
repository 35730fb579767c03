"""Train on the toy env as ``warpbiped train`` trains on the biped, for the tests of several processes and kills.

    python tests/toy_train.py OUT [--algo td3[,ppo...]] [--transitions N] [--resume] [--params PREFIX] [--progress]
    torchrun --nproc-per-node 2 tests/toy_train.py OUT ...

Under torchrun every rank joins the gloo group and trains its own 4-world ReachEnv; rank 0 prints the
summary (one JSON line per algorithm). ``--params PREFIX`` makes every rank save its final algorithm state.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).parent))

from toy_env import ReachEnv  # noqa: E402

from warpbiped.train import distributed  # noqa: E402
from warpbiped.train.algorithms import algorithm_module  # noqa: E402
from warpbiped.train.config import LoopConfig  # noqa: E402
from warpbiped.train.loop import Run  # noqa: E402

SMALL = {
    "ddpg": {"hidden_sizes": (16, 16), "batch_size": 32, "learning_starts": 64, "obs_norm": True, "n_step": 2},
    "td3": {"hidden_sizes": (16, 16), "batch_size": 32, "learning_starts": 64, "obs_norm": True, "noise_spread": True},
    "ppo": {"actor_hidden_sizes": (16, 16), "critic_hidden_sizes": (16, 16), "num_steps_per_env": 8},
}
"""Per algorithm: the `cpu` preset shrunk for quick runs."""


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("out")
    parser.add_argument("--algo", default="td3", help="an algorithm, or several comma-separated (each in OUT/ALGO)")
    parser.add_argument("--transitions", type=int, default=4 * 40)
    parser.add_argument("--checkpoint-every", type=int, default=10)
    parser.add_argument("--log-every", type=int, default=5)
    parser.add_argument("--resume", action="store_true")
    parser.add_argument("--params", help="every rank saves its final algorithm state to PARAMS[ALGO]RANK")
    parser.add_argument("--progress", action="store_true", help="progress output (plain lines: stderr is a pipe)")
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    if distributed.launched_by_torchrun():
        distributed.init_from_environment("cpu")
    algorithms = args.algo.split(",")
    summary_of = Run.summary
    for algo in algorithms:
        out = Path(args.out) / algo if len(algorithms) > 1 else Path(args.out)
        if args.params:  # every rank saves its algorithm state (networks, optimisers, normaliser) as the run ends
            params = f"{args.params}{algo}{distributed.rank()}"

            def save_and_summarise(run, updates, params=params):
                torch.save(run.algorithm_state(), params)
                return summary_of(run, updates)

            Run.summary = save_and_summarise
        module = algorithm_module(algo)
        config = dataclasses.replace(module.configure(algo, "cpu", 4), **SMALL[algo])
        loop = LoopConfig(
            total_transitions=args.transitions, checkpoint_every=args.checkpoint_every, log_every=args.log_every
        )
        summary = module.train(ReachEnv(4), config, out, loop, resume=args.resume, progress=args.progress)
        if distributed.is_main():
            print(json.dumps(summary), flush=True)
    Run.summary = summary_of
    if distributed.world_size() > 1:
        torch.distributed.destroy_process_group()


if __name__ == "__main__":
    main()
