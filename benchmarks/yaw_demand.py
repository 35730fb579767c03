"""Why biped11's stance sole turns: the yaw moment that the reference gait's swing leg asks of the stance sole,
against the largest yaw torque the sole can take, and, in the env, how far a loaded sole turns in one single support
(the reference controller, flat ground; CPU by default).

No joint of biped11 turns about z, so the robot turns with its stance sole. With the pelvis at constant speed, the
swing leg's links (thigh, shank, foot, masses m_i, centres x_i along x relative to the hip, from the reference's
ankle path by the planar inverse kinematics) ask of the stance sole, one hip spacing w away, the yaw moment

    M_z = w d²/dt² sum_i m_i x_i   (the gait clock at rate r: the cycle takes T / r),

and a sole of area A under the weight W takes at most T_max = (c A + W tan φ) r̄ on SCM soil, once every node
under it slips past a few Janosi lengths K (r̄: the mean distance of the sole's area from its centre), and at most
μ W r_c on rigid ground (μ = 1, Newton's default; r_c the sole's corner radius).

    python benchmarks/yaw_demand.py --soils rigid soft mid lete_sand --speeds 0.5 1.0 --worlds 8
"""

import argparse
import dataclasses
import math

import numpy as np
import torch

from warpbiped.env import BipedEnv, EnvConfig
from warpbiped.frontends.evaluate import feet_loaded, pelvis_angles, reference_env_config
from warpbiped.robot import RobotConfig
from warpbiped.robot.gait import GaitReference, leg_ik
from warpbiped.soil import SOIL_PRESETS

RIGID_FRICTION = 1.0
"""Newton's default shape friction coefficient μ, the rigid ground's."""


def swing_yaw_moment(reference: GaitReference, rate: float, samples: int = 16001) -> float:
    """Peak |M_z| [N·m] over the swing of w d²/dt² sum_i m_i x_i (the module's formula) at gait clock rate ``rate``."""
    robot, gait = reference.robot, reference.gait
    t = torch.linspace(0.0, gait.period, samples, dtype=torch.float64)
    x, z = reference.ankle_targets(t)
    hip, _, _ = leg_ik(x[:, 0], z[:, 0], robot.thigh_length, robot.shank_length)
    knee_x = -robot.thigh_length * torch.sin(hip)
    moment = robot.thigh_mass * 0.5 * knee_x + robot.shank_mass * 0.5 * (knee_x + x[:, 0]) + robot.foot_mass * x[:, 0]
    seconds = t.numpy() / rate
    acceleration = np.gradient(np.gradient(moment.numpy(), seconds), seconds)
    swinging = (reference.swing_progress(t)[:, 0] >= 0.0).numpy()
    inner = np.flatnonzero(swinging)[samples // 200 : -samples // 200]  # off the swing's ends (finite differences)
    return robot.hip_spacing * float(np.abs(acceleration[inner]).max())


def mean_sole_radius(size: tuple[float, float, float], samples: int = 401) -> float:
    """r̄ [m]: the mean distance of a ``size[0]`` x ``size[1]`` sole's area from its centre."""
    x = np.linspace(-0.5, 0.5, samples) * size[0]
    y = np.linspace(-0.5, 0.5, samples) * size[1]
    return float(np.hypot(*np.meshgrid(x, y)).mean())


def sole_torque_capacity(soil_name: str, robot) -> float:
    """T_max [N·m] of the module's formula for the robot's whole weight on one sole."""
    length, width, _ = robot.foot_size
    if soil_name == "rigid":
        return RIGID_FRICTION * robot.weight * math.hypot(length / 2, width / 2)
    soil = SOIL_PRESETS[soil_name]
    traction = soil.cohesion * length * width + robot.weight * math.tan(math.radians(soil.friction_deg))
    return traction * mean_sole_radius(robot.foot_size)


def sole_turns(soil_name: str, speed: float, worlds: int, seconds: float, device: str):
    """Per world: the largest turn [deg] of a sole over one single support (the other foot unloaded, the rule of
    :func:`~warpbiped.frontends.evaluate.feet_loaded`) before the episode ends, and the episode's end [s]."""
    base = reference_env_config(EnvConfig())
    config = dataclasses.replace(
        base,
        robot="biped11",
        soil=soil_name,
        episode_seconds=seconds,
        seed=3,
        command=dataclasses.replace(base.command, speed_range=(speed, speed)),
        gait_config=dataclasses.replace(base.gait_config, follows_command=True),
    )
    env = BipedEnv(worlds, device, config)
    env.reset()
    feet = env.layout.foot_bodies  # (world, 2)
    weight = RobotConfig(name="biped11").weight
    actions = torch.zeros((worlds, env.action_dim), device=env.device)
    start = np.full((worlds, 2), np.nan)  # the sole's heading where its single support began [deg]
    turn, ended = np.zeros(worlds), np.full(worlds, seconds)
    running = np.ones(worlds, dtype=bool)
    for step in range(round(seconds / env.control_dt) - 1):
        _, _, terminated, _, info = env.step(actions)
        pose = env.snapshot().body_q[feet]  # (world, 2, 7)
        heading = np.degrees(pelvis_angles(pose[..., 3:])[1])
        force = info["foot_force_n"].cpu().numpy()
        loaded = feet_loaded(force, pose[..., 2] - env.layout.sole_offset, weight, soil_name == "rigid")
        single = loaded & ~loaded[:, ::-1]
        start = np.where(single & np.isnan(start), heading, np.where(single, start, np.nan))
        turned = np.abs((heading - start + 180.0) % 360.0 - 180.0)
        turn = np.where(running, np.fmax(turn, np.nanmax(np.where(single, turned, np.nan), axis=1, initial=0.0)), turn)
        done = terminated.cpu().numpy() & running
        ended[done] = (step + 1) * env.control_dt
        running &= ~done
        if not running.any():
            break
    return turn, ended


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--soils", nargs="+", default=["rigid", "soft", "mid", "lete_sand"])
    parser.add_argument("--speeds", type=float, nargs="+", default=[0.5, 1.0], help="commanded speeds [m/s]")
    parser.add_argument("--worlds", type=int, default=8)
    parser.add_argument("--seconds", type=float, default=3.0)
    parser.add_argument("--device", default="cpu")
    args = parser.parse_args()
    for name in args.soils:
        if name != "rigid" and name not in SOIL_PRESETS:
            parser.error(f"--soils {name!r}: choose rigid or one of {sorted(SOIL_PRESETS)}")
    robot = RobotConfig(name="biped11")
    gait = dataclasses.replace(EnvConfig().gait_config, follows_command=True)
    reference = GaitReference(gait, robot)
    print(f"biped11 reference, sole {robot.foot_size[0]:.2f} x {robot.foot_size[1]:.2f} m, weight {robot.weight:.0f} N")
    for speed in args.speeds:
        rate = gait.clock_rate(speed)
        moment = swing_yaw_moment(reference, rate)
        print(f"{speed:g} m/s (clock rate {rate:g}): swing leg's peak yaw moment {moment:.1f} N m")
    print(
        "ground      sole's largest yaw torque [N m]  speed [m/s]  largest turn in one single support [deg]"
        " (median / max)  episode end [s] (median)"
    )
    for name in args.soils:
        capacity = sole_torque_capacity(name, robot)
        for speed in args.speeds:
            turn, ended = sole_turns(name, speed, args.worlds, args.seconds, args.device)
            print(
                f"{name:10s}  {capacity:30.1f}  {speed:11g}  {np.median(turn):22.1f} / {turn.max():5.1f}"
                f"  {np.median(ended):30.2f}"
            )


if __name__ == "__main__":
    main()
