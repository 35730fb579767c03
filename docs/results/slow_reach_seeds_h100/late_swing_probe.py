"""What a walker does after a backward push late in a swing (CPU): the medians, against the time since the push
began, of the centre of mass's forward speed, the margin of the extrapolated centre of mass ξ behind the rear heel
(``benchmarks/push_response.py``'s traces) and the clock action, over the backward pushes that began in the last
third of a swing, apart for those the walker came through and those that felled it.

    python docs/results/slow_reach_seeds_h100/late_swing_probe.py --checkpoint CHECKPOINT
"""

import argparse
import sys
import warnings
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[3] / "benchmarks"))
from push_response import around_push, counted_pushes, phase_edges, push_response  # noqa: E402

LAGS_S = (0.0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.8, 1.0)
"""Times since the push's start [s] the table shows."""


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--checkpoint", required=True)
    parser.add_argument("--worlds", type=int, default=192)
    parser.add_argument("--seconds", type=float, default=8.0)
    args = parser.parse_args()
    r = push_response(args.checkpoint, 80.0, 1.0, args.worlds, args.seconds, 3.0, "cpu")
    dt = r.config.control_dt
    times, aligned = around_push(r.traces, r.start, dt, extra={"clock": r.traces["action"][..., -1]})
    late = phase_edges(r.config.gait_config.double_support)[-2]
    mine = (r.direction < 0) & (r.step_phase >= late) & counted_pushes(r.start, args.seconds, dt)
    fell = np.isfinite(r.fell_after)
    print(f"{args.checkpoint}: backward pushes in the last third of a swing: {int(mine.sum())}")
    for name, group in (("came through", mine & ~fell), ("fell", mine & fell)):
        print(f"  {name} ({int(group.sum())}): median at t after the push's start")
        print("    t [s]   speed [m/s]   xi - rear heel [m]   clock action   up")
        for lag in LAGS_S:
            k = int(np.argmin(np.abs(times - lag)))
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", RuntimeWarning)  # every world of the group fell
                cells = [np.nanmedian(aligned[key][k, group]) for key in ("speed", "margin", "clock")]
            up = int(np.isfinite(aligned["speed"][k, group]).sum())
            print(f"    {lag:4.1f}   {cells[0]:10.2f}   {cells[1]:18.3f}   {cells[2]:12.2f}   {up:3d}")


if __name__ == "__main__":
    main()
