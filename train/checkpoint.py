"""Checkpoint files of a training run: atomic writes, rotation, and validated loading.

A run's checkpoints live in one folder as ``checkpoint_<env step, 12 digits>.pt``, each a ``torch.save``d dict
(what it holds is up to the trainer, see :class:`warpbiped.train.loop.Run`; every one names its ``"algo"``).
Writing one is atomic: the dict goes to a hidden temporary file in the same folder, is fsynced, then renamed
over the final name with ``os.replace``, so a crash mid-write leaves the older checkpoints intact and at worst a
stale ``.checkpoint_*.pt.tmp`` file, which is never read. After each write only the newest ``keep`` are kept.
``best.pt`` (:func:`save_best`) is written the same way and never rotated.

No checkpoint holds a NaN or infinity: a state with one is refused (FloatingPointError naming the entry) before
anything is written.

Loading never deletes, renames or rewrites anything: a missing checkpoint raises FileNotFoundError, one that
cannot be read (e.g. a truncated file) or that does not fit the run (:func:`check_compatible`) raises
:class:`CheckpointError` naming the file. :func:`load_newest_readable` passes over unreadable ones to the newest
that reads.
"""

from __future__ import annotations

import os
import re
import time
from pathlib import Path

import torch

from warpbiped.paths import fsync_folder

FORMAT = 2
"""Version of the checkpoint layout, stored under the key ``"format"`` of every checkpoint."""

READABLE_FORMATS = (1, 2)
"""Formats :func:`load_checkpoint` reads. Format 1 (DDPG/TD3 before the algorithm tag and the run counters) still
gives its policy (:func:`warpbiped.train.algorithms.load_policy`) but cannot be resumed."""

FOLDER = "checkpoints"
"""The folder of a run's checkpoints, inside its run folder."""

BEST = "best.pt"
"""File name of the best checkpoint (by evaluation during training) beside the newest ones."""

SLOW_WRITE_VARIABLE = "WARPBIPED_CHECKPOINT_WRITE_DELAY_S"
"""If set, every checkpoint write sleeps this many seconds between writing its temporary file and renaming it
(so that a test can kill the process in the middle of a write)."""

_NAME = re.compile(r"checkpoint_(\d{12})\.pt")


class CheckpointError(ValueError):
    """A checkpoint file is corrupt, unreadable, or incompatible with the run that wants to resume from it."""


def checkpoint_path(folder: str | os.PathLike, env_step: int) -> Path:
    """The file of the checkpoint taken after ``env_step`` env steps."""
    return Path(folder) / f"checkpoint_{env_step:012d}.pt"


def list_checkpoints(folder: str | os.PathLike) -> list[Path]:
    """The checkpoint files in ``folder``, oldest (fewest env steps) first; [] if the folder does not exist."""
    folder = Path(folder)
    if not folder.is_dir():
        return []
    found = [(int(match[1]), path) for path in folder.iterdir() if (match := _NAME.fullmatch(path.name))]
    return [path for _, path in sorted(found)]


def save_checkpoint(folder: str | os.PathLike, env_step: int, state: dict, keep: int = 3) -> Path:
    """Write ``state`` atomically as the checkpoint of ``env_step``, then delete all but the newest ``keep``."""
    if keep < 1:
        raise ValueError(f"keep={keep!r}: at least the newest checkpoint must be kept")
    path = checkpoint_path(folder, env_step)
    write_atomic(path, state)
    for old in list_checkpoints(folder)[:-keep]:
        old.unlink()
    return path


def save_best(folder: str | os.PathLike, state: dict) -> Path:
    """Write ``state`` atomically as ``folder/best.pt``."""
    path = Path(folder) / BEST
    write_atomic(path, state)
    return path


def check_finite(state: dict) -> None:
    """Raise FloatingPointError naming the entries of ``state`` (nested dicts and lists, dotted keys) whose
    floating-point tensors hold a NaN or infinity; one host sync for all of them."""
    tensors = dict(_floating_tensors(state))
    if not tensors:
        return
    finite = torch.stack([torch.isfinite(tensor).all().cpu() for tensor in tensors.values()]).tolist()
    bad = [name for name, ok in zip(tensors, finite) if not ok]
    if bad:
        raise FloatingPointError(f"not writing a checkpoint: NaN or inf in {', '.join(bad)}")


def _floating_tensors(value, prefix: str = ""):
    if isinstance(value, torch.Tensor):
        if value.is_floating_point():
            yield prefix.rstrip("."), value
    elif isinstance(value, dict):
        for key, item in value.items():
            yield from _floating_tensors(item, f"{prefix}{key}.")
    elif isinstance(value, (list, tuple)):
        for index, item in enumerate(value):
            yield from _floating_tensors(item, f"{prefix}{index}.")


def write_atomic(path: Path, state: dict) -> None:
    """``torch.save`` ``state`` (with the format) to a temporary file, fsync it, rename it to ``path``, once
    :func:`check_finite` passes."""
    check_finite(state)
    path.parent.mkdir(parents=True, exist_ok=True)
    temporary = path.parent / f".{path.name}.tmp"
    try:
        with open(temporary, "wb") as file:
            torch.save({"format": FORMAT, **state}, file)
            file.flush()
            os.fsync(file.fileno())
        if os.environ.get(SLOW_WRITE_VARIABLE):
            time.sleep(float(os.environ[SLOW_WRITE_VARIABLE]))
        os.replace(temporary, path)
    finally:
        temporary.unlink(missing_ok=True)
    fsync_folder(path.parent)


def load_checkpoint(path: str | os.PathLike) -> dict:
    """Read a checkpoint onto the CPU (``weights_only``: tensors and plain Python data only).

    Raises FileNotFoundError if ``path`` is not a file, :class:`CheckpointError` naming it if it cannot be read
    or is not a checkpoint of this format.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"checkpoint {path} not found" + (" (it is a folder)" if path.is_dir() else ""))
    try:
        state = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as error:  # a truncated or garbled file fails in zipfile, pickle or torch
        reason = f"{type(error).__name__}: {error}"
        raise CheckpointError(f"checkpoint {path} is corrupt or unreadable ({reason})") from error
    if not isinstance(state, dict) or state.get("format") not in READABLE_FORMATS:
        found = state.get("format") if isinstance(state, dict) else type(state).__name__
        raise CheckpointError(
            f"checkpoint {path} is not a checkpoint of format {READABLE_FORMATS} (found format {found!r})"
        )
    return state


def load_newest_readable(folder: str | os.PathLike) -> tuple[Path, dict, list[tuple[Path, str]]]:
    """The newest checkpoint of ``folder`` that reads (:func:`load_checkpoint`), its dict, and each newer one with
    why it could not be read (e.g. a file truncated by a full disk).

    Raises FileNotFoundError if ``folder`` holds no checkpoint, :class:`CheckpointError` listing every file if
    none reads.
    """
    found = list_checkpoints(folder)
    if not found:
        raise FileNotFoundError(f"{folder} holds no checkpoint")
    passed_over = []
    for path in reversed(found):
        try:
            return path, load_checkpoint(path), passed_over
        except CheckpointError as error:
            passed_over.append((path, str(error)))
    raise CheckpointError(f"no checkpoint in {folder} reads: " + "; ".join(reason for _, reason in passed_over))


def trained_robot(state: dict) -> str | None:
    """The robot a checkpoint ``state`` was trained on: its env config's ``robot`` (``biped7`` in a checkpoint from
    before the robot variants); None without an env config."""
    from warpbiped.robot import RobotConfig

    env_config = state.get("env_config")
    return env_config.get("robot", RobotConfig.name) if isinstance(env_config, dict) else None


def check_trained_robot(path: str | os.PathLike, trained: str | None, robot: str) -> None:
    """Raise :class:`CheckpointError` naming both robots unless the checkpoint at ``path``, trained on the robot
    ``trained`` (:func:`trained_robot`; None: the checkpoint names none, and passes), is used on ``robot``."""
    if trained is not None and trained != robot:
        raise CheckpointError(
            f"checkpoint {path} was trained on robot {trained!r}, not on this env's robot {robot!r} "
            f"(env.robot={robot}): its policy cannot drive another robot"
        )


def check_network_sizes(path: str | os.PathLike, saved: dict, config: dict) -> None:
    """Raise :class:`CheckpointError` naming ``path`` and each ``*hidden_sizes`` hyperparameter of ``config`` (this
    run's, as a dict) that the checkpoint's hyperparameters ``saved`` hold otherwise: its networks would not load."""
    differing = [
        f"algo.{name} is {list(saved.get(name, []))} in the checkpoint but {list(sizes)} in this run"
        for name, sizes in config.items()
        if name.endswith("hidden_sizes") and list(saved.get(name, [])) != list(sizes)
    ]
    if differing:
        raise CheckpointError(
            f"checkpoint {path} holds networks of other sizes than this run's: {'; '.join(differing)} (use the "
            "checkpoint's preset, or --set them)"
        )


def check_compatible(path: str | os.PathLike, state: dict, expected: dict) -> None:
    """Raise :class:`CheckpointError` naming ``path`` unless ``state`` matches every entry of ``expected``.

    ``expected`` maps checkpoint keys to the values the resuming run needs, e.g. ``obs_dim`` and ``config``
    (a dict: its keys must be the same and so must every value, listed one by one when they differ).
    """
    problems = []
    for key, wanted in expected.items():
        found = state.get(key)
        if isinstance(wanted, dict) and isinstance(found, dict):
            missing, unknown = sorted(wanted.keys() - found.keys()), sorted(found.keys() - wanted.keys())
            if missing:
                problems.append(f"{key} lacks the keys {missing}")
            if unknown:
                problems.append(f"{key} has unknown keys {unknown}")
            problems += [
                f"{key}.{name} is {found[name]!r} in the checkpoint but {wanted[name]!r} in this run"
                for name in sorted(wanted.keys() & found.keys())
                if found[name] != wanted[name]
            ]
        elif found != wanted:
            problems.append(f"{key} is {found!r} in the checkpoint but {wanted!r} in this run")
    if problems:
        raise CheckpointError(f"checkpoint {path} is incompatible with this run: " + "; ".join(problems))
