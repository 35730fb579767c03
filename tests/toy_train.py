"""Train on the toy env as ``warpbiped train`` trains on the biped, for the tests of several processes and kills.

    python tests/toy_train.py OUT [--algo td3] [--transitions N] [--resume] [--params FILE] [--progress]
    torchrun --nproc-per-node 2 tests/toy_train.py OUT ...

Under torchrun every rank joins the gloo group and trains its own 4-world ReachEnv; rank 0 prints the
summary. ``--params FILE`` makes every rank save its final network parameters to FILE with its rank appended.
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
    parser.add_argument("--algo", default="td3")
    parser.add_argument("--transitions", type=int, default=4 * 40)
    parser.add_argument("--checkpoint-every", type=int, default=10)
    parser.add_argument("--log-every", type=int, default=5)
    parser.add_argument("--resume", action="store_true")
    parser.add_argument("--params")
    parser.add_argument("--progress", action="store_true", help="progress output (plain lines: stderr is a pipe)")
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    if distributed.launched_by_torchrun():
        distributed.init_from_environment("cpu")
    module = algorithm_module(args.algo)
    config = dataclasses.replace(module.configure(args.algo, "cpu", 4), **SMALL[args.algo])
    loop = LoopConfig(total_transitions=args.transitions, checkpoint_every=args.checkpoint_every,
                      log_every=args.log_every)
    if args.params:  # every rank saves its algorithm state (networks, optimisers) as the run ends
        summary_of = Run.summary

        def save_and_summarise(run, updates):
            torch.save(run.algorithm_state(), f"{args.params}{distributed.rank()}")
            return summary_of(run, updates)

        Run.summary = save_and_summarise
    summary = module.train(ReachEnv(4), config, args.out, loop, resume=args.resume, progress=args.progress)
    if distributed.is_main():
        print(json.dumps(summary), flush=True)
    if distributed.world_size() > 1:
        torch.distributed.destroy_process_group()


if __name__ == "__main__":
    main()
