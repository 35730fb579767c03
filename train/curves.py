"""Learning curves over training seeds: one column of each run's ``metrics.jsonl`` (of its evaluation rows, or of its
training rows) on a common grid of training wall time or of env steps (:data:`X_AXES`), and their mean ± std band
(``warpbiped curves`` draws them)."""

from __future__ import annotations

import itertools
import json
import re
from pathlib import Path

import numpy as np

X_AXES = {"wall_s": "training wall time [s]", "env_step": "env steps per world"}
"""The columns of ``metrics.jsonl`` a curve can be drawn against, with their axis labels. Wall time compares runs
that each had the same kind of card to themselves; env steps (each one transition per world and, off-policy,
``updates_per_step`` updates) compare runs that shared a card or ran on different kinds."""


def run_curve(
    metrics_file: str | Path, key: str = "eval/success_rate", x: str = "wall_s"
) -> tuple[np.ndarray, np.ndarray]:
    """(x, value) of column ``key`` of one run's ``metrics.jsonl``, in order, ``x`` one of :data:`X_AXES`: of its
    evaluation rows for an ``eval/...`` key, else of its training rows (``episode_length``, ``tracking_error_m_s``,
    ...); raises ``ValueError`` naming the file when no such row has ``key``."""
    if x not in X_AXES:
        raise ValueError(f"--x={x!r}: the x axis is one of {', '.join(X_AXES)}")
    kind = "eval" if key.startswith("eval/") else "train"
    rows = [json.loads(line) for line in Path(metrics_file).read_text().splitlines() if line.strip()]
    points = [(row[x], row[key]) for row in rows if row.get("row") == kind and row.get(key) is not None]
    if not points:
        hint = " (train with --eval-worlds)" if kind == "eval" else ""
        raise ValueError(f"{metrics_file}: no {kind} row with {key!r}{hint}")
    position, value = np.array(points, dtype=float).T
    return position, value


def run_end(metrics_file: str | Path, x: str = "wall_s") -> float:
    """The largest ``x`` (:data:`X_AXES`) of any row of one run's ``metrics.jsonl``: where a run that continues it
    (``--init-from`` its last checkpoint) begins."""
    rows = [json.loads(line) for line in Path(metrics_file).read_text().splitlines() if line.strip()]
    return max(float(row[x]) for row in rows if row.get(x) is not None)


def chained_curve(
    metrics_files: list[str | Path], key: str = "eval/success_rate", x: str = "wall_s"
) -> tuple[np.ndarray, np.ndarray]:
    """(x, value) of a run and the runs that continue it, in order (each started with ``--init-from`` the previous
    one's last checkpoint): each file's :func:`run_curve` shifted by the sum of the earlier files' :func:`run_end`,
    so that ``x`` counts the training of the whole chain. One file is :func:`run_curve` itself."""
    positions, values, offset = [], [], 0.0
    for metrics_file in metrics_files:
        position, value = run_curve(metrics_file, key, x)
        positions.append(position + offset)
        values.append(value)
        offset += run_end(metrics_file, x)
    return np.concatenate(positions), np.concatenate(values)


def parse_target(text: str) -> tuple[str, float]:
    """``">=0.97"`` or ``"<=0.1"`` as (comparison, threshold); a ValueError names anything else."""
    match = re.fullmatch(r"\s*(>=|<=)\s*([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)\s*", text)
    if match is None:
        raise ValueError(f"--target {text!r}: expected >=VALUE or <=VALUE, e.g. '>=0.97' or '<=0.1'")
    return match.group(1), float(match.group(2))


def time_to_target(position: np.ndarray, value: np.ndarray, target: tuple[str, float]) -> float | None:
    """The first ``position`` whose ``value`` meets ``target`` (:func:`parse_target`), None if none does."""
    comparison, threshold = target
    met = value >= threshold if comparison == ">=" else value <= threshold
    return float(position[np.argmax(met)]) if met.any() else None


def on_grid(position: np.ndarray, value: np.ndarray, grid: np.ndarray) -> np.ndarray:
    """The curve held at its latest evaluation at each grid point (NaN before the first; the last holds on)."""
    index = np.searchsorted(position, grid, side="right") - 1
    return np.where(index >= 0, value[np.clip(index, 0, None)], np.nan)


def stack_runs(curves: list[tuple[np.ndarray, np.ndarray]], grid: np.ndarray) -> np.ndarray:
    """Every run held on the grid (:func:`on_grid`), shape ``(run, grid)``."""
    return np.stack([on_grid(position, value, grid) for position, value in curves])


def seed_band(stacked: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Mean and standard deviation over the runs of ``stacked`` (:func:`stack_runs`) at each grid time, ``(grid,)``
    each; NaN where no run has a value."""
    counts = np.sum(~np.isnan(stacked), axis=0)
    runs = np.where(counts > 0, counts, np.nan)  # NaN where no run has started: the quotients below are NaN there
    mean = np.nansum(stacked, axis=0) / runs
    return mean, np.sqrt(np.nansum((stacked - mean) ** 2, axis=0) / runs)


def band_limits(stacked: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The lowest and highest of the runs of ``stacked`` (:func:`stack_runs`) at each grid time, ``(grid,)`` each
    (NaN where no run has a value): the band mean ± std is clipped to them, so that it never claims a value no run
    reached (a success rate below 0)."""
    started = ~np.isnan(stacked).all(axis=0)
    lowest, highest = np.full(stacked.shape[1], np.nan), np.full(stacked.shape[1], np.nan)
    lowest[started] = np.nanmin(stacked[:, started], axis=0)
    highest[started] = np.nanmax(stacked[:, started], axis=0)
    return lowest, highest


def plot_curves(
    groups: dict[str, list[list[Path]]],
    out: Path,
    key: str = "eval/success_rate",
    title: str = "",
    x: str = "wall_s",
    target: tuple[str, float] | None = None,
) -> dict[str, list[float | None]]:
    """One panel: per group (a label and its runs, each the ``metrics.jsonl`` of a run and of the runs that continue
    it, :func:`chained_curve`), each run thin and the seeds' mean ± std
    band (clipped to the runs' extremes, :func:`band_limits`), against ``x`` (:data:`X_AXES`). With a ``target``
    (:func:`parse_target`) a dashed line at its threshold and a dot where each run first meets it; returns each
    group's runs' :func:`time_to_target` (empty without a target)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(10, 4))
    colors = itertools.cycle(plt.rcParams["axes.prop_cycle"].by_key()["color"])
    reached = {}
    for (label, runs), color in zip(groups.items(), colors):
        curves = [chained_curve(chain, key, x) for chain in runs]
        if target is not None:
            reached[label] = [time_to_target(position, value, target) for position, value in curves]
            times = [t for t in reached[label] if t is not None]
            ax.plot(times, [target[1]] * len(times), "o", color=color, ms=6)
            label += " | reached at " + " / ".join("—" if t is None else f"{t:.0f}" for t in reached[label])
        grid = np.linspace(0.0, max(position[-1] for position, _ in curves), 200)
        stacked = stack_runs(curves, grid)
        mean, std = seed_band(stacked)
        lowest, highest = band_limits(stacked)
        for position, value in curves:
            ax.step(position, value, where="post", color=color, lw=0.7, alpha=0.5)
        ax.plot(grid, mean, color=color, lw=2, label=f"{label} ({len(curves)} seed{'' if len(curves) == 1 else 's'})")
        ax.fill_between(grid, np.fmax(mean - std, lowest), np.fmin(mean + std, highest), color=color, alpha=0.2, lw=0)
    if target is not None:
        ax.axhline(target[1], color="0.4", ls="--", lw=1, label=f"target {key} {target[0]} {target[1]:g}")
    ax.set_xlabel(X_AXES[x])
    ax.set_ylabel(key)
    ax.set_title(title, fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0))  # beside the panel, off the curves
    fig.tight_layout()
    fig.savefig(out, dpi=120, bbox_inches="tight")  # the legend and a long title included
    plt.close(fig)
    return reached
