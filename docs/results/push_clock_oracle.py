"""An oracle for the clock's reverse after a backward push (CPU): does a well-timed reverse of the reference gait
bring the slowing-reach walker through the backward pushes it falls to?

The committed ``ppo_command_slow_reach_seed0`` policy walks at 1 m/s on soft flat soil, one 80 N push per world at a
uniform time after 3 s (as ``benchmarks/push_response.py``), under ``env.clock_slow_reach`` = ``--reach`` R. Its
negative clock actions are scaled by 0.9 / R, so it runs the clock as it was trained (reach 0.9), except for the
rules: ``--rule LO:HI:HOLD:A`` forces the clock action to A for HOLD s from the start of each backward push that
began at a step phase in [LO, HI) (the reference gait's step phase, 0 starting its double support; the clock then
runs at r (1 + R A), backwards for R A < -1). Prints the falls by step phase, as ``push_response.py`` does.

    python docs/results/push_clock_oracle.py --reach 1.9 --rule 0.47:0.73:0.3:-0.79 --rule 0.73:1:0.2:-1
"""

import argparse
import sys
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))
from push_response import counted_pushes, falls_by_phase, one_push_config, phase_at_push  # noqa: E402

from warpbiped.env import BipedEnv  # noqa: E402
from warpbiped.train.algorithms import load_policy  # noqa: E402

CHECKPOINT = Path(__file__).resolve().parent / "runs" / "ppo_command_slow_reach_seed0" / "checkpoint.pt"
TRAINED_REACH = 0.9
"""The slowing reach the policy was trained with."""


def oracle_pushes(reach: float, rules: list[tuple[float, float, float, float]], worlds: int, seconds: float):
    """(step phase at the push's start, push direction, fell, counted) per world, ``(world,)`` each."""
    config = one_push_config(str(CHECKPOINT), 80.0, 1.0, seconds, 3.0, [f"env.clock_slow_reach={reach}"])
    env = BipedEnv(worlds, "cpu", config)
    policy = load_policy(str(CHECKPOINT), torch.device("cpu"))
    obs, _ = env.reset()
    schedule = env.push_schedule()[:, 0]  # (world, 4): start [s], force (x, y, z) [N]
    start, direction = schedule[:, 0], np.sign(schedule[:, 1])
    phase = np.full(worlds, np.nan)
    fell = np.zeros(worlds, dtype=bool)
    for step in range(round(seconds / env.control_dt) - 1):
        t = step * env.control_dt
        with torch.no_grad():
            action = policy(obs).clamp(-1.0, 1.0)
        clock = action[:, -1]
        action[:, -1] = torch.where(clock < 0.0, TRAINED_REACH / reach * clock, clock)
        for low, high, hold, forced in rules:
            ruled = (direction < 0) & (phase >= low) & (phase < high) & (start <= t) & (t < start + hold)
            action[torch.from_numpy(ruled), -1] = forced
        obs, _, terminated, _, _ = env.step(action)
        phase = phase_at_push(phase, start, t + env.control_dt, env)
        fell |= terminated.numpy() & ~fell
    counted = counted_pushes(start, seconds, env.control_dt)
    return phase, direction, fell, counted, config.gait_config.double_support


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--reach", type=float, default=TRAINED_REACH, help="env.clock_slow_reach (default 0.9)")
    parser.add_argument("--rule", action="append", default=[], metavar="LO:HI:HOLD:A", help="see above")
    parser.add_argument("--worlds", type=int, default=192)
    parser.add_argument("--seconds", type=float, default=8.0)
    args = parser.parse_args()
    try:
        rules = [tuple(float(x) for x in rule.split(":")) for rule in args.rule]
    except ValueError:
        parser.error(f"--rule {args.rule!r}: each must be LO:HI:HOLD:A, four numbers")
    if any(len(rule) != 4 for rule in rules):
        parser.error(f"--rule {args.rule!r}: each must be LO:HI:HOLD:A, four numbers")
    phase, direction, fell, counted, double_support = oracle_pushes(args.reach, rules, args.worlds, args.seconds)
    print(f"reach {args.reach:g}, rules {args.rule or 'none'}")
    for sign, name in ((-1.0, "backwards"), (1.0, "forwards")):
        mine = counted & (direction == sign)
        cells = falls_by_phase(phase, fell, mine, double_support)
        print(f"  {name}: {int((fell & mine).sum())} of {int(mine.sum())} fell; {cells}")


if __name__ == "__main__":
    main()
