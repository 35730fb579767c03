"""benchmarks/command_walk.sh: it passes a SIGTERM on to the runs it started and waits for them, hands INIT_FROM
to each training, and benchmarks the training's env (PARTS=throughput)."""

import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parents[1] / "benchmarks" / "command_walk.sh"

FAKE_TRAIN = """#!/usr/bin/env bash
# a training that takes a while to write its checkpoint after a SIGTERM, as warpbiped train does
out=""; while [ $# -gt 0 ]; do [ "$1" = --out ] && out=$2; shift; done
trap 'kill $! 2>/dev/null; sleep 1; echo written > "$out.checkpoint"; exit 0' TERM
echo started > "$out.started"
sleep 60 & wait
"""


RECORD_ARGS = """#!/usr/bin/env bash
# a training that writes its arguments next to its --out folder
out=""; for a in "$@"; do [ "$prev" = --out ] && out=$a; prev=$a; done
echo "$@" > "$out.args"
"""

NEEDS_BASH = pytest.mark.skipif(sys.platform == "win32" or shutil.which("bash") is None, reason="needs bash")


def script_env(tmp_path: Path, warpbiped: str, **variables: str) -> dict:
    """The environment of a script run whose PATH finds ``warpbiped`` (the script's text) and a fake nvidia-smi,
    with OUT under ``tmp_path``, the seeds 0 and 1, the train part only, and ``variables``."""
    bin_dir = tmp_path / "bin"
    bin_dir.mkdir()
    for name, text in (("warpbiped", warpbiped), ("nvidia-smi", "#!/usr/bin/env bash\necho fake card\n")):
        (bin_dir / name).write_text(text)
        (bin_dir / name).chmod(0o755)
    path = f"{bin_dir}{os.pathsep}{os.environ['PATH']}"
    return {**os.environ, "PATH": path, "OUT": str(tmp_path / "out"), "SEEDS": "0 1", "PARTS": "train", **variables}


@NEEDS_BASH
def test_a_sigterm_reaches_every_training_and_the_script_waits_for_their_checkpoints(tmp_path):
    env = script_env(tmp_path, FAKE_TRAIN)
    script = subprocess.Popen(["bash", str(SCRIPT)], env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    runs = [tmp_path / "out" / "runs" / f"seed{seed}" for seed in (0, 1)]
    deadline = time.monotonic() + 30.0
    while not all(Path(f"{run}.started").exists() for run in runs):
        assert script.poll() is None and time.monotonic() < deadline, "the trainings did not start"
        time.sleep(0.05)
    script.send_signal(signal.SIGTERM)  # to the script alone: it must pass the signal on
    assert script.wait(timeout=30) == 128 + signal.SIGTERM
    assert [Path(f"{run}.checkpoint").exists() for run in runs] == [True, True]


@NEEDS_BASH
def test_init_from_reaches_every_training(tmp_path):
    env = script_env(tmp_path, RECORD_ARGS, INIT_FROM="some dir/best.pt")
    subprocess.run(["bash", str(SCRIPT)], env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, check=True)
    for seed in (0, 1):
        args = (tmp_path / "out" / "runs" / f"seed{seed}.args").read_text()
        assert "--init-from some dir/best.pt" in args and "--resume" not in args


@NEEDS_BASH
def test_throughput_benchmarks_the_training_env(tmp_path):
    """PARTS=throughput runs benchmarks/train_throughput.py on the training's env, SET included, with PPO."""
    env = script_env(tmp_path, RECORD_ARGS, PARTS="throughput", NUM_WORLDS="8192", SET="env.clock_action=0.5")
    python = tmp_path / "bin" / "python"
    python.write_text(f'#!/usr/bin/env bash\necho "$@" > "{tmp_path}/python.args"\n')
    python.chmod(0o755)
    subprocess.run(["bash", str(SCRIPT)], env={**env, "PYTHON": str(python)}, stdout=subprocess.DEVNULL, check=True)
    args = (tmp_path / "python.args").read_text().split()
    assert args[:2] == ["benchmarks/train_throughput.py", "--device"]
    assert args[args.index("--num-worlds") + 1] == "8192" and args[args.index("--algos") + 1] == "ppo"
    assert "--algo" not in args and "--task" in args and "env.clock_action=0.5" in args
