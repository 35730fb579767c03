"""What the flight share counts: a policy walks at --command m/s on flat --soil (default soft), and for the control
steps after the first 2 s this prints the share in which both soles' mean soil normal forces stay below each of several
thresholds (the flight share's is ``STANCE_WEIGHT_SHARE`` of the weight; 1 N is a sole off the ground), how many
control steps each flight lasts, what the soles carry during one, and the airborne share (the physics steps with
neither sole loaded, ``info["airborne_share"]``), with the airborne physics steps by their place in the control step
and the runs of them by length (on the CPU, where each physics step runs uncaptured). ``--set`` changes the env as
in ``warpbiped eval`` (e.g. ``--set env.actuator.command_ramp=0.02``).

    python benchmarks/flight_forces.py --checkpoint docs/results/runs/ppo_command_clock_seed2/checkpoint.pt \\
        --command 1.0 --worlds 16 --seconds 10
    python benchmarks/flight_forces.py --checkpoint CHECKPOINT --soil lete_sand [--set env.actuator.command_ramp=0.02]
"""

import argparse
import dataclasses

import numpy as np
import torch
from checkpoint_env import soft_flat_config

from warpbiped.env import BipedEnv
from warpbiped.kernels.terms import STANCE_WEIGHT_SHARE
from warpbiped.robot import RobotConfig
from warpbiped.train.algorithms import load_env_config, load_policy
from warpbiped.train.config import apply_overrides

SETTLE_S = 2.0
"""Seconds left out at the start of each episode [s]."""


def sole_forces(
    checkpoint: str, soil: str, command: float, worlds: int, seconds: float, assignments: list[str]
) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """Both soles' mean soil normal force per control step after ``SETTLE_S`` [N], ``(step, world, 2)``, the steps'
    airborne shares, ``(step, world)``, whether each physics step was airborne, ``(step, substep, world)``, and the
    physics step [s]."""
    config = dataclasses.replace(soft_flat_config(checkpoint, command, seconds, seed=5), soil=soil)
    config = apply_overrides({"env": config}, assignments)["env"]
    env = BipedEnv(worlds, "cpu", config)  # the CPU: the probe below needs each physics step uncaptured
    policy = load_policy(checkpoint, torch.device(env.device))
    physics_step, airborne_steps = env._physics_step, []

    def probed_physics_step(substep: int):  # a probe of the env's physics step: did this one leave both soles unloaded
        before = env.buffers.airborne.numpy().copy()
        physics_step(substep)
        airborne_steps.append(env.buffers.airborne.numpy() > before)

    env._physics_step = probed_physics_step  # on the CPU the env calls it each physics step (no captured graph)
    obs, _ = env.reset()
    forces, airborne, by_substep = [], [], []
    for step in range(round(seconds / env.control_dt) - 1):  # the last step truncates every episode
        airborne_steps.clear()
        with torch.no_grad():
            obs, _, _, _, info = env.step(policy(obs))
        if step * env.control_dt >= SETTLE_S:
            forces.append(info["foot_force_n"].cpu().numpy().copy())
            airborne.append(info["airborne_share"].cpu().numpy().copy())
            by_substep.append(np.array(airborne_steps))
    return np.array(forces), np.array(airborne), np.array(by_substep), config.physics_dt


def run_lengths(flags: np.ndarray) -> list[int]:
    """Lengths of the runs of True in each column of ``flags`` ``(step, world)``."""
    lengths = []
    for column in flags.T:
        length = 0
        for flag in column:
            if flag:
                length += 1
            elif length:
                lengths.append(length)
                length = 0
        if length:
            lengths.append(length)
    return lengths


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--checkpoint", required=True)
    parser.add_argument("--soil", default="soft", help="a soil preset (default soft)")
    parser.add_argument("--command", type=float, default=1.0, help="commanded speed [m/s] (default 1.0)")
    parser.add_argument("--worlds", type=int, default=16)
    parser.add_argument("--seconds", type=float, default=10.0)
    parser.add_argument("--set", action="append", default=[], metavar="env.FIELD=VALUE", help="change the env")
    args = parser.parse_args()
    forces, airborne, by_substep, physics_dt = sole_forces(
        args.checkpoint, args.soil, args.command, args.worlds, args.seconds, args.set
    )
    changes = "".join(f" --set {assignment}" for assignment in args.set)
    print(f"{args.checkpoint}: {args.soil}, {args.command:g} m/s, {args.worlds} worlds of {args.seconds:g} s{changes}")
    weight = RobotConfig(name=load_env_config(args.checkpoint).robot).weight
    stance = STANCE_WEIGHT_SHARE * weight
    for threshold in (stance, stance / 2, stance / 4, 5.0, 1.0):
        share = (forces < threshold).all(axis=-1).mean()
        print(f"both soles below {threshold:5.1f} N ({threshold / weight:5.3f} of the weight): {share:.3f} of steps")
    flight = (forces < stance).all(axis=-1)  # (step, world)
    lengths = run_lengths(flight)
    print("flights by length in control steps (1, 2, ...):", np.bincount(lengths)[1:].tolist() if lengths else [])
    carried = forces[flight].sum(axis=-1)
    if carried.size:
        print(f"during a flight step the soles carry {np.median(carried):.1f} N together (median)")
    print(f"airborne (neither sole above 1 N) in {airborne.mean():.4f} of the physics steps")
    shares = by_substep.mean(axis=(0, 2))
    print("airborne by physics step of the control step (1, 2, ...):", " ".join(f"{x:.2f}" for x in shares))
    runs = np.array(run_lengths(by_substep.reshape(-1, by_substep.shape[-1])))  # along the physics steps' time
    if runs.size:
        ms = 1e3 * physics_dt
        per_step = runs.size / (by_substep.shape[0] * by_substep.shape[2])
        long_share = runs[runs * ms >= 10.0].sum() / runs.sum()
        print(
            f"airborne runs: {runs.size} ({per_step:.2f} per control step and world), median {np.median(runs) * ms:.0f}"
            f" ms, p90 {np.percentile(runs, 90) * ms:.0f} ms, longest {runs.max() * ms:.0f} ms; {long_share:.2f} of"
            " the airborne physics steps in runs of 10 ms or more"
        )


if __name__ == "__main__":
    main()
