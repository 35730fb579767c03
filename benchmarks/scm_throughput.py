"""SCM throughput: node visits and loaded-node updates per second, two feet per world.

    python benchmarks/scm_throughput.py --device cuda:0 --worlds 1 64 4096
    python benchmarks/scm_throughput.py --device cpu --worlds 1 64 4096
    python benchmarks/scm_throughput.py --device cuda:0 --bulldozing

Each world has two 9 x 6 x 2 cm foot boxes pressed 5 cm into the soil and sliding forward at 0.5 m/s
(so that every step loads fresh nodes at the leading edges). A *node visit* is one candidate node under a
foot's window (the nodes under its bounding box, what the kernels loop over); a *loaded-node update* is one
node that carried load
and went through the full soil law. On CUDA the step is captured once in a CUDA graph and replayed.
"""

from __future__ import annotations

import argparse
import json

import numpy as np
import warp as wp
from newton import GeoType
from timing import timed

import warpbiped  # noqa: F401  (Warp settings)
from warpbiped.soil import soil_preset
from warpbiped.soil.terrain import ContactShapes, Terrain, TerrainConfig

FOOT_HALF = (0.045, 0.03, 0.01)
DT = 1e-3


@wp.kernel
def slide_feet(
    body_q: wp.array(dtype=wp.transform),
    body_qd: wp.array(dtype=wp.spatial_vector),
    body_f: wp.array(dtype=wp.spatial_vector),
    speed: float,
    dt: float,
):
    """The stand-in for the physics solver: the soil wrenches are used up (body_f <- 0) and the feet slide
    forward, x <- x + v dt (back to x = 0.1 m at 0.9 m, so they stay on the patch)."""
    b = wp.tid()
    body_f[b] = wp.spatial_vector()
    p = wp.transform_get_translation(body_q[b])
    x = p[0] + speed * dt
    if x > 0.9:
        x = x - 0.8
    body_q[b] = wp.transform(wp.vec3(x, p[1], p[2]), wp.quat_identity())
    body_qd[b] = wp.spatial_vector(wp.vec3(speed, 0.0, 0.0), wp.vec3(0.0))


def bench(
    num_worlds: int, soil_name: str, device, length: float, steps: int, profile: bool = False, bulldozing: bool = False
) -> dict:
    n = 2 * num_worlds
    shapes = ContactShapes.from_arrays(
        body=np.arange(n),
        transform=np.tile([0, 0, 0, 0, 0, 0, 1.0], (n, 1)),
        shape_type=np.full(n, int(GeoType.BOX)),
        scale=np.tile(FOOT_HALF, (n, 1)),
        shape_ids=np.arange(n).reshape(num_worlds, 2),
        device=device,
    )
    config = TerrainConfig(length=length)
    terrain = Terrain(num_worlds, shapes, soil_preset(soil_name).replace(bulldozing=bulldozing), config, device)
    q = np.tile([0.0, 0, 0, 0, 0, 0, 1], (n, 1))
    q[:, 0] = 0.3
    q[:, 1] = np.tile([-0.065, 0.065], num_worlds)
    q[:, 2] = FOOT_HALF[2] - 0.05
    body_q = wp.array(q, dtype=wp.transform, device=device)
    body_qd = wp.zeros(n, dtype=wp.spatial_vector, device=device)
    body_com = wp.zeros(n, dtype=wp.vec3, device=device)
    body_f = wp.zeros(n, dtype=wp.spatial_vector, device=device)

    def step():
        terrain.step(body_q, body_qd, body_com, body_f, DT)
        wp.launch(slide_feet, n, inputs=[body_q, body_qd, body_f, 0.5, DT], device=device)

    for _ in range(10):  # warm up: compile, first ruts
        step()
    if profile:  # per-kernel GPU times of one step, printed as a table
        wp.timing_begin(cuda_filter=wp.TIMING_KERNEL)
        step()
        wp.timing_print(wp.timing_end())
    elapsed = timed(step, steps, device)
    loaded = int(terrain.loaded_mask().sum())  # nodes loaded in the last step, all worlds
    visited = terrain.window_nodes()  # candidate nodes of the last step, all worlds
    return {
        "device": wp.get_device(device).name,
        "soil": soil_name,
        "bulldozing": bulldozing,
        "worlds": num_worlds,
        "steps": steps,
        "step_ms": 1e3 * elapsed / steps,
        "node_visits_per_s": visited * steps / elapsed,
        "loaded_node_updates_per_s": loaded * steps / elapsed,
        "world_steps_per_s": num_worlds * steps / elapsed,
        "nodes_per_world": visited / num_worlds,
        "loaded_nodes_per_world": loaded / num_worlds,
        "grid": [terrain.nx, terrain.ny],
        "soil_bytes_per_world": terrain.bytes_per_world,
    }


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--device", default=None)
    parser.add_argument("--worlds", type=int, nargs="+", default=[1, 64, 4096])
    parser.add_argument("--soils", nargs="+", default=["soft", "lete_sand"])
    parser.add_argument("--length", type=float, default=TerrainConfig().length, help="soil window length [m]")
    parser.add_argument("--seconds", type=float, default=2.0, help="target timing per case [s]")
    parser.add_argument("--profile", action="store_true", help="also print per-kernel times of one step (CUDA)")
    parser.add_argument("--bulldozing", action="store_true", help="the soils bulldoze (wider windows, erosion sweeps)")
    args = parser.parse_args()
    print(f"# {wp.get_device(args.device).name}: {wp.get_device(args.device).alias}")
    for soil in args.soils:
        for worlds in args.worlds:
            probe = bench(worlds, soil, args.device, args.length, 20, args.profile, args.bulldozing)
            steps = max(20, int(args.seconds / (probe["step_ms"] * 1e-3)))
            result = bench(worlds, soil, args.device, args.length, steps, bulldozing=args.bulldozing)
            print(json.dumps(result), flush=True)


if __name__ == "__main__":
    main()
