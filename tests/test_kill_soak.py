"""Training survives SIGKILL at random moments, some in the middle of a checkpoint write, and stops cleanly on
SIGTERM, with a checkpoint of the step it reached (toy env, CPU).

Each session is a process forked from a fork server that has imported the trainer once, so that a session
starts in milliseconds; the signal is a real SIGKILL or SIGTERM of that process.
"""

from __future__ import annotations

import json
import multiprocessing
import os
import random
import signal
import time
from pathlib import Path

import toy_train

from warpbiped.train.checkpoint import (
    SLOW_WRITE_VARIABLE,
    list_checkpoints,
    load_checkpoint,
)

CHECKPOINT_EVERY, LOG_EVERY, TOTAL_STEPS, WORLDS = 10, 5, 600, 4


def newest_step(run: Path) -> int:
    found = list_checkpoints(run / "checkpoints")
    return int(found[-1].stem.split("_")[1]) if found else 0


def logged_steps(run: Path) -> list[int]:
    """The env steps of the run's metrics rows; none while the file is absent (a starting session may be moving an
    earlier run's files aside as this reads)."""
    try:
        text = (run / "metrics.jsonl").read_text()
    except FileNotFoundError:
        return []
    return [json.loads(line)["env_step"] for line in text.splitlines() if line.endswith("}")]


def inode(path: Path) -> int | None:
    """The file's inode, None while it is absent (read once: it may vanish between an exists() and a stat())."""
    try:
        return path.stat().st_ino
    except FileNotFoundError:
        return None


def temporary_files(run: Path) -> set[str]:
    """The checkpoint writes' temporary files: one is under way, or a SIGKILL left it (never read)."""
    folder = run / "checkpoints"
    return {path.name for path in folder.iterdir() if path.name.endswith(".tmp")} if folder.is_dir() else set()


def writing(run: Path) -> bool:
    """Whether a checkpoint write is under way (or was killed): its temporary file exists."""
    return bool(temporary_files(run))


def test_kill_soak(tmp_path, monkeypatch):
    """12 signals after the session wrote its first metrics row: SIGKILLs, every third one in the middle of a
    checkpoint write and the others at a random moment; after each, every checkpoint file loads and at most one
    checkpoint interval is lost. Every third signal is a SIGTERM instead (a job sent to the background, a
    scheduler's stop), half of them in the middle of a checkpoint write: the session then ends by itself (exit 0)
    with a checkpoint of the last step it logged, nothing lost, no temporary file left. At the end the resumed run
    completes with every metrics row exactly once."""
    rng = random.Random(0)
    run = tmp_path / "run"
    monkeypatch.setenv(SLOW_WRITE_VARIABLE, "0.02")  # the forked sessions inherit it
    monkeypatch.setenv("OMP_NUM_THREADS", "1")
    context = multiprocessing.get_context("forkserver")
    # what a session would import first: the trainer, and torch._dynamo, which Adam imports when first made
    context.set_forkserver_preload(["toy_train", "warpbiped.train.ddpg", "torch._dynamo"])
    arguments = [
        str(run),
        "--transitions",
        str(WORLDS * TOTAL_STEPS),
        "--checkpoint-every",
        str(CHECKPOINT_EVERY),
        "--log-every",
        str(LOG_EVERY),
    ]
    kills = mid_write = 0
    stops = set()  # env steps at which a SIGTERM stopped a session: each leaves a row off the log_every grid
    while kills < 12:
        resumed_from = newest_step(run)
        metrics = run / "metrics.jsonl"
        old_file = inode(metrics)  # a session rewrites it as it starts
        stale = temporary_files(run)  # left by SIGKILLs of earlier sessions
        session = context.Process(target=toy_train.main, args=([*arguments, *(["--resume"] if resumed_from else [])],))
        session.start()
        deadline = time.monotonic() + 60

        def started(metrics=metrics, old_file=old_file, resumed_from=resumed_from) -> bool:
            now = inode(metrics)
            return now is not None and now != old_file and max(logged_steps(run), default=0) > resumed_from

        while not started() and session.is_alive() and time.monotonic() < deadline:
            time.sleep(0.005)  # wait until this session writes its first row: training is running
        terminate = kills % 3 == 2
        if kills % 3 == 0 or kills % 6 == 5:
            while not temporary_files(run) - stale and session.is_alive() and time.monotonic() < deadline:
                time.sleep(0.001)  # the write sleeps SLOW_WRITE_VARIABLE seconds before its rename
        else:
            time.sleep(rng.uniform(0.0, 0.3))
        os.kill(session.pid, signal.SIGTERM if terminate else signal.SIGKILL)
        session.join(timeout=60)
        kills += 1
        for path in list_checkpoints(run / "checkpoints"):
            load_checkpoint(path)  # never a partial checkpoint under a checkpoint's name
        if terminate:
            assert session.exitcode == 0, f"SIGTERM: the session ended with {session.exitcode}"
            assert newest_step(run) == max(logged_steps(run)) > resumed_from  # nothing lost
            assert temporary_files(run) <= stale  # a SIGTERM mid-write lets the write finish
            stops.add(newest_step(run))
        else:
            assert session.exitcode == -signal.SIGKILL, f"the session ended by itself ({session.exitcode})"
            mid_write += bool(temporary_files(run) - stale)
            assert max(logged_steps(run)) - newest_step(run) <= CHECKPOINT_EVERY  # at most one interval lost
        assert newest_step(run) >= resumed_from
    assert mid_write >= 2  # of the 4 SIGKILLs aimed at a write

    final = context.Process(target=toy_train.main, args=([*arguments, "--resume"],))
    final.start()
    final.join(timeout=120)
    assert final.exitcode == 0
    assert newest_step(run) == TOTAL_STEPS
    assert not writing(run)
    assert logged_steps(run) == sorted(set(range(LOG_EVERY, TOTAL_STEPS + 1, LOG_EVERY)) | stops)
