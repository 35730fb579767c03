"""Where a policy stops walking as the soil softens: ``soft`` with its k_φ scaled from 1 down to 0.5.

Each row is ``--episodes`` episodes, randomised as in the checkpoint's training (reset noise, gait phase; seed 2),
on the soil ``soft:k_phi=...``: the ``soft`` preset with k_φ × scale. It prints the Bekker static sinkage of the
robot's sole on that soil, the share of episodes walking at least ``--success-distance`` (10 m in the default 10 s),
the mean distance, the share of episodes that fall, and the soles' measured depth below the undeformed ground (mean
and peak over the steps before a fall).

    python docs/results/soft_end_sweep.py --checkpoint docs/results/runs/ppo_residual_random_kphi5e4_seed1/checkpoint.pt
"""

import argparse
import dataclasses

from warpbiped.env import BipedEnv
from warpbiped.env.randomization import SoleLoad
from warpbiped.frontends.evaluate import metrics, record
from warpbiped.soil import soil_preset
from warpbiped.train.algorithms import load_env_config, load_policy


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--checkpoint", required=True)
    parser.add_argument("--scales", type=float, nargs="+", default=[1.0, 0.85, 0.7, 0.6, 0.5])
    parser.add_argument("--episodes", type=int, default=8)
    parser.add_argument("--seconds", type=float, default=10.0)
    parser.add_argument("--success-distance", type=float, default=10.0)
    parser.add_argument("--device", default="cpu")
    args = parser.parse_args()
    base = dataclasses.replace(load_env_config(args.checkpoint), episode_seconds=args.seconds, seed=2)
    policy = load_policy(args.checkpoint, args.device)
    soft = soil_preset("soft")
    print("k_phi scale  k_phi [Pa/m^n]  static sinkage [cm]  success  distance [m]  falls  sole depth mean / peak [cm]")
    for scale in args.scales:
        name = f"soft:k_phi={scale * soft.k_phi:g}"
        soil = soil_preset(name)
        env = BipedEnv(args.episodes, args.device, dataclasses.replace(base, soil=name))
        sinkage = SoleLoad.of_robot(env.robot).sinkage(soil.k_phi, soil.k_c, soil.n)
        result = metrics(record(env, policy, args.seconds), env.robot, args.success_distance)
        print(
            f"{scale:11.2f}  {soil.k_phi:14.3g}  {100 * sinkage:19.1f}  {result['success_rate']:7.2f}  "
            f"{result['distance_m']['mean']:12.2f}  {result['fall_rate']:5.2f}  "
            f"{100 * result['sinkage_m']['mean']:.1f} / {100 * result['sinkage_m']['peak']:.1f}"
        )


if __name__ == "__main__":
    main()
