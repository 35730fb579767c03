"""Nothing lost, nothing silent: signals stop a run with a checkpoint, nothing is overwritten, every JSON file is
strict JSON, and every expected failure is ``warpbiped: error: ...`` with exit status 2 (toy env, CPU)."""

from __future__ import annotations

import dataclasses
import json
import math
import os
import signal
import time

import pytest
import torch
from toy_env import ReachEnv

from warpbiped import paths
from warpbiped.cli import export as export_command
from warpbiped.cli import main
from warpbiped.cli import train as train_command
from warpbiped.env import memory
from warpbiped.train.checkpoint import check_finite, list_checkpoints, load_checkpoint, save_checkpoint
from warpbiped.train.config import LoopConfig, apply_overrides, write_json_atomic
from warpbiped.train.ddpg import PRESETS, train
from warpbiped.train.loop import StopSignals

pytestmark = pytest.mark.usefixtures("one_torch_thread")

SMALL = dict(hidden_sizes=(8, 8), batch_size=8, learning_starts=8)


def fit(env, out_dir, steps: int, *, resume=False, **loop) -> dict:
    """DDPG on ``env`` for ``steps`` env steps, a metrics row every 5."""
    loop = LoopConfig(total_transitions=steps * env.num_worlds, log_every=5, **loop)
    return train(env, dataclasses.replace(PRESETS["cpu"](), **SMALL), out_dir, loop, resume=resume, progress=False)


class SignalledEnv(ReachEnv):
    """Sends its own process ``signal_number`` in its ``at``-th step (as a scheduler or a shell would)."""

    def __init__(self, num_worlds, at, signal_number):
        super().__init__(num_worlds)
        self.at, self.signal_number = at, signal_number

    def step(self, action):
        if self.steps + 1 == self.at:
            os.kill(os.getpid(), self.signal_number)
        return super().step(action)


def strict_json(text: str):
    """``json.loads`` that refuses NaN and Infinity."""
    return json.loads(text, parse_constant=lambda name: pytest.fail(f"{name} in JSON"))


# ---------------------------------------------------------------------------------------------------------------
# 1. Signals
# ---------------------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("name", ["SIGTERM", "SIGHUP", "SIGINT"])
def test_a_signal_writes_a_checkpoint_and_the_run_resumes_from_it(tmp_path, name, request):
    number = signal.Signals[name]
    if signal.getsignal(number) is signal.SIG_IGN:  # under nohup, where a run leaves the ignored signal ignored
        signal.signal(number, signal.SIG_DFL)
        request.addfinalizer(lambda: signal.signal(number, signal.SIG_IGN))
    before = signal.getsignal(number)
    summary = fit(SignalledEnv(2, at=13, signal_number=number), tmp_path, steps=40)
    assert summary["interrupted"] and summary["signal"] == name and summary["env_steps"] == 12
    assert summary["checkpoint"].endswith("checkpoint_000000000012.pt")
    assert signal.getsignal(number) == before  # the run's handler is gone again
    rows = [json.loads(line) for line in (tmp_path / "metrics.jsonl").read_text().splitlines()]
    assert [row["env_step"] for row in rows] == [5, 10, 12]
    resumed = fit(ReachEnv(2), tmp_path, steps=20, resume=True)
    assert resumed["resumed_from"] == summary["checkpoint"] and resumed["env_steps"] == 20
    assert not resumed["interrupted"] and resumed["signal"] is None


def test_a_signal_waits_for_a_write_and_an_ignored_one_stays_ignored():
    signals, interrupt = StopSignals(), signal.getsignal(signal.SIGINT)
    previous = signal.signal(signal.SIGHUP, signal.SIG_IGN)  # as under nohup
    try:
        signals.install()
        with pytest.raises(KeyboardInterrupt):
            with signals.held():
                os.kill(os.getpid(), signal.SIGTERM)
                written = True  # the block goes on to its end
        assert written and signals.received == "SIGTERM"
        os.kill(os.getpid(), signal.SIGHUP)  # ignored: nothing raised
        signals.hold()
        os.kill(os.getpid(), signal.SIGINT)  # recorded only, once the run is stopping
        assert signals.received == "SIGTERM"
    finally:
        signals.restore()
        signal.signal(signal.SIGHUP, previous)
    assert signal.getsignal(signal.SIGINT) is interrupt


def test_an_interrupted_train_exits_128_plus_the_signal(monkeypatch, capsys):
    for name, status in [("SIGTERM", 143), ("SIGHUP", 129), (None, 130)]:
        summary = {"interrupted": True, "signal": name, "checkpoint": "run/checkpoints/checkpoint_000000000012.pt"}
        monkeypatch.setattr(train_command, "_train", lambda args, device, summary=summary: summary)
        assert main(["train", "--device", "cpu"]) == status
        assert "continue with --resume" in capsys.readouterr().err
    monkeypatch.setattr(train_command, "_train", lambda args, device: {"interrupted": False, "signal": None})
    assert main(["train", "--device", "cpu"]) == 0


class SlowFirstStepEnv(ReachEnv):
    """Its first step of each instance (a session's) takes ``first_s`` longer, as a kernel compile does."""

    def __init__(self, num_worlds, first_s):
        super().__init__(num_worlds)
        self.first_s, self.stepped = first_s, False

    def step(self, action):
        if not self.stepped:
            time.sleep(self.first_s)
            self.stepped = True
        return super().step(action)


def test_a_sessions_first_env_step_is_not_training_time(tmp_path):
    """wall_s leaves out each session's first env step (a 0.5 s stand-in for the kernel compile), also in a resumed
    session, so the run's wall_s stays at least 2 x 0.5 s below the two sessions' elapsed time."""
    elapsed = 0.0
    for steps, resume in ((10, False), (20, True)):
        began = time.perf_counter()
        summary = fit(SlowFirstStepEnv(2, first_s=0.5), tmp_path, steps=steps, resume=resume)
        elapsed += time.perf_counter() - began
    assert summary["env_steps"] == 20 and 0.0 < summary["wall_s"] <= elapsed - 1.0


@pytest.mark.parametrize(("every_s", "expected"), [(1e-9, [5, 10, 15, 20]), (None, [20])])
def test_checkpoints_also_follow_the_wall_clock(tmp_path, every_s, expected):
    fit(ReachEnv(2), tmp_path, steps=20, checkpoint_every=1000, checkpoint_every_s=every_s, keep_checkpoints=10)
    assert [int(path.stem.split("_")[1]) for path in list_checkpoints(tmp_path / "checkpoints")] == expected


# ---------------------------------------------------------------------------------------------------------------
# 2. Overwrites
# ---------------------------------------------------------------------------------------------------------------
def test_resume_passes_over_an_unreadable_checkpoint_and_says_so(tmp_path, capsys):
    fit(ReachEnv(2), tmp_path, steps=15, checkpoint_every=5)
    newest = list_checkpoints(tmp_path / "checkpoints")[-1]
    truncated = newest.read_bytes()[:100]  # e.g. by a full disk
    newest.write_bytes(truncated)
    capsys.readouterr()
    resumed = fit(ReachEnv(2), tmp_path, steps=20, resume=True)
    assert resumed["resumed_from"].endswith("checkpoint_000000000010.pt") and resumed["env_steps"] == 20
    err = capsys.readouterr().err
    assert f"--resume: checkpoint {newest} is corrupt" in err and "kept as checkpoint_000000000015.pt.unreadable" in err
    assert newest.with_name(newest.name + ".unreadable").read_bytes() == truncated  # out of the rotation's way
    assert [path.name for path in list_checkpoints(tmp_path / "checkpoints")][-1] == "checkpoint_000000000020.pt"
    for path in list_checkpoints(tmp_path / "checkpoints"):
        load_checkpoint(path)


def test_a_fresh_run_moves_an_earlier_run_without_checkpoint_aside(tmp_path, capsys):
    (tmp_path / "config.json").write_text('{"old": 1}')
    (tmp_path / "metrics.jsonl").write_text('{"row": "train", "env_step": 5}\n')
    (tmp_path / "tensorboard").mkdir()
    (tmp_path / "tensorboard" / "events.out").write_text("old events")
    fit(ReachEnv(2), tmp_path, steps=10)
    aside = tmp_path / "earlier_1"
    assert f"moved to {aside}" in capsys.readouterr().err
    assert (aside / "config.json").read_text() == '{"old": 1}'
    assert (aside / "metrics.jsonl").read_text() == '{"row": "train", "env_step": 5}\n'
    assert (aside / "tensorboard" / "events.out").read_text() == "old events"
    assert json.loads((tmp_path / "config.json").read_text())["algorithm"] == "ddpg"
    with pytest.raises(FileExistsError, match="--resume"):  # now it holds a checkpoint: refused
        fit(ReachEnv(2), tmp_path, steps=10)


def test_a_missing_checkpoint_is_not_found_not_corrupt(tmp_path, capsys):
    with pytest.raises(FileNotFoundError, match="not found"):
        load_checkpoint(tmp_path / "nope.pt")
    assert main(["eval", "--checkpoint", str(tmp_path / "nope.pt"), "--out", str(tmp_path / "eval")]) == 2
    err = capsys.readouterr().err  # --checkpoint alone means the policy controller
    assert "not found" in err and "corrupt" not in err


# ---------------------------------------------------------------------------------------------------------------
# 3. Blown-up numbers and strict JSON
# ---------------------------------------------------------------------------------------------------------------
def test_no_checkpoint_holds_a_nan(tmp_path):
    state = {"agent": {"actor": {"weight": torch.tensor([1.0, math.nan])}, "steps": torch.tensor([3])}}
    with pytest.raises(FloatingPointError, match=r"agent\.actor\.weight"):
        save_checkpoint(tmp_path, 7, state)
    assert not any(tmp_path.iterdir())
    check_finite({"agent": {"actor": {"weight": torch.ones(2)}}, "config": {"gamma": 0.99}})


def test_json_is_written_strict_with_non_finite_numbers_as_null(tmp_path, monkeypatch):
    data = {"a": math.nan, "b": [1.5, math.inf], "c": {"d": -math.inf, "e": "x"}, "f": (2, None)}
    expected = {"a": None, "b": [1.5, None], "c": {"d": None, "e": "x"}, "f": [2, None]}
    assert strict_json(paths.json_text(data)) == expected
    synced = []
    monkeypatch.setattr(paths.os, "fsync", lambda descriptor: synced.append(descriptor))
    write_json_atomic(tmp_path / "config.json", data)
    assert strict_json((tmp_path / "config.json").read_text()) == expected
    assert len(synced) == 2  # the file, then its folder's entry
    assert sorted(path.name for path in tmp_path.iterdir()) == ["config.json"]


# ---------------------------------------------------------------------------------------------------------------
# 4. Expected failures: an error message and exit status 2
# ---------------------------------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "error",
    [
        FloatingPointError("the learner's critic_loss became nan"),
        OverflowError("cannot convert float infinity to integer"),
        MemoryError(),
        RuntimeError("Failed to allocate 4000000000 bytes on device 'cpu'"),
        RuntimeError("DefaultCPUAllocator: can't allocate memory: you tried to allocate 8 bytes"),
    ],
    ids=lambda error: type(error).__name__,
)
def test_expected_failures_exit_2_with_a_message(monkeypatch, capsys, error):
    def fail(args):
        raise error

    monkeypatch.setattr(export_command, "run", fail)
    assert main(["export", "--checkpoint", "c.pt", "--out", "p.pt"]) == 2
    assert capsys.readouterr().err.startswith("warpbiped: error: ")


def test_other_runtime_errors_are_not_hidden(monkeypatch):
    def fail(args):
        raise RuntimeError("a bug")

    monkeypatch.setattr(export_command, "run", fail)
    with pytest.raises(RuntimeError, match="a bug"):
        main(["export", "--checkpoint", "c.pt", "--out", "p.pt"])


def test_sizes_are_checked_before_allocating(monkeypatch):
    from warpbiped.env import EnvConfig

    config = EnvConfig()
    per_world = config.terrain.bytes_per_world(cohesive=True)
    assert memory.soil_bytes(config, 10) == 10 * per_world and memory.soil_bytes(EnvConfig(soil="rigid"), 10) == 0
    monkeypatch.setattr(memory, "available_bytes", lambda device: 100 * per_world)
    memory.check_env_fits(config, 100, "cpu", "--num-worlds")
    with pytest.raises(ValueError, match="--num-worlds 101: the soil of 101 worlds needs"):
        memory.check_env_fits(config, 101, "cpu", "--num-worlds")


# ---------------------------------------------------------------------------------------------------------------
# 6. Config validation: in the dataclasses, so that the CLI and the Python API agree
# ---------------------------------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("assignment", "named"),
    [
        ("env.episode_seconds=0", "episode_seconds"),
        ("env.episode_seconds=nan", "episode_seconds"),
        ("env.episode_seconds=0.01", "episode_seconds"),  # shorter than one control step of 0.02 s
        ("env.fall_height=0", "fall_height"),
        ("env.fall_height=inf", "fall_height"),
        ("env.fall_tilt_deg=0", "fall_tilt_deg"),
        ("env.fall_tilt_deg=90", "fall_tilt_deg"),
        ("env.rewards.alive=nan", "rewards.alive"),
        ("env.rewards.alive=1e300", "rewards.alive"),  # inf in the kernels' float32
        ("env.seed=-1", "seed"),
        ("env.control_dt=inf", "control_dt"),
        ("env.control_dt=0", "control_dt"),
        ("env.control_dt=0.0155", "control_dt"),
        ("env.physics_dt=nan", "physics_dt"),
        ("train.checkpoint_every_s=0", "checkpoint_every_s"),
        ("train.max_wall_s=inf", "max_wall_s"),
    ],
)
def test_bad_config_values_are_refused_naming_the_field(assignment, named):
    from warpbiped.env import EnvConfig

    with pytest.raises(ValueError, match=f"{named}="):
        apply_overrides({"env": EnvConfig(), "train": LoopConfig()}, [assignment])


def test_cli_config_errors_name_the_value_and_write_nothing(tmp_path, capsys):
    run = tmp_path / "run"
    assert main(["train", "--device", "cpu", "--out", str(run), "--set", "env.control_dt=inf"]) == 2
    assert "control_dt=inf" in capsys.readouterr().err and not run.exists()
    assert main(["eval", "--seconds", "0.001", "--out", str(tmp_path / "eval")]) == 2  # shorter than a control step
    assert capsys.readouterr().err.startswith("warpbiped: error: --seconds: env episode_seconds=0.001")


# ---------------------------------------------------------------------------------------------------------------
# 5. and 7. Output paths before any simulation; the controller a checkpoint implies
# ---------------------------------------------------------------------------------------------------------------
def test_output_paths_are_checked_before_any_simulation(tmp_path, capsys):
    a_file = tmp_path / "a_file"
    a_file.write_text("")
    cases = [
        (["train", "--num-worlds", "2", "--out", str(a_file)], "--out"),
        (["eval", "--out", str(a_file)], "--out"),
        (["eval", "--out", str(tmp_path / "e"), "--usd", str(a_file / "run.usd")], "--usd"),
        (["eval", "--controller", "reference", "--checkpoint", str(a_file)], "--controller policy"),
        (["play", "--viewer", "usd", "--out", str(a_file / "play.usd")], "--out"),
        (["bevameter", "load", "--plate", "0.09", "0.06", "--mass", "1", "--csv", str(a_file / "x.csv")], "--csv"),
        (["bevameter", "load", "--plate", "0.09", "0.06", "--mass", "1", "--plot", str(tmp_path / "x.txt")], "--plot"),
        (["bevameter", "load", "--plate", "0.09", "0.06", "--mass", "1", "--grid", "1e-6"], "--grid"),
    ]
    for args, flag in cases:
        assert main([*args, "--device", "cpu"]) == 2, args
        err = capsys.readouterr().err
        assert err.startswith("warpbiped: error: ") and flag in err, (args, err)
    assert sorted(path.name for path in tmp_path.iterdir()) == ["a_file"]
