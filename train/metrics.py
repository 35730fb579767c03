"""Metrics of a training run: device-side sums between log rows, one host sync per row, rows reduced over
ranks and written by rank 0 to ``metrics.jsonl`` and TensorBoard, and the progress output."""

from __future__ import annotations

import dataclasses
import json
import math
import os
import sys
import time
from pathlib import Path

import torch
from torch import Tensor
from torch.utils.tensorboard import SummaryWriter
from tqdm import tqdm

from warpbiped.paths import finite_or_null, json_text
from warpbiped.train import distributed

METRICS_FILE = "metrics.jsonl"
"""The run folder's metrics rows, one JSON object a line."""
TENSORBOARD_FOLDER = "tensorboard"
"""The run folder's TensorBoard event files."""


class LearnerStats:
    """Sums and counts of the learner's scalars (losses, Q, KL, ...) on the device between log rows.

    ``record`` adds in place into one preallocated tensor, so that it can run inside a captured CUDA graph
    (the first call with a given set of names, which allocates that set's mask, must happen before capture).
    """

    def __init__(self, names: tuple[str, ...], device: torch.device):
        self.names = tuple(names)
        self.totals = torch.zeros(2, len(self.names), dtype=torch.float64, device=device)  # (sum | count, name)
        self._masks: dict[tuple[str, ...], Tensor] = {}

    def record(self, values: dict[str, Tensor]) -> None:
        key = tuple(sorted(values))
        if key not in self._masks:
            self._masks[key] = torch.tensor(
                [name in values for name in self.names], dtype=torch.float64, device=self.totals.device
            )
        zero = self.totals[0, 0].new_zeros(())
        stacked = torch.stack([values[name].double() if name in values else zero for name in self.names])
        self.totals[0].add_(stacked)
        self.totals[1].add_(self._masks[key])

    def take(self) -> Tensor:
        """The (2, names) sums and counts since the last call, and reset them."""
        totals = self.totals.clone()
        self.totals.zero_()
        return totals


@dataclasses.dataclass(frozen=True)
class GaitLog:
    """What the training rows' gait sums need of the env (a :class:`~warpbiped.env.BipedEnv`)."""

    control_dt: float
    """Control step [s]."""
    stance_force_n: float | None
    """A foot is in stance while its soil normal force exceeds this [N]
    (:data:`~warpbiped.kernels.terms.STANCE_WEIGHT_SHARE` of the weight); None on rigid ground, which reports no
    soil forces: no flight or airborne share."""
    omega_0_rad_s: Tensor
    """No-load speed of each joint's motor, ``(joint,)`` [rad/s]
    (:func:`~warpbiped.frontends.evaluate.motor_no_load_speeds`)."""
    tracking: bool = False
    """Log the tracking error |v_x - v_cmd| (the env observes its command: ``EnvConfig.command.observed``)."""
    curriculum_levels: tuple[str, ...] = ()
    """The ``info`` columns of the env's curriculum levels, ``(world,)`` each, whose means the rows log
    (``BipedEnv.curriculum_levels``)."""


def gait_log(env) -> GaitLog | None:
    """The :class:`GaitLog` of a :class:`~warpbiped.env.BipedEnv`; None for another env (the tests' toy env).

    It does not import :mod:`warpbiped.env` (Newton takes seconds): where a BipedEnv exists, its module is loaded.
    """
    env_module = sys.modules.get("warpbiped.env")
    if env_module is None or not isinstance(env, env_module.BipedEnv):
        return None
    from warpbiped.frontends.evaluate import motor_no_load_speeds
    from warpbiped.kernels.terms import STANCE_WEIGHT_SHARE
    from warpbiped.soil import RIGID

    return GaitLog(
        control_dt=env.control_dt,
        stance_force_n=None if env.config.soil == RIGID else STANCE_WEIGHT_SHARE * env.robot.weight,
        omega_0_rad_s=torch.tensor(motor_no_load_speeds(env.config.actuator, env.robot), device=env.device),
        tracking=env.config.command.observed,
        curriculum_levels=tuple(env.curriculum_levels),
    )


GAIT_MAXIMA = ("joint_speed_peak_rad_s", "joint_speed_peak_share")
"""The gait quantities of a training row that are maxima over its env steps and worlds, not means."""


class MetricsLog:
    """Sums the collected quantities on the device between log points; ``write`` reduces them over ranks, syncs
    once, and rank 0 writes one row to TensorBoard (``out_dir/tensorboard``, step = transitions) and to
    ``out_dir/metrics.jsonl``.

    Training rows (``"row": "train"``): env_step, transitions, wall_s; over the env steps since the last row:
    episodes (that ended), episode_return, episode_length (env steps), episode_distance_m, fall_rate (share of
    the ended episodes that were terminated rather than truncated), reward/<term> (mean per transition), the
    learner's means (see :class:`LearnerStats`), env_steps_per_s and transitions_per_s. ``episode_distance_m`` is
    the mean over the ended episodes with a finite distance (a blown-up world's is NaN).

    With a :class:`GaitLog` (a BipedEnv), also: nonfinite_resets (worlds whose state turned non-finite),
    episode_speed_m_s (mean forward speed distance / duration of the ended episodes with a finite distance),
    and over the (world, env step) samples of finite state: flight_share (share with both feet's mean soil normal
    force at most ``stance_force_n``) and airborne_share (mean share of the physics steps with neither foot loaded,
    ``info["airborne_share"]``), neither on rigid ground, power_mean_w (mean sum_k |tau_k qd_k| [W]),
    envelope_share (mean share of torques on the actuator envelope), push_level and assist_level (the mean
    curriculum levels of :class:`~warpbiped.env.PushConfig` and :class:`~warpbiped.env.AssistConfig`; 1 without
    them), joint_speed_peak_rad_s and
    joint_speed_peak_share (the largest |qd_k| [rad/s], and |qd_k| / omega_0,k, of any joint), and where the env
    observes a command tracking_error_m_s (mean |v_x - v_cmd| over the control step [m/s]). Means over
    nothing are null (not logged to TensorBoard). Evaluation rows (``"row": "eval"``) come from
    :meth:`write_eval`.
    """

    def __init__(
        self,
        out_dir: Path,
        num_worlds: int,
        env_step: int,
        transitions: int,
        wall_s: float,
        gait: GaitLog | None = None,
    ):
        self.num_worlds, self.world_size, self.gait = num_worlds, distributed.world_size(), gait
        self.main = distributed.is_main()
        self.path = out_dir / METRICS_FILE
        self.writer = self.file = None
        if self.main:
            out_dir.mkdir(parents=True, exist_ok=True)
            self._drop_rows_after(env_step)
            # A resumed run: TensorBoard hides the previous session's events after the checkpoint's row.
            purge = transitions + 1 if transitions else None
            self.writer = SummaryWriter(out_dir / TENSORBOARD_FOLDER, purge_step=purge)
            self.file = open(self.path, "a")
        self.transitions, self.wall_before = transitions, wall_s
        self.started = time.perf_counter()
        self.paused_s = 0.0
        self._start_window(env_step)

    def _drop_rows_after(self, env_step: int) -> None:
        """A resumed (or restarted) run rewrites the rows after its checkpoint: drop them and any half-written
        last line."""
        if not self.path.exists():
            return
        kept = []
        for line in self.path.read_text().splitlines():
            try:
                if json.loads(line)["env_step"] <= env_step:
                    kept.append(line + "\n")
            except (json.JSONDecodeError, KeyError, TypeError):
                continue
        temporary = self.path.with_name(f".{self.path.name}.tmp")
        temporary.write_text("".join(kept))
        os.replace(temporary, self.path)

    def rows(self) -> list[dict]:
        """The rows in ``metrics.jsonl`` (rank 0; [] elsewhere)."""
        if not (self.main and self.path.exists()):
            return []
        return [json.loads(line) for line in self.path.read_text().splitlines()]

    def wall_s(self) -> float:
        """Training wall time of the run [s]: earlier sessions' plus this one's, without evaluation pauses."""
        return self.wall_before + time.perf_counter() - self.started - self.paused_s

    def start_clock(self) -> None:
        """Count this session's training time from now: what came before it (the session's first env step, which
        compiles and loads the kernels) is not training."""
        self.started = time.perf_counter()
        self.paused_s = 0.0
        self.window_start, self.window_paused = self.started, 0.0

    def _start_window(self, env_step: int) -> None:
        self.sums: dict[str, Tensor] = {}
        self.maxima: dict[str, Tensor] = {}
        self.window_start, self.window_env_step = time.perf_counter(), env_step
        self.window_paused = self.paused_s

    def _add(self, name: str, value: Tensor) -> None:
        self.sums[name] = self.sums[name] + value if name in self.sums else value.double()

    def _max(self, name: str, value: Tensor) -> None:
        self.maxima[name] = torch.maximum(self.maxima[name], value) if name in self.maxima else value.double()

    def record_step(self, action: Tensor, terminated: Tensor, done: Tensor, info: dict) -> None:
        self._add("nonfinite_actions", (~torch.isfinite(action)).any(dim=1).sum())
        self._add("episodes", done.sum())
        self._add("falls", terminated.sum())
        for name in ("episode_return", "episode_length"):
            self._add(name, torch.where(done, info[name], 0).sum())
        distance = info["episode_distance_m"]
        measured = done & torch.isfinite(distance)  # (world,)
        self._add("measured_episodes", measured.sum())
        self._add("episode_distance_m", torch.where(measured, distance, 0).sum())
        for term, value in info["reward_terms"].items():
            self._add(f"reward/{term}", value.sum())
        if self.gait is not None:
            self._record_gait(measured, info)

    def _record_gait(self, measured: Tensor, info: dict) -> None:
        """The gait sums and maxima of one env step (see the class docstring)."""
        g = self.gait
        finite = ~info["nonfinite"]  # (world,)
        self._add("nonfinite_resets", info["nonfinite"].sum())
        duration = info["episode_length"].clamp(min=1) * g.control_dt  # (world,) [s]
        self._add("episode_speed_m_s", torch.where(measured, info["episode_distance_m"] / duration, 0).sum())
        self._add("power_mean_w", torch.where(finite, info["joint_power_w"].sum(dim=1), 0).sum())
        self._add("envelope_share", torch.where(finite, info["envelope_share"], 0).sum())
        for name in g.curriculum_levels:
            self._add(name, info[name].sum())
        if g.stance_force_n is not None:
            flight = (info["foot_force_n"] <= g.stance_force_n).all(dim=1)
            self._add("flight_share", (finite & flight).sum())
            self._add("airborne_share", torch.where(finite, info["airborne_share"], 0).sum())
        if g.tracking:
            self._add("tracking_error_m_s", torch.where(finite, info["command_error_m_s"].abs(), 0).sum())
        speed = torch.where(finite[:, None], info["joint_speed_peak_rad_s"], 0)  # (world, joint) [rad/s]
        self._max("joint_speed_peak_rad_s", speed.max())
        self._max("joint_speed_peak_share", (speed / g.omega_0_rad_s).max())

    def write(self, env_step: int, transitions: int, learner: LearnerStats) -> dict | None:
        """Write the row of the env steps since the last one (None if there were none); every rank returns it.

        Raises FloatingPointError if the actor produced a non-finite action or a learner mean is non-finite.
        """
        steps = env_step - self.window_env_step
        if steps == 0:
            return None
        names, maxima_names = sorted(self.sums), sorted(self.maxima)
        learner_totals = learner.take()
        local = torch.cat([torch.stack([self.sums[name] for name in names]), learner_totals.reshape(-1)])
        maxima = torch.stack([self.maxima[name] for name in maxima_names]) if maxima_names else local[:0]
        if maxima_names:
            distributed.all_reduce_max(maxima)
        totals = torch.cat([distributed.all_reduce_sum(local), maxima]).tolist()  # the one host sync
        sums = dict(zip(names, totals[: len(names)]))
        maxima = dict(zip(maxima_names, totals[len(local) :]))
        learner_sums = dict(zip(learner.names, totals[len(names) : len(names) + len(learner.names)]))
        learner_counts = dict(zip(learner.names, totals[len(names) + len(learner.names) : len(local)]))
        elapsed = time.perf_counter() - self.window_start - (self.paused_s - self.window_paused)
        if sums["nonfinite_actions"] > 0:
            raise FloatingPointError(
                f"the actor produced non-finite (NaN or inf) actions in {sums['nonfinite_actions']:.0f} worlds "
                f"within env steps {self.window_env_step}..{env_step}: check the env's observations and rewards "
                f"for NaN/inf, or lower the learning rates"
            )
        learner_means = {name: learner_sums[name] / count if count else None for name, count in learner_counts.items()}
        for name, value in learner_means.items():
            if value is not None and not math.isfinite(value):
                raise FloatingPointError(
                    f"the learner's {name} became {value} within env steps "
                    f"{self.window_env_step}..{env_step}: check the env's rewards for NaN/inf"
                )

        def mean(name, count):
            return sums[name] / count if count else None

        episodes = sums["episodes"]
        new_transitions = transitions - self.transitions
        row = {
            "row": "train",
            "env_step": env_step,
            "transitions": transitions,
            "wall_s": self.wall_s(),
            "episodes": int(episodes),
            **{name: mean(name, episodes) for name in ("episode_return", "episode_length")},
            "episode_distance_m": mean("episode_distance_m", sums["measured_episodes"]),
            "fall_rate": mean("falls", episodes),
            **{name: sums[name] / new_transitions for name in names if name.startswith("reward/")},
            **learner_means,
            "env_steps_per_s": steps / elapsed,
            "transitions_per_s": new_transitions / elapsed,
        }
        if self.gait is not None:
            finite_samples = new_transitions - sums["nonfinite_resets"]
            row |= {
                "nonfinite_resets": int(sums["nonfinite_resets"]),
                "episode_speed_m_s": mean("episode_speed_m_s", sums["measured_episodes"]),
                **{
                    name: mean(name, finite_samples) if name in sums else None
                    for name in ("flight_share", "airborne_share")
                },
                "tracking_error_m_s": mean("tracking_error_m_s", finite_samples) if self.gait.tracking else None,
                **{name: mean(name, finite_samples) for name in ("power_mean_w", "envelope_share")},
                **{name: sums[name] / new_transitions for name in self.gait.curriculum_levels},
                **{name: maxima[name] if finite_samples else None for name in GAIT_MAXIMA},
            }
        self._emit(row)
        self.transitions = transitions
        self._start_window(env_step)
        return row

    def write_eval(self, row: dict) -> None:
        """Write an evaluation row (rank 0)."""
        self._emit({"row": "eval", **row})

    def _emit(self, row: dict) -> None:
        """Write ``row`` (rank 0) as strict JSON (a non-finite value as null, not logged to TensorBoard)."""
        if not self.main:
            return
        row = finite_or_null(row)
        for name, value in row.items():
            scalar = isinstance(value, (int, float)) and not isinstance(value, bool)
            if scalar and name not in ("env_step", "transitions"):
                self.writer.add_scalar(name, value, global_step=row["transitions"])
        self.file.write(json_text(row) + "\n")
        self.file.flush()

    def close(self) -> None:
        if self.main:
            self.writer.close()
            self.file.close()


PROGRESS_FIELDS = {
    "steps/s": "env_steps_per_s",
    "return": "episode_return",
    "dist_m": "episode_distance_m",
    "falls": "fall_rate",
}
"""Label -> row key of what the progress output shows of a training row."""

EVAL_PROGRESS_FIELDS = {
    "success": "eval/success_rate",
    "falls": "eval/fall_rate",
    "dist_m": "eval/distance_m",
    "tracking_m_s": "eval/tracking_rms_m_s",
    "backwards_push_falls": "eval/backwards_push_fall_share",
}
"""Label -> row key of what the progress output shows of an evaluation row (those the evaluation has)."""


def shown_fields(row: dict, fields: dict[str, str]) -> dict[str, float]:
    """Label -> value of each of ``fields`` (label -> row key) the row holds (not None)."""
    return {label: row[name] for label, name in fields.items() if row.get(name) is not None}


def progress_line(head: str, row: dict, fields: dict[str, str]) -> str:
    """``head`` and then ``label value`` for each of :func:`shown_fields`, to 4 digits."""
    return " ".join([head, *(f"{label} {value:.4g}" for label, value in shown_fields(row, fields).items())])


class Progress:
    """Progress output of rank 0: a tqdm bar when stderr is a terminal, else one plain line per log row (for
    log files); a line per evaluation either way; nothing when disabled."""

    def __init__(self, enabled: bool, total: int, initial: int):
        self.enabled = enabled and distributed.is_main()
        self.bar = None
        if self.enabled and sys.stderr.isatty():
            self.bar = tqdm(total=total, initial=initial, unit="transition", unit_scale=True, dynamic_ncols=True)

    def update(self, transitions: int) -> None:
        if self.bar is not None:
            self.bar.update(transitions)

    def show(self, row: dict) -> None:
        """A training row: the bar's postfix, or a line ``env_step N transitions T transitions/s R ...``."""
        if not self.enabled:
            return
        if self.bar is not None:
            shown = shown_fields(row, PROGRESS_FIELDS)
            self.bar.set_postfix({label: f"{value:.3g}" for label, value in shown.items()}, refresh=False)
            return
        head = f"env_step {row['env_step']} transitions {row['transitions']}"
        head += f" transitions/s {row['transitions_per_s']:.4g}"
        print(progress_line(head, row, PROGRESS_FIELDS), file=sys.stderr, flush=True)

    def show_eval(self, row: dict) -> None:
        """An evaluation row: a line ``eval env_step N wall_s W success S ...`` (above the bar, if there is one)."""
        if not self.enabled:
            return
        line = progress_line(f"eval env_step {row['env_step']} wall_s {row['wall_s']:.1f}", row, EVAL_PROGRESS_FIELDS)
        if self.bar is not None:
            self.bar.write(line, file=sys.stderr)
        else:
            print(line, file=sys.stderr, flush=True)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
