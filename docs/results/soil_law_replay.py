"""A walk replayed kinematically through both soil laws, ours and Chrono's (docs/soil.md, "Soil law: ...").

With ``--checkpoint``, records the policy's walk on one world of its soil under our law (the feet's and shanks'
poses and twists at each physics step) into ``--recording``; then moves the feet and shanks along the recording
through a fresh soil of each law, in a fixed window that holds the whole walk, and compares the soil's forces on
them: per footfall (a foot's contacts less than ``--gap`` apart) the vertical, braking (F_x < 0), propulsive
(F_x > 0) and suction (F_z < 0) impulses, per shank stance the same, at each reversal of a loaded foot's slip the
delay until F_x opposes the new slip, and the ruts. Prints one JSON object. The numbers of docs/soil.md:
``python docs/results/soil_law_replay.py --recording docs/results/soil_law_walk.npz`` (3 s of
``runs/ppo_residual_soft_seed0/checkpoint.pt`` on soft soil, recorded on the robot model before its DC-motor
actuators, on which it walks; it falls within a second on the present one).
"""

import argparse
import dataclasses
import json
import math

import numpy as np
import warp as wp

from warpbiped.env import BipedEnv
from warpbiped.soil import soil_preset
from warpbiped.soil.terrain import SOIL_LAWS, ContactShapes, Terrain
from warpbiped.train.algorithms import load_env_config, load_policy
from warpbiped.train.config import apply_overrides

LOADED_FOOT_N = 50.0
"""A slip reversal counts when the foot carries at least this much shear force [N] as its slip turns."""


def record_walk(env: BipedEnv, policy, seconds: float) -> tuple[np.ndarray, np.ndarray]:
    """Body poses ``(step, body, 7)`` and twists ``(step, body, 6)`` at every physics step of the world's first
    episode (at most ``seconds``), as the soil saw them."""
    poses, twists = [], []
    soil_step = env.terrain.step

    def recording_step(body_q, body_qd, body_com, body_f, dt):
        poses.append(body_q.numpy().copy())
        twists.append(body_qd.numpy().copy())
        soil_step(body_q, body_qd, body_com, body_f, dt)

    env.terrain.step = recording_step
    obs, _ = env.reset()
    for _ in range(int(round(seconds / env.control_dt))):
        obs, _, terminated, truncated, _ = env.step(policy(obs))
        if bool(terminated[0] | truncated[0]):
            break
    env.terrain.step = soil_step
    return np.array(poses), np.array(twists)


def replay(env: BipedEnv, poses: np.ndarray, twists: np.ndarray, law: str) -> tuple[np.ndarray, np.ndarray]:
    """Soil forces ``(step, body, 3)`` [N] on the recorded motion (``poses`` and ``twists`` of every body, the
    unrecorded ones at rest) through fresh soil of ``law``, and the final levels ``(nx, ny)`` [m]; the window
    spans the walk along x with 0.5 m to spare, its nodes where the env's are."""
    x = poses[:, :, 0]
    terrain = env.config.terrain
    behind = math.ceil((terrain.origin[0] - (x.min() - 0.5)) / terrain.spacing)  # nodes, on the env's lattice
    origin = (terrain.origin[0] - behind * terrain.spacing, terrain.origin[1])
    length = float(x.max()) + 0.5 - origin[0]
    config = dataclasses.replace(terrain, length=length, origin=origin, earth_pressure=False, soil_law=law)
    shapes = ContactShapes.from_model(env.model, env.indices.soil_shapes)
    soil = Terrain(1, shapes, soil_preset(env.config.soil), config, "cpu")
    com = wp.array(env.model.body_com.numpy(), dtype=wp.vec3, device="cpu")
    body_f = wp.zeros(poses.shape[1], dtype=wp.spatial_vector, device="cpu")  # (body,)
    forces = []
    for q, qd in zip(poses, twists):
        body_f.zero_()
        q_wp = wp.array(q, dtype=wp.transform, device="cpu")
        soil.step(q_wp, wp.array(qd, dtype=wp.spatial_vector, device="cpu"), com, body_f, env.config.physics_dt)
        forces.append(body_f.numpy()[:, :3].copy())
    return np.array(forces), soil.nodes(0)["level"].copy()


def contacts(loaded: np.ndarray, gap: int) -> list[tuple[int, int]]:
    """(first, end) steps of the runs of ``loaded`` steps, runs less than ``gap`` steps apart joined."""
    edges = np.flatnonzero(np.diff(np.r_[0, loaded.astype(int), 0]))
    runs: list[list[int]] = []
    for first, end in zip(edges[::2], edges[1::2]):
        if runs and first - runs[-1][1] < gap:
            runs[-1][1] = end
        else:
            runs.append([first, end])
    return [(int(a), int(b)) for a, b in runs]


def impulses(force: np.ndarray, dt: float) -> dict:
    """Vertical, braking (F_x < 0, as a positive number), propulsive and suction (F_z < 0) impulses [N s]."""
    return {
        "vertical": float(force[:, 2].sum() * dt),
        "braking": float(-np.minimum(force[:, 0], 0.0).sum() * dt),
        "propulsive": float(np.maximum(force[:, 0], 0.0).sum() * dt),
        "suction": float(np.minimum(force[:, 2], 0.0).sum() * dt),
    }


def reversal_delays(forces: dict, twists: np.ndarray, foot: int, dt: float) -> list[dict]:
    """At each step where the loaded foot's x velocity turns (and keeps its new sign for 20 ms): the delay [ms]
    until each law's F_x opposes the new slip."""
    vx = twists[:, foot, 0]
    delays = []
    for k in range(len(vx) - 200):
        new = np.sign(vx[k + 1])
        if new == np.sign(vx[k]) or np.any(np.sign(vx[k + 1 : k + 21]) != new):
            continue
        if min(abs(f[k, foot, 0]) for f in forces.values()) < LOADED_FOOT_N:
            continue
        delay = {}
        for law, f in forces.items():
            against = np.flatnonzero(np.sign(f[k + 1 : k + 200, foot, 0]) == -new)
            delay[law] = None if against.size == 0 else float((against[0] + 1) * dt * 1e3)
        delays.append({"step": k, **delay})
    return delays


def soil_bodies(env: BipedEnv) -> np.ndarray:
    """The bodies of the soil's shapes (the feet and the shanks), ``(body,)``."""
    return np.unique(env.model.shape_body.numpy()[np.asarray(env.indices.soil_shapes).ravel()])


def walk_env(checkpoint: str, overrides: list[str]) -> BipedEnv:
    """One world of the checkpoint's env, changed by ``env.FIELD=VALUE`` overrides."""
    return BipedEnv(1, "cpu", apply_overrides({"env": load_env_config(checkpoint)}, overrides)["env"])


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--recording", required=True, help="the walk's recording (.npz), written with --checkpoint")
    parser.add_argument("--checkpoint", help="record this policy's walk first")
    parser.add_argument("--seconds", type=float, default=3.0, help="walk recorded [s] (default 3)")
    parser.add_argument("--set", action="append", default=[], help="env.FIELD=VALUE of the recorded walk")
    parser.add_argument("--skip", type=float, default=0.3, help="start-up left out of the footfalls [s] (default 0.3)")
    parser.add_argument("--gap", type=float, default=0.1, help="contacts closer than this are one [s] (default 0.1)")
    args = parser.parse_args()
    if args.checkpoint:
        env = walk_env(args.checkpoint, args.set)
        poses, twists = record_walk(env, load_policy(args.checkpoint, env.device), args.seconds)
        bodies = soil_bodies(env)
        np.savez_compressed(
            args.recording, checkpoint=args.checkpoint, overrides=np.array(args.set, dtype=str), bodies=bodies,
            poses=poses[:, bodies], twists=twists[:, bodies],
        )  # fmt: skip
    saved = np.load(args.recording)
    env = walk_env(str(saved["checkpoint"]), [str(o) for o in saved["overrides"]])
    bodies, steps = saved["bodies"], len(saved["poses"])
    poses = np.tile(np.array([0, 0, 0, 0, 0, 0, 1], dtype=np.float32), (steps, env.model.body_count, 1))
    twists = np.zeros((steps, env.model.body_count, 6), dtype=np.float32)  # (step, body, 6)
    poses[:, bodies], twists[:, bodies] = saved["poses"], saved["twists"]  # (step, body, 7) and (step, body, 6)
    dt = env.config.physics_dt
    results = {law: replay(env, poses, twists, law) for law in SOIL_LAWS}
    forces = {law: f for law, (f, _) in results.items()}
    levels = [level for _, level in results.values()]
    feet = set(np.asarray(env.indices.foot_bodies).ravel().tolist())
    summary = {
        "seconds": steps * dt,
        "rut_level_max_difference_m": float(np.abs(levels[0] - levels[1]).max()),
        "contacts": [],
        "reversals": [],
    }
    for body in bodies.tolist():
        loaded = np.any([np.abs(f[:, body]).sum(axis=1) > 0 for f in forces.values()], axis=0)
        for first, end in contacts(loaded, int(round(args.gap / dt))):
            if first * dt >= args.skip and end < len(loaded) and (end - first) * dt >= args.gap:
                contact = {"body": body, "kind": "foot" if body in feet else "shank", "first_s": first * dt}
                contact["end_s"] = end * dt
                contact.update({law: impulses(f[first:end, body], dt) for law, f in forces.items()})
                summary["contacts"].append(contact)
        if body in feet:
            summary["reversals"] += [{"body": body, **r} for r in reversal_delays(forces, twists, body, dt)]
    print(json.dumps(summary, indent=1))


if __name__ == "__main__":
    main()
