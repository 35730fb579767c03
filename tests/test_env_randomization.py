"""Randomisation: reset noise and gait phase, per-world soils, pushes."""

import dataclasses

import numpy as np
import pytest
import torch
import warp as wp
from small import SMALL

from warpbiped.env import AssistConfig, BipedEnv, EnvConfig, PushConfig
from warpbiped.env.randomization import LOG_UNIFORM, SoilRanges, SoleLoad, draw_soils, parameter_fields, sinkage_range
from warpbiped.env.snapshot import rotate
from warpbiped.frontends.evaluate import controller_env_config
from warpbiped.kernels import env as kernels
from warpbiped.robot import RobotConfig
from warpbiped.robot.gait import GaitReference
from warpbiped.soil import SOIL_PRESETS

LOAD = SoleLoad.of_robot(RobotConfig())


def test_default_ranges_hold_the_presets():
    ranges = SoilRanges()
    for soil in SOIL_PRESETS.values():
        for field in parameter_fields(ranges):
            low, high = getattr(ranges, field.name)
            assert low <= getattr(soil, field.name) <= high, field.name


def test_soil_draws_lie_in_their_ranges_differ_per_world_and_repeat_per_seed():
    ranges = SoilRanges(k_phi=(1e5, 1e7), n=(0.8, 1.0), spread="parameters")
    soils = draw_soils(ranges, 400, seed=5, load=LOAD)
    for field in parameter_fields(ranges):
        values = np.array([getattr(s, field.name) for s in soils])
        low, high = getattr(ranges, field.name)
        assert (values >= low).all() and (values <= high).all(), field.name
        if low < high:
            assert len(set(values)) == len(values), field.name  # one draw per world
            # log-uniform: half the draws below the geometric mean; uniform: below the arithmetic one
            middle = np.sqrt(low * high) if field.name in LOG_UNIFORM else (low + high) / 2
            assert 0.4 < (values < middle).mean() < 0.6, field.name
    assert draw_soils(ranges, 400, seed=5, load=LOAD) == soils and draw_soils(ranges, 400, seed=6, load=LOAD) != soils


def sinkages(soils):
    return np.array([LOAD.sinkage(s.k_phi, s.k_c, s.n) for s in soils])


def test_static_sinkage_is_bekkers():
    soil = SOIL_PRESETS["lete_sand"]
    z = LOAD.sinkage(soil.k_phi, soil.k_c, soil.n)
    assert (soil.k_c / LOAD.width + soil.k_phi) * z**soil.n == pytest.approx(LOAD.pressure, rel=1e-12)
    robot = RobotConfig()
    assert LOAD.pressure * robot.foot_size[0] * robot.foot_size[1] == pytest.approx(robot.weight)


def test_sinkage_spread_draws_evenly_in_log_sinkage_within_the_box():
    ranges = SoilRanges()
    by_parameters = sinkages(draw_soils(dataclasses.replace(ranges, spread="parameters"), 2000, 3, LOAD))
    soils = draw_soils(ranges, 2000, seed=3, load=LOAD)
    for field in parameter_fields(ranges):
        values = np.array([getattr(s, field.name) for s in soils])
        low, high = getattr(ranges, field.name)
        assert (values >= low).all() and (values <= high).all(), field.name
    log_z = np.log(sinkages(soils))
    thirds = np.histogram(log_z, bins=3)[0] / len(log_z)
    assert (np.abs(thirds - 1 / 3) < 0.05).all(), thirds
    # soils at least as soft as the study's are common, not a corner of the box
    soft = SOIL_PRESETS["soft"]
    log_soft = np.log(LOAD.sinkage(soft.k_phi, soft.k_c, soft.n))
    assert (log_z >= log_soft).mean() > 10 * (np.log(by_parameters) >= log_soft).mean() > 0
    assert len({s.k_phi for s in soils}) == len(soils)  # a soil of its own per world
    assert draw_soils(ranges, 2000, seed=3, load=LOAD) == soils and draw_soils(ranges, 2000, 4, LOAD) != soils


def test_sinkage_range_is_the_box_extremes_and_few_worlds_span_it():
    ranges = SoilRanges()
    grid = np.meshgrid(*(np.linspace(*getattr(ranges, name), 41) for name in ("k_phi", "k_c", "n")))
    dense = LOAD.sinkage(*grid)
    low, high = sinkage_range(ranges, LOAD)
    assert low == pytest.approx(dense.min(), rel=1e-12) and high == pytest.approx(dense.max(), rel=1e-12)
    # the targets do not depend on the world count: 64 worlds reach both ends of the log range
    log_z = np.log(sinkages(draw_soils(ranges, 64, seed=1, load=LOAD)))
    span = np.log(high) - np.log(low)
    assert log_z.min() - np.log(low) < 0.1 * span and np.log(high) - log_z.max() < 0.1 * span


def test_bad_ranges_and_noise_raise():
    with pytest.raises(ValueError, match="soil_ranges spread='even'"):
        SoilRanges(spread="even")
    with pytest.raises(ValueError, match=r"soil_ranges n=\(1.2, 0.8\)"):
        SoilRanges(n=(1.2, 0.8))
    with pytest.raises(ValueError, match="soil_ranges k_phi.*log-uniformly"):
        SoilRanges(k_phi=(0.0, 1e6))
    with pytest.raises(ValueError, match="soil_ranges.*friction_deg"):
        SoilRanges(friction_deg=(30.0, 95.0))
    with pytest.raises(ValueError, match="soil_ranges cohesion"):
        SoilRanges(cohesion=(0.0, float("inf")))
    with pytest.raises(ValueError, match="reset_noise_rad=-0.1"):
        EnvConfig(reset_noise_rad=-0.1)
    with pytest.raises(ValueError, match="reset_noise_rad_s"):
        EnvConfig(reset_noise_rad_s=float("nan"))
    with pytest.raises(ValueError, match="pushes force"):
        PushConfig(count=1, force=-5.0)
    with pytest.raises(ValueError, match="pushes count"):
        PushConfig(count=-1)
    with pytest.raises(ValueError, match="earliest"):
        EnvConfig(episode_seconds=1.0, pushes=PushConfig(count=1, earliest=2.0))
    with pytest.raises(ValueError, match="curriculum_step=1.5"):
        PushConfig(count=1, curriculum_step=1.5)


def test_random_soil_gives_each_world_its_own_soil():
    env = BipedEnv(3, "cpu", EnvConfig(soil="random", terrain=SMALL, seed=2))
    assert env.soils == draw_soils(SoilRanges(), 3, seed=2, load=LOAD)
    assert env.terrain.cohesive  # some world has k_c > 0: the patch path runs
    k_phi = np.array([s.k_phi for s in env.soils], dtype=np.float32)
    np.testing.assert_array_equal(env.terrain.soils.numpy()["k_phi"], k_phi)


def test_a_changed_preset_gives_every_world_that_soil():
    env = BipedEnv(2, "cpu", EnvConfig(soil="soft:k_phi=1.2e5,n=1.0", terrain=SMALL))
    assert env.soils == [SOIL_PRESETS["soft"].replace(k_phi=1.2e5, n=1.0)] * 2
    np.testing.assert_array_equal(env.terrain.soils.numpy()["n"], np.float32([1.0, 1.0]))
    with pytest.raises(ValueError, match="'kphi=1'"):
        EnvConfig(soil="soft:kphi=1")


def run_obs(config, steps, num_worlds=2):
    env = BipedEnv(num_worlds, "cpu", config)
    obs, _ = env.reset()
    first = obs.clone()
    rows = []
    for _ in range(steps):
        obs, *_ = env.step(torch.zeros(num_worlds, 7))
        rows.append(obs.clone())
    return env, first, torch.stack(rows) if rows else None


def test_reset_noise_and_phase_differ_per_world_and_repeat_per_seed():
    config = EnvConfig(terrain=SMALL, action="residual", reference="gait", seed=4)
    env, first, _ = run_obs(config, 0)
    offsets = env.episodes.gait_offset.numpy().copy()  # (numpy() is a view on the CPU)
    assert offsets[0] != offsets[1] and (0 <= offsets).all() and (offsets < config.gait_config.period).all()
    assert not torch.equal(first[0], first[1])  # noise and phase differ per world
    gait_rates = GaitReference(config.gait_config).velocities(torch.from_numpy(offsets).double()).float()
    noise = first[:, 9:16] - gait_rates  # the episode starts on the gait, plus the rate noise
    assert (noise.abs() <= config.reset_noise_rad_s + 0.01).all() and noise.abs().max() > 0.1
    env.reset()  # a second episode draws anew
    assert not np.array_equal(env.episodes.gait_offset.numpy(), offsets)
    env.reset(seed=4)  # the same seed restarts the same draws
    np.testing.assert_array_equal(env.episodes.gait_offset.numpy(), offsets)
    torch.testing.assert_close(env.obs_t, first, rtol=0, atol=0)
    _, again, _ = run_obs(config, 0)
    torch.testing.assert_close(again, first, rtol=0, atol=0)


def test_pushes_change_the_trajectory_only_after_their_start():
    base = EnvConfig(terrain=SMALL, gait="stand", episode_seconds=0.8, seed=1)
    pushed = dataclasses.replace(base, pushes=PushConfig(count=1, force=80.0, duration=0.1, earliest=0.2))
    _, _, quiet = run_obs(base, 30)
    env, _, rows = run_obs(pushed, 30)
    schedule = env.push_schedule()
    assert schedule.shape == (2, 1, 4)
    start = schedule[:, 0, 0]
    assert ((0.2 <= start) & (start < 0.8)).all() and start[0] != start[1]
    np.testing.assert_allclose(np.abs(schedule[:, 0, 1]), 80.0)  # planar root: along +-x
    np.testing.assert_array_equal(schedule[:, 0, 2:], 0.0)
    end = env.control_dt * np.arange(1, 31)
    for world in range(2):
        before = end <= start[world]
        assert torch.equal(rows[before, world], quiet[before, world])
        after = end > start[world] + env.control_dt
        assert before.any() and after.any()
        assert (rows[after, world] - quiet[after, world]).abs().amax(dim=1).min() > 1e-4


@pytest.mark.parametrize("point", ["torso", "com"])
def test_a_push_acts_on_the_torso_or_on_every_body_by_its_mass(point):
    """F = (80, 0, 0) N: on the torso it is body_f[torso] alone, with a moment (x_torso - x_c) x F about the centre
    of mass; spread (``com``), body b gets m_b F / M, which sum to F with no moment about the centre of mass."""
    env = BipedEnv(1, "cpu", EnvConfig(terrain=SMALL, pushes=PushConfig(count=1, force=80.0, point=point)))
    env.reset()
    env.pushes.start.numpy()[:] = 0.0  # views on the CPU: the push is on from the episode's start
    env.pushes.vector.numpy()[:] = (80.0, 0.0, 0.0)
    body_f = wp.zeros(env.model.body_count, dtype=wp.spatial_vector, device="cpu")
    wp.launch(kernels.apply_pushes, 1, inputs=[env.tables, env.pushes, env.episodes, 0.0, body_f], device="cpu")
    force, torque = body_f.numpy()[:, :3], body_f.numpy()[:, 3:]
    mass = env.model.body_mass.numpy()
    body_q = env.state_0.body_q.numpy()
    centres = np.array([rotate(q[3:], c) + q[:3] for q, c in zip(body_q, env.model.body_com.numpy())])
    com = (mass[:, None] * centres).sum(0) / mass.sum()
    np.testing.assert_array_equal(torque, 0.0)
    np.testing.assert_allclose(force.sum(0), (80.0, 0.0, 0.0), rtol=1e-5)
    moment = np.cross(centres - com, force).sum(0)  # about the centre of mass [N m]
    if point == "com":
        np.testing.assert_allclose(force[:, 0], 80.0 * mass / mass.sum(), rtol=1e-5)
        np.testing.assert_allclose(moment, 0.0, atol=1e-4)
    else:
        torso = env.indices.torso_body[0]
        np.testing.assert_array_equal(np.delete(force, torso, axis=0), 0.0)
        assert moment[1] == pytest.approx(80.0 * (centres[torso, 2] - com[2]), rel=1e-5) and moment[1] > 10.0
    with pytest.raises(ValueError, match="pushes point='pelvis'"):
        PushConfig(point="pelvis")


def test_push_levels_rise_after_a_time_limit_fall_after_a_fall_and_stay_in_0_1():
    """advance_curriculum_levels against its closed form: ±step, clamped to [0, 1], unchanged while the episode runs."""
    level = wp.array([0.0, 0.5, 0.9, 0.1, 0.5], dtype=float, device="cpu")
    terminated = wp.array([False, False, False, True, True], dtype=wp.bool, device="cpu")
    truncated = wp.array([True, False, True, False, False], dtype=wp.bool, device="cpu")
    wp.launch(kernels.advance_curriculum_levels, 5, inputs=[terminated, truncated, 0.25, level], device="cpu")
    np.testing.assert_allclose(level.numpy(), [0.25, 0.5, 1.0, 0.0, 0.25])


def push_curriculum(worlds: int, per_push: int) -> kernels.Pushes:
    """Two pushes at 2 and 6 s, 0.2 s long, fall window 1 s, curriculum step 0.25, control step 0.02 s."""
    pushes = kernels.Pushes()
    pushes.count, pushes.duration, pushes.fall_window = 2, 0.2, 1.0
    pushes.curriculum_step, pushes.per_push, pushes.control_dt = 0.25, per_push, 0.02
    pushes.start = wp.array([[2.0, 6.0]] * worlds, dtype=float, device="cpu")
    return pushes


def test_push_levels_fall_only_after_a_fall_during_or_soon_after_a_push():
    """advance_push_levels (per_push 0) against its closed form (pushes at 2 and 6 s, 0.2 s long, fall_window 1 s):
    +step after the time limit; -step after a fall during a push or within the window after it (t in [2, 3.2] or
    [6, 7.2]); unchanged after a fall before the first push or past the window, and while the episode runs."""
    from warpbiped.kernels.world_state import Episodes

    times = [10.0, 2.1, 3.15, 6.5, 1.5, 3.3, 8.0, 5.0]
    terminated = [False, True, True, True, True, True, True, False]
    worlds = len(times)
    pushes = kernels.Pushes()
    pushes = push_curriculum(worlds, per_push=0)
    pushes.level = wp.full(worlds, 0.5, dtype=float, device="cpu")
    episodes = Episodes()
    episodes.time = wp.array(times, dtype=float, device="cpu")
    truncated = [True] + [False] * (worlds - 1)
    inputs = [wp.array(terminated, dtype=wp.bool), wp.array(truncated, dtype=wp.bool), episodes, pushes]
    wp.launch(kernels.advance_push_levels, worlds, inputs=inputs, device="cpu")
    np.testing.assert_allclose(pushes.level.numpy(), [0.75, 0.25, 0.25, 0.25, 0.5, 0.5, 0.5, 0.5])
    with pytest.raises(ValueError, match="fall_window=-1"):
        PushConfig(count=1, curriculum_step=0.25, fall_window=-1.0)


def test_push_levels_per_push_rise_after_each_survived_push_and_fall_after_a_push_fall():
    """advance_push_levels (per_push 1) against its closed form (pushes at 2 and 6 s, 0.2 s long, fall_window 1 s, so
    windows [2, 3.2] and [6, 7.2]; control steps of 0.02 s ending at t): +step in the step a window ends with the
    robot up (t = 3.21, 7.21; not t = 3.19 or 3.25); at the time limit, +step for each push begun and not yet
    through its window (t = 6.5: one; t = 10, both through: none); -step once after a fall in a window (t = 2.1,
    3.15); unchanged after a fall outside every window (t = 1.5, 5.0, and 3.21: no rise for the window that step
    ends); clamped to [0, 1]."""
    from warpbiped.kernels.world_state import Episodes

    cases = [  # (t [s], fell, time limit, level before, level after)
        (3.21, False, False, 0.5, 0.75),
        (7.21, False, False, 0.9, 1.0),
        (3.19, False, False, 0.5, 0.5),
        (3.25, False, False, 0.5, 0.5),
        (6.5, False, True, 0.5, 0.75),
        (10.0, False, True, 0.5, 0.5),
        (2.1, True, False, 0.5, 0.25),
        (3.15, True, False, 0.1, 0.0),
        (3.21, True, False, 0.5, 0.5),
        (1.5, True, False, 0.5, 0.5),
        (5.0, True, False, 0.5, 0.5),
    ]
    worlds = len(cases)
    t, fell, limit, before, after = zip(*cases)
    pushes = push_curriculum(worlds, per_push=1)
    pushes.level = wp.array(before, dtype=float, device="cpu")
    episodes = Episodes()
    episodes.time = wp.array(t, dtype=float, device="cpu")
    inputs = [wp.array(fell, dtype=wp.bool), wp.array(limit, dtype=wp.bool), episodes, pushes]
    wp.launch(kernels.advance_push_levels, worlds, inputs=inputs, device="cpu")
    np.testing.assert_allclose(pushes.level.numpy(), after, atol=1e-6)
    with pytest.raises(ValueError, match="curriculum_unit='pushes'"):
        PushConfig(count=1, curriculum_step=0.25, curriculum_unit="pushes")


@pytest.mark.parametrize("unit, count, step", [("episode", 1, 0.5), ("push", 2, 0.25)])
def test_the_push_curriculum_scales_each_worlds_pushes_and_evaluations_push_in_full(unit, count, step):
    """Episodes of 0.2 s that reach their time limit raise the level by 0.5: once by 0.5 per episode, or by 0.25
    for each of two pushes (the second's window still open at the limit)."""
    pushes = PushConfig(
        count=count, force=80.0, duration=0.05, earliest=0.1, curriculum_step=step, curriculum_unit=unit
    )
    config = EnvConfig(terrain=SMALL, gait="stand", episode_seconds=0.2, pushes=pushes, seed=3)
    env = BipedEnv(2, "cpu", config)
    env.reset()
    levels, forces = [], []
    for _ in range(3):  # three episodes of 10 control steps, each reaching its time limit
        levels.append(env.pushes.level.numpy().copy())
        forces.append(np.abs(env.push_schedule()[:, 0, 1]))
        for _ in range(10):
            _, _, terminated, truncated, info = env.step(torch.zeros(2, 7))
        assert truncated.all() and not terminated.any()
        np.testing.assert_allclose(info["push_level"].numpy(), np.minimum(levels[-1] + 0.5, 1.0))
    np.testing.assert_allclose(levels, [[0.0, 0.0], [0.5, 0.5], [1.0, 1.0]])
    np.testing.assert_allclose(forces, [[0.0, 0.0], [40.0, 40.0], [80.0, 80.0]], rtol=1e-6)
    full = BipedEnv(2, "cpu", config.for_evaluation())
    full.reset()
    assert config.for_evaluation().pushes.curriculum_step == 0.0
    np.testing.assert_allclose(full.pushes.level.numpy(), 1.0)
    np.testing.assert_allclose(np.abs(full.push_schedule()[:, 0, 1]), 80.0)


def test_a_resumed_run_keeps_the_push_levels_of_its_checkpoint(tmp_path, one_torch_thread):
    """Run 1 checkpoints its env's push levels at its end; run 2, a fresh env resumed from that checkpoint (with no
    step left to take), holds those levels and pushes with them, not from 0."""
    from warpbiped.train import ppo
    from warpbiped.train.checkpoint import load_checkpoint
    from warpbiped.train.config import LoopConfig

    pushes = PushConfig(count=1, force=80.0, duration=0.05, earliest=0.1, curriculum_step=0.25)
    config = EnvConfig(terrain=SMALL, episode_seconds=1.0, pushes=pushes, assist=AssistConfig(enabled=True), seed=3)
    algo = ppo.configure("ppo", "cpu", 2)
    first = BipedEnv(2, "cpu", config)
    first.load_curriculum_state({"push_level": torch.tensor([0.5, 1.0])})
    loop = LoopConfig(total_transitions=2 * algo.num_steps_per_env, log_every=1)
    ppo.train(first, algo, tmp_path, loop, env_config=config, progress=False)
    (path,) = sorted((tmp_path / "checkpoints").glob("checkpoint_*.pt"))
    saved = load_checkpoint(path)["env_curriculum"]["push_level"].numpy()
    np.testing.assert_array_equal(saved, first.pushes.level.numpy())
    assert saved.max() > 0.0  # not the fresh env's levels

    second = BipedEnv(2, "cpu", config)
    ppo.train(second, algo, tmp_path, loop, resume=True, env_config=config, progress=False)
    np.testing.assert_array_equal(second.pushes.level.numpy(), saved)
    np.testing.assert_allclose(np.abs(second.push_schedule()[:, 0, 1]), 80.0 * saved, rtol=1e-6)
    with pytest.raises(ValueError, match=r"push_level of shape \(3,\) does not fit 2 worlds"):
        second.load_curriculum_state({"push_level": torch.zeros(3)})
    played = controller_env_config("policy", str(path))  # what eval, video and play run: no curriculum, no aid
    assert played.pushes.curriculum_step == 0.0 and not played.assist.enabled and played.pushes.count == 1
