"""What every algorithm's training loop shares: stepping the env (:class:`EnvRunner`) and the run around the
loop (:class:`Run`: run folder, ``config.json``, resume, metrics rows, progress, checkpoints, evaluation during
training, the summary).

Words used throughout:

* an *env step* is one call of ``env.step``: all N worlds of every rank advance one control step;
* a *transition* is one world's (s, a, r, s') from one env step, so each env step makes N × ranks of them.

The env follows the interface of :class:`warpbiped.env.BipedEnv`: ``num_worlds``, ``obs_dim``, ``action_dim``,
``device``, ``control_dt``; ``reset(seed) -> obs`` (or ``(obs, info)``) and
``step(action) -> obs, reward, terminated, truncated, info`` with actions in [-1, 1], same-step autoreset
(``info["final_obs"]`` holds the true last observation of an episode that just ended), the weighted reward terms
and episode statistics in ``info`` (other keys are ignored). The returned tensors may be overwritten in place by
the next step: the runner copies what it keeps.
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import NamedTuple

import numpy as np
import torch
from torch import Tensor, nn

from warpbiped.train import distributed
from warpbiped.train.checkpoint import (
    FOLDER,
    CheckpointError,
    check_compatible,
    check_network_sizes,
    check_trained_robot,
    list_checkpoints,
    load_checkpoint,
    load_newest_readable,
    save_best,
    save_checkpoint,
    trained_robot,
)
from warpbiped.train.config import (
    CONFIG_FILE,
    LoopConfig,
    as_dict,
    check_resume_record,
    run_record,
    write_json_atomic,
)
from warpbiped.train.metrics import (
    METRICS_FILE,
    TENSORBOARD_FOLDER,
    LearnerStats,
    MetricsLog,
    Progress,
    gait_log,
)
from warpbiped.train.networks import NormalizedPolicy, ObsNormalizer

REQUIRED_INFO = ("final_obs", "reward_terms", "episode_return", "episode_length", "episode_distance_m")

STOP_SIGNALS = ("SIGINT", "SIGTERM", "SIGHUP")
"""Signals that stop a run as Ctrl-C does: a checkpoint is written and the run returns (``interrupted``)."""

UNREADABLE = ".unreadable"
"""Suffix a resume gives the newer checkpoints that it passed over because they could not be read."""

EARLIER_RUN = (CONFIG_FILE, METRICS_FILE, TENSORBOARD_FOLDER, FOLDER)
"""What a run writes into its folder; a fresh run moves these aside where they hold no checkpoint to resume."""


def check_step(env, obs, reward, terminated, truncated, info) -> None:
    """Raise ValueError unless ``env.step`` returned the shapes and keys of the env interface (no device sync)."""
    missing = [key for key in REQUIRED_INFO if key not in info]
    if missing:
        raise ValueError(f"env.step returned an info dict without {missing}")
    worlds, obs_dim = env.num_worlds, env.obs_dim
    expected = {
        "obs": (obs, (worlds, obs_dim)),
        "reward": (reward, (worlds,)),
        "terminated": (terminated, (worlds,)),
        "truncated": (truncated, (worlds,)),
        'info["final_obs"]': (info["final_obs"], (worlds, obs_dim)),
    }
    for name, (value, shape) in expected.items():
        if tuple(value.shape) != shape:
            raise ValueError(f"env.step returned {name} of shape {tuple(value.shape)}, expected {shape}")
    if terminated.dtype != torch.bool or truncated.dtype != torch.bool:
        raise ValueError(f"env.step returned terminated {terminated.dtype}, truncated {truncated.dtype}: expected bool")


def reset_env(env, seed: int) -> Tensor:
    """A copy of ``env.reset(seed=seed)``'s observations; a Gymnasium-style ``(obs, info)`` result is accepted."""
    result = env.reset(seed=seed)
    obs = (result[0] if isinstance(result, tuple) else result).clone()
    if tuple(obs.shape) != (env.num_worlds, env.obs_dim):
        expected = (env.num_worlds, env.obs_dim)
        raise ValueError(f"env.reset returned obs of shape {tuple(obs.shape)}, expected {expected}")
    return obs


def session_seed(seed: int, rank: int, env_step: int) -> int:
    """Seed of one rank's exploration (torch RNG and env resets) in a session that starts at ``env_step``: every
    rank and every resumed session draws a different stream."""
    return int(np.random.SeedSequence([seed, rank, env_step]).generate_state(1)[0] & 0x7FFF_FFFF)


class StopSignals:
    """Installed (by the main thread; elsewhere a no-op), each of :data:`STOP_SIGNALS` that is not ignored
    (``nohup`` ignores SIGHUP, a shell's background job SIGINT) raises KeyboardInterrupt, as Ctrl-C does, and
    ``received`` names the first one that came. Inside ``with held():`` a signal waits until the block ends (a
    metrics row or checkpoint is written whole); after :meth:`hold` signals are only recorded."""

    def __init__(self):
        self.received: str | None = None
        self._holding, self._pending = 0, False
        self._previous: dict[int, object] = {}

    def install(self) -> None:
        if threading.current_thread() is not threading.main_thread():
            return
        for name in STOP_SIGNALS:
            number = getattr(signal, name, None)
            if number is not None and signal.getsignal(number) is not signal.SIG_IGN:
                self._previous[number] = signal.signal(number, self._receive)

    def restore(self) -> None:
        for number, handler in self._previous.items():
            signal.signal(number, handler)
        self._previous.clear()

    def _receive(self, number: int, frame) -> None:
        self.received = self.received or signal.Signals(number).name
        if self._holding:
            self._pending = True
        else:
            raise KeyboardInterrupt

    @contextlib.contextmanager
    def held(self):
        self._holding += 1
        try:
            yield
        finally:
            self._holding -= 1
        if self._pending and not self._holding:
            self._pending = False
            raise KeyboardInterrupt

    def hold(self) -> None:
        """From now on a signal is only recorded."""
        self._holding += 1


class Step(NamedTuple):
    """What one env step gives the collector (copies where the env reuses its tensors)."""

    obs: Tensor
    """s, the observation the action was taken on (world, obs_dim)."""
    action: Tensor
    """a (world, action_dim), in [-1, 1]."""
    reward: Tensor
    """r (world,)."""
    terminated: Tensor
    """(world,) bool: the episode ended in a fall (no bootstrap)."""
    truncated: Tensor
    """(world,) bool: the episode hit its time limit (bootstrap from ``final_obs``)."""
    final_obs: Tensor
    """s': the next observation, the true last one where the episode ended (world, obs_dim)."""
    done: Tensor
    """terminated | truncated (world,)."""


class EnvRunner:
    """Holds the env's current observation ``obs``; ``step`` steps the env, checks its output, records the
    episode metrics, and returns the transition."""

    def __init__(self, env, log: MetricsLog, seed: int):
        self.env, self.log = env, log
        self.obs = reset_env(env, seed)

    def step(self, action: Tensor) -> Step:
        next_obs, reward, terminated, truncated, info = self.env.step(action)
        check_step(self.env, next_obs, reward, terminated, truncated, info)
        done = terminated | truncated
        self.log.record_step(action, terminated, done, info)
        step = Step(
            self.obs, action, reward.clone(), terminated.clone(), truncated.clone(), info["final_obs"].clone(), done
        )
        self.obs = next_obs.clone()  # BipedEnv overwrites the tensors it returned in place at the next step
        return step


def better(score: tuple[float, ...], best: tuple[float, ...] | None) -> bool:
    """Whether an evaluation's score (``Evaluator.score``: success rate, then distance, or tracking and distance)
    beats the best so far (success first)."""
    return best is None or score > tuple(best)


class Run:
    """The parts of a training run that do not depend on the algorithm.

    Made before the algorithm's networks: checks the arguments, finds the checkpoint to resume from and checks
    it (and ``config.json``) against this run, writes ``config.json`` and opens the metrics log, all before
    anything of the old run is touched (a bad resume raises and leaves the folder as it was). The algorithm
    then loads ``saved`` (the checkpoint's dict, None for a fresh run) into its networks, calls
    :meth:`attach` with what a checkpoint holds and the deterministic policy, and runs its loop inside
    ``with run:``, calling :meth:`count_step` after every env step and :meth:`end_step` after its updates.

    Only rank 0 writes (``config.json``, metrics, TensorBoard, checkpoints); every rank keeps the counters.
    ``transitions`` counts over all ranks, so a checkpoint resumes on any number of ranks.

    Checkpoints (``out_dir/checkpoints``, see :mod:`warpbiped.train.checkpoint`) every ``checkpoint_every`` env
    steps, at the first metrics row after ``checkpoint_every_s`` seconds without one, at the end, and when the run
    is interrupted (KeyboardInterrupt, or one of :data:`STOP_SIGNALS` inside ``with run:``, see
    :class:`StopSignals`: the run then ends normally with ``interrupted`` and ``signal``); they hold ``algo``, the
    algorithm's state (networks, optimisers, normaliser), the env's curricula (rank 0's levels), the
    counters, the config (a dict) and the env config, and never a NaN (the write refuses one, on every path, the
    interrupt of several ranks included). Per-rank state (replay buffer, rollout, exploration noise, RNG) is not
    saved: a resumed run resets the env (episodes restart, at the saved levels), re-seeds its exploration and
    refills its buffer.

    ``init_from`` (a checkpoint of another run, of the same algorithm, robot, observation and actions) starts a
    fresh run from its networks, optimiser state and observation normaliser: fine-tuning, with this run's
    hyperparameters and env, counters from 0 and curricula from their start; ``config.json`` names it.

    Resuming takes the newest checkpoint that reads; a newer one that does not is renamed with the suffix
    :data:`UNREADABLE` (no longer read nor rotated) and named on stderr. A fresh
    run into a folder that holds files of an earlier run (:data:`EARLIER_RUN`) but no checkpoint moves them into
    ``out_dir/earlier_<n>`` first, saying so; with a checkpoint it refuses.

    With an ``evaluator`` (rank 0; see :class:`warpbiped.train.evaluator.Evaluator`) the deterministic policy is
    evaluated at the first log row after every ``eval_every_s`` seconds of training and at the end; each result
    is an evaluation row, and the best so far (``Evaluator.score``: success rate, then distance or tracking) is
    kept as ``checkpoints/best.pt``. Evaluation time is not training time: ``wall_s`` pauses during it; nor is each
    session's first env step, which compiles the kernels: ``wall_s`` starts after it (:meth:`count_step`).
    """

    def __init__(
        self,
        out_dir: str | os.PathLike,
        algorithm: str,
        config,
        loop: LoopConfig,
        env,
        *,
        resume: bool = False,
        init_from: str | os.PathLike | None = None,
        env_config=None,
        evaluator=None,
        eval_every_s: float = 60.0,
        progress: bool = True,
    ):
        if not isinstance(loop, LoopConfig):
            raise TypeError(f"loop must be a LoopConfig, got {type(loop).__name__}")
        if not eval_every_s > 0:
            raise ValueError(f"eval_every_s={eval_every_s!r} is invalid: must be > 0")
        self.loop, self.env, self.evaluator, self.eval_every_s = loop, env, evaluator, eval_every_s
        self.num_worlds = env.num_worlds
        self.rank, self.world_size = distributed.rank(), distributed.world_size()
        self.out_dir = Path(out_dir)
        self.checkpoint_dir = self.out_dir / FOLDER
        self.identity = dict(
            algo=algorithm,
            config=as_dict(config),
            obs_dim=env.obs_dim,
            action_dim=env.action_dim,
            num_worlds=self.num_worlds,
        )
        self.record = run_record(algorithm, config, env_config, loop, self.num_worlds, self.world_size)
        self._sections = dict(algo=config, env=env_config)
        if evaluator is not None and hasattr(evaluator.env, "config"):
            self.record["eval_env"] = as_dict(evaluator.env.config)  # what the evaluation rows measure
        self.robot = None if env_config is None else env_config.robot
        """The env's robot (a resumed checkpoint must have been trained on it); None without an env config."""
        self.init_from = None if init_from is None else Path(init_from)
        self.saved, resumed_from, self.initial = distributed.on_main(lambda: self._prepare(resume))
        self.resumed_from = None if resumed_from is None else Path(resumed_from)
        saved = self.saved or {}
        self.env_config = as_dict(env_config) if env_config is not None else saved.get("env_config")
        self.env_step, self.transitions = saved.get("env_step", 0), saved.get("transitions", 0)
        self.episodes, self.best = saved.get("episodes", 0), saved.get("best_eval")
        self.walked = saved.get("walked", False)
        self.seed = session_seed(loop.seed, self.rank, self.env_step)
        wall_s, gait = saved.get("wall_s", 0.0), gait_log(env)
        self.log = MetricsLog(self.out_dir, self.num_worlds, self.env_step, self.transitions, wall_s, gait)
        self.progress = Progress(progress, loop.total_transitions, self.transitions)
        self.latest: dict = {}
        self.newest, self.interrupted = self.resumed_from, False
        self.signals = StopSignals()
        self._checkpointed_step, self._checkpoint_clock = self.env_step if self.saved else None, time.monotonic()
        self.session_start_wall, self.session_transitions = self.log.wall_s(), self.transitions
        self._session_first_step = self.env_step
        self.last_eval_wall = self.log.wall_s()
        self._stop_for_time = False
        self._state: Callable[[], dict] | None = None
        self._policy = self._learner = None

    def _prepare(self, resume: bool) -> tuple[dict | None, str | None, dict | None]:
        """Rank 0: validate the resume (checkpoint, then config.json) or set an earlier run aside, read the
        ``init_from`` checkpoint, then write config.json; the resumed checkpoint, its path and the initial one."""
        config_path = self.out_dir / CONFIG_FILE
        saved = resumed_from = initial = None
        if resume and self.init_from is not None:
            raise ValueError(f"init_from={str(self.init_from)!r} starts a run and resume continues one: give one")
        if resume:
            if not list_checkpoints(self.checkpoint_dir):
                raise FileNotFoundError(f"--resume: {self.checkpoint_dir} holds no checkpoint to resume from")
            resumed_from, saved, passed_over = load_newest_readable(self.checkpoint_dir)
            if self.robot is not None:
                check_trained_robot(resumed_from, trained_robot(saved), self.robot)
            check_compatible(resumed_from, saved, self.identity)
            if config_path.exists():
                added = check_resume_record(config_path, self.record, self._sections)  # raises if unreadable
                if added:
                    shown = ", ".join(added)
                    print(f"--resume: {config_path} predates {shown}: resumed at their defaults", file=sys.stderr)
                started_from = json.loads(config_path.read_text()).get("init_from")
                if started_from is not None:
                    self.record["init_from"] = started_from
            for path, reason in passed_over:  # kept for a look, out of the rotation's way
                kept = path.rename(path.with_name(path.name + UNREADABLE))
                print(f"--resume: {reason}: resuming from {resumed_from} (kept as {kept.name})", file=sys.stderr)
        elif list_checkpoints(self.checkpoint_dir):
            raise FileExistsError(
                f"{self.checkpoint_dir} already holds checkpoints: continue that run with --resume or use another --out"
            )
        else:
            self._set_aside_earlier_run()
        if self.init_from is not None:
            initial = load_checkpoint(self.init_from)
            if self.robot is not None:
                check_trained_robot(self.init_from, trained_robot(initial), self.robot)
            check_compatible(self.init_from, initial, {k: self.identity[k] for k in ("algo", "obs_dim", "action_dim")})
            check_network_sizes(self.init_from, initial.get("config", {}), self.identity["config"])
            self.record["init_from"] = str(self.init_from)
        if saved is not None and self.record["env"] is None:
            self.record["env"] = saved.get("env_config")
        self.out_dir.mkdir(parents=True, exist_ok=True)
        write_json_atomic(config_path, self.record)
        return saved, None if resumed_from is None else str(resumed_from), initial

    def _set_aside_earlier_run(self) -> None:
        """Move the :data:`EARLIER_RUN` files in ``out_dir`` into the first free ``out_dir/earlier_<n>``."""
        present = [self.out_dir / name for name in EARLIER_RUN if (self.out_dir / name).exists()]
        if not present:
            return
        number = 1
        while (aside := self.out_dir / f"earlier_{number}").exists():
            number += 1
        aside.mkdir()
        for path in present:
            path.rename(aside / path.name)
        names = ", ".join(path.name for path in present)
        print(f"{self.out_dir} held {names} of an earlier run without a checkpoint: moved to {aside}", file=sys.stderr)

    def attach(self, agent, normalizer: ObsNormalizer, actor: Callable[[], nn.Module], learner: LearnerStats) -> None:
        """Bind the algorithm's learner: a resumed run's checkpoint is loaded into ``agent`` (which has
        ``state_dict``/``load_state_dict``), ``normalizer`` and the env's curriculum (a BipedEnv's
        ``curriculum_state``, restored before the first reset), and checkpoints save all three; ``actor()`` after the
        normaliser is the current deterministic policy (for evaluation); ``learner`` holds the learner's
        statistics for the metrics rows. Then seeds torch with this rank's and session's seed, so that each
        explores differently."""
        carried = getattr(self.env, "curriculum_state", None)
        if self.saved is not None:
            agent.load_state_dict(self.saved["agent"])
            normalizer.load_state_dict(self.saved["obs_normalizer"])
            if carried is not None and "env_curriculum" in self.saved:
                self.env.load_curriculum_state(self.saved["env_curriculum"])
        elif self.initial is not None:
            try:
                agent.load_state_dict(self.initial["agent"])
                normalizer.load_state_dict(self.initial["obs_normalizer"])
            except (KeyError, RuntimeError, ValueError) as error:
                raise CheckpointError(
                    f"init_from checkpoint {self.init_from} holds networks that do not load into this run's: {error}"
                ) from error

        def state() -> dict:
            env_part = {} if carried is None else {"env_curriculum": carried()}
            return {"agent": agent.state_dict(), "obs_normalizer": normalizer.state_dict(), **env_part}

        self._state = state
        self._policy = lambda: NormalizedPolicy(actor(), normalizer)
        self._learner = learner
        torch.manual_seed(self.seed)

    # ---------------------------------------------------------------------------------------------- the loop
    def running(self) -> bool:
        """Whether the loop goes on: transitions left, and the wall-time limit (if any) not reached."""
        return self.transitions < self.loop.total_transitions and not self._stop_for_time

    @property
    def transitions_per_env_step(self) -> int:
        return self.num_worlds * self.world_size

    def count_step(self) -> None:
        """Count one env step (call it right after ``env.step``). The session's first one is not training time:
        it compiles and loads the env's kernels (and captures its CUDA graph), so ``wall_s`` starts after it."""
        if self.env_step == self._session_first_step:
            self.log.start_clock()
        self.env_step += 1
        self.transitions += self.transitions_per_env_step
        self.progress.update(self.transitions_per_env_step)

    def end_step(self) -> None:
        """After the env step's updates: write the log row, evaluate and checkpoint when due."""
        checkpoint_due = self.env_step % self.loop.checkpoint_every == 0 or not self.running()
        if self.env_step % self.loop.log_every == 0 or checkpoint_due:
            self._log_row()
            every_s = self.loop.checkpoint_every_s
            checkpoint_due |= every_s is not None and time.monotonic() - self._checkpoint_clock >= every_s
            if self.loop.max_wall_s is not None:
                over = torch.tensor(float(self.log.wall_s() >= self.loop.max_wall_s), device=self.env.device)
                self._stop_for_time = bool(distributed.all_reduce_sum(over).item() > 0)
                checkpoint_due = checkpoint_due or self._stop_for_time
            if self.evaluator is not None and (
                self.log.wall_s() - self.last_eval_wall >= self.eval_every_s or not self.running()
            ):
                self._evaluate()
        if checkpoint_due:
            self._checkpoint()

    def _log_row(self) -> None:
        with self.signals.held():
            row = self.log.write(self.env_step, self.transitions, self._learner)
            if row is None:
                return
            self.episodes += row["episodes"]
            self.latest.update({name: value for name, value in row.items() if value is not None})
        self.progress.show(row)

    def _evaluate(self) -> None:
        started = self.log.wall_s()
        result = self.evaluator.run(self._policy())
        self.log.paused_s += self.log.wall_s() - started
        self.last_eval_wall = self.log.wall_s()
        row = {
            "env_step": self.env_step,
            "transitions": self.transitions,
            "wall_s": self.last_eval_wall,
            **{f"eval/{name}": value for name, value in result.items()},
        }
        if not self.walked and result["success_rate"] >= self.evaluator.walking_success_rate:
            self.walked = True
            row["time_to_walk_s"], row["transitions_to_walk"] = self.last_eval_wall, self.transitions
        self.progress.show_eval(row)
        with self.signals.held():
            self.log.write_eval(row)
            score = self.evaluator.score(result)
            if better(score, self.best):
                self.best = score
                save_best(self.checkpoint_dir, self._checkpoint_state())

    def algorithm_state(self) -> dict:
        """The algorithm's part of a checkpoint (networks, optimisers, normaliser), on every rank."""
        return self._state()

    def _checkpoint_state(self) -> dict:
        return {
            **self.identity,
            "env_config": self.env_config,
            "env_step": self.env_step,
            "transitions": self.transitions,
            "episodes": self.episodes,
            "wall_s": self.log.wall_s(),
            "best_eval": self.best,
            "walked": self.walked,
            **self._state(),
        }

    def _checkpoint(self) -> None:
        """Rank 0 writes the checkpoint of this env step (``newest``); every rank restarts its checkpoint clock."""
        with self.signals.held():
            if distributed.is_main():
                state, keep = self._checkpoint_state(), self.loop.keep_checkpoints
                self.newest = save_checkpoint(self.checkpoint_dir, self.env_step, state, keep=keep)
            self._checkpointed_step, self._checkpoint_clock = self.env_step, time.monotonic()

    def __enter__(self) -> Run:
        if self._state is None:
            raise RuntimeError("Run.attach must be called before the loop starts")
        self.signals.install()
        return self

    def __exit__(self, kind, error, traceback) -> bool:
        interrupted = kind is not None and issubclass(kind, KeyboardInterrupt)
        try:
            self.signals.hold()  # a second signal now would cut the last row or checkpoint short
            if interrupted:
                self.interrupted = True
                if self.world_size == 1:  # the row's reduction would wait for ranks that may be gone
                    self._log_row()
                if self._checkpointed_step != self.env_step:
                    self._checkpoint()
        finally:
            self.signals.restore()
            self.progress.close()
            self.log.close()
        return interrupted

    def summary(self, updates: int) -> dict:
        """A JSON-ready summary of the run: out_dir, checkpoint (newest), resumed_from, interrupted, signal (the
        name of the one that interrupted it; None: none, or a KeyboardInterrupt raised by code), env_steps,
        transitions, updates, episodes, the latest episode_return, episode_distance_m and fall_rate,
        transitions_per_s (this session), wall_s (the run's training time) and best_eval."""
        wall_s = self.log.wall_s()
        session_s = wall_s - self.session_start_wall
        return {
            "out_dir": str(self.out_dir),
            "checkpoint": None if self.newest is None else str(self.newest),
            "resumed_from": None if self.resumed_from is None else str(self.resumed_from),
            "interrupted": self.interrupted,
            "signal": self.signals.received,
            "env_steps": self.env_step,
            "transitions": self.transitions,
            "updates": updates,
            "episodes": self.episodes,
            **{name: self.latest.get(name) for name in ("episode_return", "episode_distance_m", "fall_rate")},
            "transitions_per_s": (self.transitions - self.session_transitions) / session_s if session_s > 0 else None,
            "wall_s": wall_s,
            "best_eval": None if self.best is None or self.evaluator is None else self.evaluator.describe(self.best),
        }
