"""Data-parallel training through torch.distributed: two gloo processes under torchrun on the toy env (CPU)."""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
from pathlib import Path

import torch

TOY_TRAIN = Path(__file__).parent / "toy_train.py"


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def toy_train(out, *args, processes: int = 1) -> list[dict]:
    """Run tests/toy_train.py (under torchrun with ``processes`` > 1); return rank 0's summaries."""
    launcher = [sys.executable]
    if processes > 1:
        launcher += [
            "-m",
            "torch.distributed.run",
            "--nproc-per-node",
            str(processes),
            "--master-addr",
            "127.0.0.1",
            "--master-port",
            str(free_port()),
        ]
    environment = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path), "OMP_NUM_THREADS": "1"}
    result = subprocess.run(
        [*launcher, str(TOY_TRAIN), str(out), *args],
        capture_output=True,
        text=True,
        timeout=240,
        env=environment,
        check=False,
    )
    assert result.returncode == 0, result.stderr[-3000:]
    return [json.loads(line) for line in result.stdout.strip().splitlines() if line.startswith("{")]


def assert_identical(a, b, where="state"):
    if isinstance(a, torch.Tensor):
        assert a.dtype == b.dtype and torch.equal(a, b), where
    elif isinstance(a, dict):
        assert a.keys() == b.keys(), where
        for key in a:
            assert_identical(a[key], b[key], f"{where}.{key}")
    elif isinstance(a, (list, tuple)):
        assert len(a) == len(b), where
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            assert_identical(x, y, f"{where}[{i}]")
    else:
        assert a == b, where


def test_two_ranks_stay_identical_write_one_run_and_resume_in_one_process(tmp_path):
    """TD3 and PPO, each 40 env steps of 2 ranks × 4 worlds, in one torchrun launch; then each resumed in one
    process for 20 env steps more."""
    algorithms = ["td3", "ppo"]
    summaries = toy_train(
        tmp_path / "runs",
        "--algo",
        ",".join(algorithms),
        "--transitions",
        str(2 * 4 * 40),
        "--params",
        str(tmp_path / "params_"),
        processes=2,
    )
    resumed = toy_train(
        tmp_path / "runs", "--algo", ",".join(algorithms), "--transitions", str(2 * 4 * 40 + 4 * 20), "--resume"
    )
    for algo, summary, again in zip(algorithms, summaries, resumed, strict=True):
        run = tmp_path / "runs" / algo
        assert summary["transitions"] == 2 * 4 * 40 and summary["env_steps"] == 40 and summary["updates"] > 0
        ranks = [torch.load(tmp_path / f"params_{algo}{r}", weights_only=True) for r in (0, 1)]
        assert_identical(ranks[0], ranks[1])  # networks, optimiser states and normaliser, bit for bit
        assert ranks[0]["obs_normalizer"]["count"] == 2 * 4 * 40  # statistics of both ranks' observations
        state = torch.load(run / "checkpoints" / "checkpoint_000000000040.pt", weights_only=True)
        assert state["env_step"] == 40 and state["transitions"] == 2 * 4 * 40
        assert_identical(state["agent"], ranks[0]["agent"])
        assert json.loads((run / "config.json").read_text())["world_size"] == 1  # rewritten by the resumed run
        assert sorted(p.name for p in run.iterdir()) == ["checkpoints", "config.json", "metrics.jsonl", "tensorboard"]
        assert len(list((run / "tensorboard").iterdir())) == 2  # one events file per session, from rank 0 only
        rows = [json.loads(line) for line in (run / "metrics.jsonl").read_text().splitlines()]
        assert [row["env_step"] for row in rows] == list(range(5, 61, 5))  # one log, each row once
        assert rows[7]["transitions"] == 2 * 4 * 40 and rows[-1]["transitions"] == 2 * 4 * 40 + 4 * 20
        assert again["resumed_from"].endswith("checkpoint_000000000040.pt") and again["env_steps"] == 60
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        "params_ppo0",
        "params_ppo1",
        "params_td30",
        "params_td31",
        "runs",
    ]
