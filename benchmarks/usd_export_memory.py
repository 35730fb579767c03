"""Peak memory of a long USD export: 10 000 frames of one world, faked rather than simulated.

    python benchmarks/usd_export_memory.py                      # streamed .usdc (the default flush)
    python benchmarks/usd_export_memory.py --flush-mb inf       # everything in memory until close()

Stepping 10 000 control steps of physics takes about 15 minutes on a 2-core CPU, so the frames are
faked: one world of the default 12 m x 0.6 m soil patch at 1 cm (``EnvConfig()``), every body moved
forward at 0.4 m/s with a small bob, the soil under alternating feet sunk by up to 5 cm over 25-frame
stances (written into the terrain's node levels), the foot forces set to the weight on the stance foot, and
the robot and soil reset every 500 frames (10 s episodes), each episode starting 1.3 cm further on (so
that no frame repeats an earlier one: USD's crate format stores a repeated array only once).
Prints the peak RSS (``resource.getrusage``) before recording and every ``--report`` frames, then one
JSON line: peak RSS [MB] at the end, the file size [MB] and the wall time [s].
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import tempfile
import time

import numpy as np

from warpbiped.env import BipedEnv, EnvConfig
from warpbiped.frontends.usd_export import UsdRecorder

SPEED = 0.4
"""Forward speed of the faked walk [m/s]."""
STANCE_FRAMES = 25
SINK = 0.05
"""Final sinkage of a stance footprint [m]."""
EPISODE_FRAMES = 500


def peak_rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0  # KiB on Linux


class FakeWalk:
    """Writes a fake frame ``k`` into ``env``'s body poses, soil levels and foot forces."""

    def __init__(self, env: BipedEnv):
        env.reset()
        self.env = env
        self.body_q = env.state_0.body_q.numpy().copy()
        self.nodes = env.terrain.nodes()
        self.z0 = self.nodes["z0"].copy()
        self.level = self.z0.copy()
        self.xs, self.ys = env.terrain.node_xy()
        foot = env.robot.foot_size
        self.half = (foot[0] / 2.0, foot[1] / 2.0)
        self.feet = env.indices.foot_bodies[0]

    def frame(self, k: int):
        env = self.env
        local = k % EPISODE_FRAMES
        if local == 0:
            self.level[:] = self.z0
        q = self.body_q.copy()
        q[:, 0] += SPEED * local * env.control_dt + 0.013 * (k // EPISODE_FRAMES)  # episodes differ
        q[:, 2] += 0.01 * np.sin(2.0 * np.pi * local / STANCE_FRAMES)
        env.state_0.body_q.assign(q)
        step, phase = divmod(local, STANCE_FRAMES)
        foot = self.feet[step % 2]
        self._press(q[foot, 0], q[foot, 1], SINK * (phase + 1) / STANCE_FRAMES)
        self.nodes["level"] = self.level
        env.terrain.grid.node.assign(self.nodes)
        force = np.zeros((1, 2), dtype=np.float32)
        force[0, step % 2] = 9.81 * env.robot.total_mass
        env.info["foot_force_n"].copy_(env.info["foot_force_n"].new_tensor(force))

    def _press(self, x: float, y: float, depth: float):
        """Lower the soil under a sole centred at (x, y) [m] to ``depth`` [m] below z0 (never raise it)."""
        i = np.abs(self.xs - x) <= self.half[0]
        j = np.abs(self.ys - y) <= self.half[1]
        patch = np.ix_(np.array([0]), i, j)
        self.level[patch] = np.minimum(self.level[patch], self.z0[patch] - depth)


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--frames", type=int, default=10_000)
    parser.add_argument("--flush-mb", type=float, default=32.0, help="UsdRecorder flush_bytes in MiB (inf: never)")
    parser.add_argument("--report", type=int, default=2000, help="print the peak RSS every this many frames")
    parser.add_argument("--out", help="USD file (default: a temporary .usdc, deleted at the end)")
    args = parser.parse_args()

    env = BipedEnv(1, "cpu", EnvConfig())
    walk = FakeWalk(env)
    with tempfile.TemporaryDirectory() as folder:
        path = args.out or os.path.join(folder, "memory.usdc")
        print(f"before recording: peak RSS {peak_rss_mb():.0f} MB", flush=True)
        start = time.perf_counter()
        with UsdRecorder(path, env, flush_bytes=args.flush_mb * 2**20) as recorder:
            for k in range(args.frames):
                walk.frame(k)
                recorder.record_frame()
                if (k + 1) % args.report == 0:
                    print(
                        f"{k + 1} frames: peak RSS {peak_rss_mb():.0f} MB, file {os.path.getsize(path) / 1e6:.0f} MB",
                        flush=True,
                    )
        seconds = time.perf_counter() - start
        result = {
            "frames": args.frames,
            "flush_mb": args.flush_mb,
            "peak_rss_mb": round(peak_rss_mb()),
            "file_mb": round(os.path.getsize(path) / 1e6, 1),
            "seconds": round(seconds, 1),
        }
    print(json.dumps(result))


if __name__ == "__main__":
    main()
