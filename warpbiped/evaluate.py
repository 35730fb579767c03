"""Evaluation of a walking controller: randomised episodes, one per world, their distribution, and plots.

:func:`evaluate` runs N episodes (one per world) of at most S seconds of one env and records every control
step: the centre-of-mass distance, both feet's soil normal force and sole depth, the joint power, the pushes,
and side-view snapshots of world 0. The episodes differ by the env's randomisation (reset noise, initial gait
phase, pushes, soils: :class:`~warpbiped.env.EnvConfig`) and repeat under the same seed. It returns the
metrics (:func:`metrics`: distributions of distance and fall position, success rate) with one row per episode
(:func:`episode_rows`), and draws into its folder:

* ``foot_forces.png``: normal force on the left and on the right foot over time (world 0),
* ``sinkage.png``: depth of each sole below the undeformed ground over time (world 0),
* ``distances.png``: the episodes' distances, falls (at their x) apart from episodes that reached the limit,
* ``snapshots.png``: the walker seen from the side over the deformed soil profile (world 0).

:func:`write_report` writes ``metrics.json`` (the settings and each soil's metrics) and ``episodes.csv``.
"""

from __future__ import annotations

import csv
import dataclasses
import json
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np
import torch

from warpbiped.env import BipedEnv, EnvConfig
from warpbiped.robot import RobotConfig

SNAPSHOTS = 8
"""Side-view snapshots in ``snapshots.png``, evenly spread over world 0's first episode."""

SUCCESS_DISTANCE = 25.0
"""Default distance [m] an episode must walk to count as a success."""

STANCE_WEIGHT_SHARE = 0.2
"""A foot is in stance while its soil normal force exceeds this share of the robot's weight."""

SOIL_COLUMNS = ("k_phi", "k_c", "n", "cohesion", "friction_deg", "janosi", "elastic")
"""Soil parameters written per episode to ``episodes.csv`` (empty on rigid ground)."""


@dataclasses.dataclass
class Recording:
    """Per control step, per world (arrays ``(step, world, ...)``), until each world's first episode ends."""

    time_s: np.ndarray
    distance_m: np.ndarray
    foot_force_n: np.ndarray
    sole_depth_m: np.ndarray
    foot_xy_m: np.ndarray
    """Horizontal position of each sole centre, ``(step, world, foot, 2)`` [m]."""
    power_w: np.ndarray
    alive: np.ndarray
    """True while the world's first episode runs, ``(step, world)``."""
    fell: np.ndarray
    """Whether each world's episode ended in a fall, ``(world,)``."""
    snapshots: list[dict]
    pushes: np.ndarray
    """Each world's pushes, ``(world, push, 4)``: start time [s] and force (x, y, z) [N]."""
    gait_offset_s: np.ndarray
    """Each world's initial gait clock [s], ``(world,)``."""


def reference_env_config(config: EnvConfig) -> EnvConfig:
    """The env of the ``reference`` controller: the gait's joint PD with zero residual torques."""
    return dataclasses.replace(config, action="residual", reference="gait")


def record(
    env: BipedEnv,
    policy: Callable[[torch.Tensor], torch.Tensor],
    seconds: float,
    on_frame: Callable[[np.ndarray], None] | None = None,
) -> Recording:
    """Run every world's first episode (at most ``seconds``) under ``policy``; see :class:`Recording`.

    ``on_frame(active)``, if given, is called after the reset and after every control step with the
    worlds still in their first episode, ``(world,)`` bool (e.g. :meth:`UsdRecorder.record_frame
    <warpbiped.usd_export.UsdRecorder.record_frame>`).
    """
    n = env.num_worlds
    steps = int(round(seconds / env.control_dt))
    ix = env.indices
    half_foot = env.robot.foot_size[2] / 2.0
    obs, info = env.reset()
    pushes = env.push_schedule()
    gait_offset = env.episodes.gait_offset.numpy().copy()
    alive = np.ones(n, dtype=bool)
    fell = np.zeros(n, dtype=bool)
    if on_frame is not None:
        on_frame(alive.copy())
    rows = {
        key: [] for key in ("time_s", "distance_m", "foot_force_n", "sole_depth_m", "foot_xy_m", "power_w", "alive")
    }
    snapshots = []
    for step in range(steps):
        obs, _, terminated, truncated, info = env.step(policy(obs))
        ended = (terminated | truncated).cpu().numpy()
        fell |= alive & terminated.cpu().numpy()
        body_q = env.state_0.body_q.numpy()
        torque = env.control.joint_f.numpy()[ix.joint_dofs]
        joint_qd = env.state_0.joint_qd.numpy()[ix.joint_dofs]
        # an ended world's distance is in info; a running one's from the env's centre-of-mass bookkeeping
        com = env.episodes.com_prev.numpy()[:, 0] - env.episodes.com_start.numpy()[:, 0]
        distance = np.where(ended, info["episode_distance_m"].cpu().numpy(), com)
        rows["time_s"].append((step + 1) * env.control_dt)
        rows["distance_m"].append(distance)
        rows["foot_force_n"].append(info["foot_force_n"].cpu().numpy().copy())
        feet = body_q[ix.foot_bodies]  # (world, foot, 7)
        ground = env.ground.level(np.arange(n)[:, None], feet[..., 0], feet[..., 1])  # under each sole centre
        rows["sole_depth_m"].append(np.maximum(ground - (feet[..., 2] - half_foot), 0.0))
        rows["foot_xy_m"].append(feet[..., :2].copy())
        rows["power_w"].append(np.abs(torque * joint_qd).sum(axis=1))
        rows["alive"].append(alive.copy())
        if alive[0] and not ended[0]:  # (an ended world already shows its next episode's start)
            snapshots.append(_snapshot(env, (step + 1) * env.control_dt))
        if on_frame is not None:
            on_frame(alive & ~ended)
        alive &= ~ended
        if not alive.any():
            break
    chosen = np.linspace(0, len(snapshots) - 1, min(SNAPSHOTS, len(snapshots))).round().astype(int)
    return Recording(
        **{k: np.array(v) for k, v in rows.items()},
        fell=fell,
        snapshots=[snapshots[i] for i in chosen],
        pushes=pushes,
        gait_offset_s=gait_offset,
    )


def _snapshot(env: BipedEnv, time_s: float) -> dict:
    """World 0 from the side: each body's box outline in (x, z) and the ground profile under the left foot
    (the soil window's levels, or the rigid ground's shape)."""
    bodies = slice(0, env.model.body_count // env.num_worlds)
    body_q = env.state_0.body_q.numpy()[bodies]
    shapes = [s for s in env.indices.shapes[0]]
    scale = env.model.shape_scale.numpy()
    shape_body = env.model.shape_body.numpy()
    outlines = []
    for s in shapes:
        p, q = body_q[shape_body[s], :3], body_q[shape_body[s], 3:]
        hx, _, hz = scale[s]
        corners = np.array([[-hx, 0, -hz], [hx, 0, -hz], [hx, 0, hz], [-hx, 0, hz], [-hx, 0, -hz]])
        outlines.append((_rotate(q, corners) + p)[:, [0, 2]])
    foot = body_q[env.indices.foot_bodies[0, 0]]
    if env.terrain is not None:
        xs, ys = env.terrain.node_xy(0)
        row = int(np.argmin(np.abs(ys - foot[1])))
        profile = (xs, env.terrain.nodes(0)["level"][:, row].copy())
    else:
        xs = foot[0] + np.linspace(-1.0, 1.0, 201)
        profile = (xs, env.ground.level(0, xs, foot[1]))
    return {
        "time_s": time_s,
        "outlines": outlines,
        "profile": profile,
        "ground_z": float(env.ground.level(0, foot[0], foot[1])),
        "soil_window": env.terrain is not None,
    }


def _rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Rotate rows of ``v`` by the unit quaternion ``q = (x, y, z, w)``."""
    u, w = q[:3], q[3]
    return v + 2.0 * w * np.cross(u, v) + 2.0 * np.cross(u, np.cross(u, v))


def episode_distances(rec: Recording) -> tuple[np.ndarray, np.ndarray]:
    """Each episode's forward distance [m] at its end (fall or time limit) and its duration [s], ``(world,)``."""
    steps_alive = rec.alive.sum(axis=0)
    distance = np.array([rec.distance_m[max(k - 1, 0), w] for w, k in enumerate(steps_alive)])
    return distance, steps_alive * rec.time_s[0]


def stance_slips(rec: Recording, weight: float) -> np.ndarray:
    """Horizontal distance [m] each sole centre moved during each of its completed stances (its normal force
    above ``STANCE_WEIGHT_SHARE`` of ``weight`` [N]) in the worlds' first episodes, all stances of all worlds."""
    loaded = (rec.foot_force_n > STANCE_WEIGHT_SHARE * weight) & rec.alive[..., None]  # (step, world, foot)
    edges = np.diff(loaded.astype(np.int8), axis=0, prepend=0, append=0)  # +1 at a stance's first step, -1 after
    slips = []
    for world, foot in np.ndindex(loaded.shape[1:]):
        starts = np.flatnonzero(edges[:, world, foot] == 1)
        ends = np.flatnonzero(edges[:, world, foot] == -1)  # one past each stance's last step
        complete = ends < loaded.shape[0]  # a stance still on at the end of the recording is not counted
        path = rec.foot_xy_m[:, world, foot]
        slips += [np.linalg.norm(path[e - 1] - path[s]) for s, e in zip(starts[complete], ends[complete])]
    return np.array(slips)


def slip_summary(slips_mm: np.ndarray) -> dict:
    """Count, mean, median and 90th percentile of the stance slips [mm] (None without a stance)."""
    if slips_mm.size == 0:
        return {"stances": 0, "mean": None, "median": None, "p90": None}
    return {
        "stances": int(slips_mm.size),
        "mean": float(slips_mm.mean()),
        "median": float(np.median(slips_mm)),
        "p90": float(np.percentile(slips_mm, 90)),
    }


def pushes_applied(rec: Recording, duration: np.ndarray) -> list[np.ndarray]:
    """Per world, the pushes (rows of start time and force) that began before its episode ended."""
    return [world_pushes[world_pushes[:, 0] < duration[w]] for w, world_pushes in enumerate(rec.pushes)]


def metrics(rec: Recording, robot: RobotConfig, success_distance: float = SUCCESS_DISTANCE) -> dict:
    """The evaluation's numbers, from a :class:`Recording` (the masks drop steps after a world's end).

    Success: an episode walked at least ``success_distance`` [m]. ``fall_x_m``: the forward distance at
    which each fall happened.
    """
    alive = rec.alive
    distance, duration = episode_distances(rec)
    work = (rec.power_w * alive).sum(axis=0) * rec.time_s[0]
    moved = np.maximum(distance, 0.0).sum()
    force = np.where(alive[..., None], rec.foot_force_n, 0.0)
    depth = rec.sole_depth_m[alive]
    return {
        "episodes": int(alive.shape[1]),
        "distance_m": {
            "mean": float(distance.mean()),
            "std": float(distance.std()),
            "p10": float(np.percentile(distance, 10)),
            "median": float(np.median(distance)),
            "min": float(distance.min()),
            "max": float(distance.max()),
        },
        "success_distance_m": success_distance,
        "success_rate": float((distance >= success_distance).mean()),
        "fall_rate": float(rec.fell.mean()),
        "fall_x_m": [float(x) for x in distance[rec.fell]],
        "stance_slip_mm": slip_summary(1e3 * stance_slips(rec, robot.weight)),
        "mean_forward_speed_m_s": float((distance / duration).mean()),
        # all episodes' absolute joint work (sum |tau qd| dt) over weight x forward distance; None if none went forward
        "cost_of_transport": float(work.sum() / (robot.weight * moved)) if moved > 0 else None,
        "sinkage_m": {"mean": float(depth.mean()), "peak": float(depth.max())},
        "peak_foot_force_n": {"left": float(force[..., 0].max()), "right": float(force[..., 1].max())},
        "duration_s": {"mean": float(duration.mean()), "min": float(duration.min())},
        "pushes": sum(len(p) for p in pushes_applied(rec, duration)),
    }


def episode_rows(rec: Recording, env: BipedEnv) -> list[dict]:
    """One row per episode (world) of ``episodes.csv``."""
    distance, duration = episode_distances(rec)
    rows = []
    for w, world_pushes in enumerate(pushes_applied(rec, duration)):
        soil = env.soils[w] if env.soils is not None else None
        rows.append(
            {
                "soil": env.config.soil,
                "world": w,
                "seed": env.config.seed,
                "distance_m": float(distance[w]),
                "duration_s": float(duration[w]),
                "fell": bool(rec.fell[w]),
                "fall_x_m": float(distance[w]) if rec.fell[w] else "",
                "gait_offset_s": float(rec.gait_offset_s[w]),
                "pushes": len(world_pushes),
                "push_times_s": ";".join(f"{p[0]:.3f}" for p in world_pushes),
                "push_forces_n": ";".join(f"{p[1]:.1f} {p[2]:.1f} {p[3]:.1f}" for p in world_pushes),
                **{name: getattr(soil, name) if soil is not None else "" for name in SOIL_COLUMNS},
            }
        )
    return rows


def plot_distances(rec: Recording, path: Path, title: str):
    """Histogram of the episodes' distances, those that ended in a fall (at that x) stacked apart from those
    that reached the time limit."""
    import matplotlib.pyplot as plt

    distance, _ = episode_distances(rec)
    bins = np.linspace(min(0.0, distance.min()), max(distance.max(), 1e-3), 41)
    fig, ax = plt.subplots(figsize=(8, 3.5))
    ax.hist(
        [distance[~rec.fell], distance[rec.fell]],
        bins=bins,
        stacked=True,
        color=["tab:green", "tab:red"],
        label=[f"time limit ({(~rec.fell).sum()})", f"fell, at its x ({rec.fell.sum()})"],
    )
    ax.set_xlabel("distance walked [m]")
    ax.set_ylabel("episodes")
    ax.set_title(f"{title}: {len(distance)} episodes")
    ax.grid(True, alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def plot(rec: Recording, out: Path, title: str):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    steps = rec.alive[:, 0]
    t = rec.time_s[steps]
    for name, values, label in (
        ("foot_forces.png", rec.foot_force_n[steps, 0], "normal force [N]"),
        ("sinkage.png", 100.0 * rec.sole_depth_m[steps, 0], "sole depth below the undeformed ground [cm]"),
    ):
        fig, ax = plt.subplots(figsize=(8, 3.5))
        for foot, colour in ((0, "tab:blue"), (1, "tab:red")):
            ax.plot(t, values[:, foot], color=colour, label=("left", "right")[foot] + " foot")
        ax.set_xlabel("time [s]")
        ax.set_ylabel(label)
        ax.set_title(title)
        ax.grid(True, alpha=0.3)
        ax.legend()
        fig.tight_layout()
        fig.savefig(out / name, dpi=120)
        plt.close(fig)
    plot_distances(rec, out / "distances.png", title)

    shots = rec.snapshots
    if not shots:
        return
    fig, axes = plt.subplots(1, len(shots), figsize=(2.2 * len(shots), 3.4))
    for ax, shot in zip(np.atleast_1d(axes), shots):
        centre = np.mean([o[:, 0].mean() for o in shot["outlines"]])
        bottom = shot["ground_z"] - 0.25
        xs, level = shot["profile"]
        ax.fill_between(xs, level, bottom, color="peru", alpha=0.6, lw=0)
        for outline in shot["outlines"]:
            ax.plot(outline[:, 0], outline[:, 1], color="k", lw=1.2)
        ax.set_xlim(centre - 0.35, centre + 0.35)
        ax.set_ylim(bottom, bottom + 1.1)
        ax.set_aspect("equal")
        ax.set_title(f"t = {shot['time_s']:.1f} s", fontsize=9)
        ax.set_xlabel("x [m]", fontsize=8)
    np.atleast_1d(axes)[0].set_ylabel("z [m]")
    ground = "the deformed soil" if shots[0]["soil_window"] else "the rigid ground"
    fig.suptitle(f"{title}: side view over {ground} (world 0)")
    fig.tight_layout()
    fig.savefig(out / "snapshots.png", dpi=120)
    plt.close(fig)


def format_table(results: dict[str, dict]) -> str:
    """One row per soil: the distance distribution, success and fall rates, speed, cost of transport, sinkage."""
    header = (
        "soil",
        "episodes",
        "distance mean ± std [m]",
        "p10 / min [m]",
        "success",
        "fall rate",
        "speed [m/s]",
        "CoT",
        "sinkage mean / peak [cm]",
        "peak force L / R [N]",
    )
    rows = [header]
    for soil, r in results.items():
        d = r["distance_m"]
        rows.append(
            (
                soil,
                f"{r['episodes']}",
                f"{d['mean']:.2f} ± {d['std']:.2f}",
                f"{d['p10']:.2f} / {d['min']:.2f}",
                f"{r['success_rate']:.2f}",
                f"{r['fall_rate']:.2f}",
                f"{r['mean_forward_speed_m_s']:.3f}",
                "-" if r["cost_of_transport"] is None else f"{r['cost_of_transport']:.2f}",
                f"{100 * r['sinkage_m']['mean']:.1f} / {100 * r['sinkage_m']['peak']:.1f}",
                f"{r['peak_foot_force_n']['left']:.0f} / {r['peak_foot_force_n']['right']:.0f}",
            )
        )
    widths = [max(len(row[i]) for row in rows) for i in range(len(header))]
    return "\n".join("  ".join(cell.ljust(width) for cell, width in zip(row, widths)).rstrip() for row in rows)


def evaluate(
    env: BipedEnv,
    policy,
    seconds: float,
    out_dir: str | Path,
    title: str,
    on_frame=None,
    success_distance: float = SUCCESS_DISTANCE,
) -> tuple[dict, list[dict]]:
    """Record, draw the plots into ``out_dir``; return the metrics and the :func:`episode_rows`.

    ``on_frame`` is passed to :func:`record`.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    rec = record(env, policy, seconds, on_frame)
    result = metrics(rec, env.robot, success_distance)
    plot(rec, out, title)
    return result, episode_rows(rec, env)


def write_report(out_dir: str | Path, settings: dict, results: dict[str, dict], rows: Sequence[dict]):
    """``metrics.json`` (``settings`` and ``{"soils": results}``) and ``episodes.csv`` (``rows``) in ``out_dir``."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    (out / "metrics.json").write_text(json.dumps({**settings, "soils": results}, indent=2))
    with open(out / "episodes.csv", "w", newline="") as file:
        writer = csv.DictWriter(file, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)


def zero_policy(env: BipedEnv):
    """Zero actions (with ``action="residual"``, ``reference="gait"``: the reference walking controller)."""
    zeros = torch.zeros(env.num_worlds, env.action_dim, device=env.device)
    return lambda obs: zeros
