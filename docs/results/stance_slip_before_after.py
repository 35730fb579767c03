"""Stance-foot slip of the walker on SCM soil under the reference gait's joint PD (zero residual, no balance).

Works against the old (1be2482) and the new (HEAD) warpbiped: run it with PYTHONPATH pointing at a
``pip install --no-deps --target DIR`` copy of one version; it prints which copy it imported.

Controller in both: EnvConfig(gait="residual") (joint PD tracking the reference gait, zero residual torques),
the same GaitConfig values passed explicitly, and in the new version every balance gain set to zero
(pitch_kp, pitch_kd, placement_kv, swing_lift, world_frame). Reset noise: the same uniform joint-angle noise
amplitude in both (--angle-noise, EnvConfig.reset_noise_rad; each version's own seeded draws, so the per-world
realisations differ); the new version's rate noise and random gait phase off (the old one has neither). The
start state is set identically in both after the reset
(--start gait: the gait's joint rates at t = 0 and the walking speed forward, the new version's own start;
--start rest: all rates zero, the old version's own start).

Slip: as HEAD's warpbiped.frontends.evaluate.stance_slips (copied below): a stance is a run of control steps where a
foot's mean soil normal force exceeds STANCE_WEIGHT_SHARE * robot weight, in a world's first episode; slip is
the horizontal distance the foot body's (sole centre's) xy moved between the stance's first and last step;
stances still on at the end of the recording are not counted.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time

import numpy as np
import torch

import warpbiped

STANCE_WEIGHT_SHARE = 0.2  # HEAD's warpbiped.frontends.evaluate.STANCE_WEIGHT_SHARE


def stance_slips(foot_force_n, alive, foot_xy_m, weight, table=None):
    """HEAD's stance_slips on plain arrays: foot_force_n (step, world, foot), alive (step, world),
    foot_xy_m (step, world, foot, 2). Returns the slip [m] of every completed stance; ``table``, if a list,
    gets (world, foot, first step, one past the last step, slip [m]) of each (diagnostics only)."""
    loaded = (foot_force_n > STANCE_WEIGHT_SHARE * weight) & alive[..., None]  # (step, world, foot)
    edges = np.diff(loaded.astype(np.int8), axis=0, prepend=0, append=0)  # +1 at a stance's first step, -1 after
    slips = []
    for world, foot in np.ndindex(loaded.shape[1:]):
        starts = np.flatnonzero(edges[:, world, foot] == 1)
        ends = np.flatnonzero(edges[:, world, foot] == -1)  # one past each stance's last step
        complete = ends < loaded.shape[0]  # a stance still on at the end of the recording is not counted
        path = foot_xy_m[:, world, foot]
        slips += [np.linalg.norm(path[e - 1] - path[s]) for s, e in zip(starts[complete], ends[complete])]
        if table is not None:
            table += [
                (world, foot, s, e, slips[i - len(starts[complete])])
                for i, (s, e) in enumerate(zip(starts[complete], ends[complete]))
            ]
    return np.array(slips)


def summary(slips_mm):
    if slips_mm.size == 0:
        return {"stances": 0, "mean_mm": None, "median_mm": None, "p90_mm": None}
    return {
        "stances": int(slips_mm.size),
        "mean_mm": float(slips_mm.mean()),
        "median_mm": float(np.median(slips_mm)),
        "p90_mm": float(np.percentile(slips_mm, 90)),
        "max_mm": float(slips_mm.max()),
    }


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--worlds", type=int, default=32)
    p.add_argument("--seconds", type=float, default=3.0)
    p.add_argument("--physics-dt", type=float, default=1e-3)
    p.add_argument("--soil", default="soft")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--step-duration", type=float, default=0.4, help="GaitConfig.step_duration [s], both versions")
    p.add_argument("--start", choices=["gait", "rest"], default="gait")
    p.add_argument("--fall-margin", type=float, default=0.2, help="[s], for the diagnostic subset only")
    p.add_argument("--balance", action="store_true", help="new version only: keep HEAD's balance gains (context)")
    p.add_argument("--stances", action="store_true", help="also list world 0's stances")
    p.add_argument("--angle-noise", type=float, default=0.05, help="EnvConfig.reset_noise_rad [rad], both versions")
    args = p.parse_args()

    import newton
    import warp as wp

    from warpbiped.env import BipedEnv, EnvConfig
    from warpbiped.robot.gait import GaitConfig, GaitReference

    wp.config.quiet = True
    gait_fields = {f.name for f in dataclasses.fields(GaitConfig)}
    env_fields = {f.name for f in dataclasses.fields(EnvConfig)}
    is_new = "pitch_kp" in gait_fields
    gait_kwargs = dict(step_duration=args.step_duration)
    if args.balance and not is_new:
        raise SystemExit("--balance: this version has no balance feedback")
    if is_new and not args.balance:  # no balance feedback: the open-loop gait, as the old version's only controller
        gait_kwargs.update(pitch_kp=0.0, pitch_kd=0.0, placement_kv=0.0, swing_lift=0.0, world_frame=0.0)
    gait = GaitConfig(**gait_kwargs)
    env_kwargs = dict(
        soil=args.soil,
        gait="residual",
        physics_dt=args.physics_dt,
        gait_config=gait,
        seed=args.seed,
        episode_seconds=10.0,
        reset_noise_rad=args.angle_noise,
    )
    if "reset_noise_rad_s" in env_fields:
        env_kwargs.update(reset_noise_rad_s=0.0, random_phase=False)
    config = EnvConfig(**env_kwargs)
    n = args.worlds
    t0 = time.time()
    env = BipedEnv(n, "cpu", config)
    ix = env.indices
    env.reset(seed=args.seed)

    # identical start state in both versions (the reset already set the gait pose at t = 0)
    s = env.state_0
    qd = s.joint_qd.numpy()
    qd[:] = 0.0
    if args.start == "gait":
        qd[ix.root_dofs[:, 0]] = gait.speed
        qd[ix.joint_dofs] = GaitReference(gait, env.robot).velocities(torch.zeros(n)).numpy()
    s.joint_qd.assign(qd)
    newton.eval_fk(env.model, s.joint_q, s.joint_qd, s)
    foot0 = s.body_q.numpy()[ix.foot_bodies][..., :3].copy()

    steps = int(round(args.seconds / env.control_dt))
    actions = torch.zeros((n, env.action_dim), dtype=torch.float32)
    alive = np.ones(n, dtype=bool)
    fell = np.zeros(n, dtype=bool)
    forces, alives, xys = [], [], []
    for _ in range(steps):
        _, _, terminated, truncated, info = env.step(actions)
        term = terminated.cpu().numpy()
        ended = term | truncated.cpu().numpy()
        fell |= alive & term
        body_q = env.state_0.body_q.numpy()
        forces.append(info["foot_force_n"].cpu().numpy().copy())
        xys.append(body_q[ix.foot_bodies][..., :2].copy())
        alives.append(alive.copy())  # as HEAD's record: the ending step counts (its force is zeroed by the reset)
        alive &= ~ended
        if not alive.any():
            break
    forces, alives, xys = np.array(forces), np.array(alives), np.array(xys)
    weight = env.robot.weight
    table = []
    slips_mm = 1e3 * stance_slips(forces, alives, xys, weight, table)
    length_s = alives.sum(axis=0) * env.control_dt
    # diagnostics beyond HEAD's definition: drop the stance that is on from the first control step (the
    # settling of the initial pose into the soil) and every stance that ends within --fall-margin of a fall
    steps_alive = alives.sum(axis=0)
    margin = int(round(args.fall_margin / env.control_dt))
    inner = [
        1e3 * slip
        for world, foot, s0, e, slip in table
        if s0 > 0 and not (fell[world] and e > steps_alive[world] - margin)
    ]
    stance_s = np.array([(e - s0) * env.control_dt for _, _, s0, e, _ in table])
    per_foot = {}
    for foot, name in enumerate(("left", "right")):
        per_foot[name] = summary(
            1e3 * stance_slips(forces[..., foot : foot + 1], alives, xys[:, :, foot : foot + 1], weight)
        )
    out = {
        "version": "new (HEAD, 2D holding shear)" if is_new else "old (1be2482, -v_t/|v_t| creeping shear)",
        "warpbiped_file": warpbiped.__file__,
        "soil": args.soil,
        "worlds": n,
        "seconds": args.seconds,
        "physics_dt": args.physics_dt,
        "control_dt": env.control_dt,
        "start": args.start,
        "balance": bool(args.balance),
        "reset_noise_rad": args.angle_noise,
        "gait": dataclasses.asdict(gait),
        "robot_weight_n": float(weight),
        "stance_threshold_n": STANCE_WEIGHT_SHARE * float(weight),
        **summary(slips_mm),
        "per_foot": per_foot,
        "mean_stance_s": float(stance_s.mean()) if stance_s.size else None,
        "excluding_first_and_falling": {"fall_margin_s": args.fall_margin, **summary(np.array(inner))},
        "mean_episode_length_s": float(length_s.mean()),
        "min_episode_length_s": float(length_s.min()),
        "fell": int(fell.sum()),
        "initial_foot_z_m": float(foot0[..., 2].mean()),
        "wall_s": round(time.time() - t0, 1),
    }
    if args.stances:
        out["stance_table_world0"] = [
            {
                "foot": foot,
                "start_s": round((s0 + 1) * env.control_dt, 2),
                "end_s": round(e * env.control_dt, 2),
                "slip_mm": round(1e3 * float(slip), 1),
            }
            for world, foot, s0, e, slip in table
            if world == 0
        ]
        out["episode_end_world0_s"] = float(length_s[0])
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    sys.exit(main())
