"""`warpbiped eval`: the metrics file, the episode table, the plots, randomised episodes, the metrics arithmetic."""

import csv
import dataclasses
import json
import re
from types import SimpleNamespace

import numpy as np
import pytest

from warpbiped.cli import build_parser, main
from warpbiped.cli.eval import evaluated_env
from warpbiped.env import BipedEnv, EnvConfig, PushConfig
from warpbiped.frontends.evaluate import (
    STANCE_WEIGHT_SHARE,
    Recording,
    episode_distances,
    episode_gait,
    episode_rows,
    feet_loaded,
    format_table,
    metrics,
    record,
    reference_env_config,
    stance_slips,
    stance_summary,
    stance_turns,
    steps_taken,
    write_report,
    zero_policy,
)
from warpbiped.robot import JOINT_NAMES, ActuatorConfig, RobotConfig
from warpbiped.soil.ground import GroundConfig

SHORT = ["eval", "--controller", "reference", "--episodes", "2", "--seconds", "0.25", "--device", "cpu"]


def episodes(out):
    with open(out / "episodes.csv") as file:
        return list(csv.DictReader(file))


def refuse(constant):
    """``parse_constant`` of a strict JSON read: NaN and Infinity fail."""
    raise AssertionError(f"{constant} in metrics.json")


@pytest.fixture(scope="module")
def seeded_run(tmp_path_factory):
    """Two soils in one call, two randomised episodes each, one push (logged) per episode."""
    out = tmp_path_factory.mktemp("eval") / "seed3"
    args = SHORT + ["--soil", "soft", "rigid", "--seed", "3", "--push", "1", "--push-earliest", "0.1"]
    args += ["--out", str(out)]
    assert main(args) == 0
    return out, args


def test_eval_writes_metrics_episodes_and_plots_per_soil(seeded_run):
    out, _ = seeded_run
    result = json.loads((out / "metrics.json").read_text())
    assert result["episodes"] == 2 and result["seed"] == 3 and result["random_phase"] is True
    assert sorted(result["soils"]) == ["rigid", "soft"]
    soft = result["soils"]["soft"]
    for key in ("distance_m", "success_rate", "fall_rate", "fall_x_m", "mean_forward_speed_m_s", "cost_of_transport"):
        assert key in soft
    assert set(soft["distance_m"]) == {"mean", "std", "p10", "median", "min", "max"}
    assert soft["sinkage_m"]["peak"] > 0.03  # soft soil: the soles sink centimetres
    assert soft["peak_foot_force_n"]["left"] > 0.3 * RobotConfig().total_mass * 9.81
    assert result["soils"]["rigid"]["sinkage_m"]["peak"] < 0.01
    for soil in ("soft", "rigid"):  # the reference walks: feet in stance (soil force / rigid contact), joints busy
        gait = result["soils"][soil]["gait"]
        assert gait["duty_factor"]["left"]["median"] > 0.2 and 0.0 <= gait["flight_share"]["max"] < 0.5
        assert gait["power_mean_w"]["median"] > 1.0 and 0.0 <= gait["envelope_share"]["max"] <= 1.0
        assert gait["joints"]["left_knee"]["speed_peak_share"]["median"] > 0.0
        assert gait["tracking_rms_m_s"]["median"] is None  # no command observed, none asked for: nothing tracked
    assert result["soils"]["rigid"]["nonfinite_resets"] == 0
    json.loads((out / "metrics.json").read_text(), parse_constant=refuse)
    rows = episodes(out)
    assert {"speed_m_s", "froude", "duty_factor_left", "left_knee_speed_peak_rad_s", "nonfinite"} <= set(rows[0])
    assert [(r["soil"], r["world"]) for r in rows] == [("soft", "0"), ("soft", "1"), ("rigid", "0"), ("rigid", "1")]
    assert float(rows[0]["k_phi"]) == 0.2e6 and rows[2]["k_phi"] == ""
    for row in rows:  # one push of 50 N along +-x, logged with its start time, once it began
        if row["pushes"] == "1":
            assert 0.1 <= float(row["push_times_s"]) < float(row["duration_s"])
            assert abs(float(row["push_forces_n"].split()[0])) == 50.0
    assert sum(r["pushes"] == "1" for r in rows) == soft["pushes"] + result["soils"]["rigid"]["pushes"] > 0
    for soil in ("soft", "rigid"):
        for name in ("foot_forces.png", "sinkage.png", "distances.png", "snapshots.png"):
            assert (out / soil / name).stat().st_size > 10_000


def test_eval_episodes_differ_under_noise_and_repeat_under_the_same_seed(seeded_run, tmp_path):
    out, args = seeded_run
    first = episodes(out)
    assert first[0]["distance_m"] != first[1]["distance_m"]  # noise, phase and pushes differ per world
    assert first[0]["gait_offset_s"] != first[1]["gait_offset_s"]
    again = tmp_path / "again"
    assert main(args[:-1] + [str(again)]) == 0
    assert episodes(again) == first
    other = tmp_path / "other"
    assert main([a if a != "3" else "4" for a in args[:-1]] + [str(other)]) == 0
    assert [r["distance_m"] for r in episodes(other)] != [r["distance_m"] for r in first]


def test_eval_without_noise_repeats_one_episode(tmp_path, capsys):
    out = tmp_path / "quiet"
    assert main(SHORT + ["--soil", "rigid", "--reset-noise", "0", "--fixed-phase", "--out", str(out)]) == 0
    printed = capsys.readouterr()
    table = printed.out.splitlines()
    assert table[0].split()[:2] == ["condition", "episodes"] and table[1].split()[:2] == ["rigid", "2"]
    assert re.search(r"^\[1/1\] rigid: 2 episodes of 0.25 s in \d+\.\d s, fall rate [01]\.\d\d$", printed.err, re.M)
    rows = episodes(out)
    assert rows[0]["distance_m"] == rows[1]["distance_m"] and rows[0]["gait_offset_s"] == "0.0"


def test_eval_flags_are_shorthands_of_set_and_start_from_the_defaults():
    """Each randomisation flag gives the env --set gives; a checkpoint's own noise and pushes are not kept."""
    parser = build_parser("eval")
    flags = ["--seed", "3", "--reset-noise", "0.1", "--fixed-phase", "--push", "2", "--push-force", "20"]
    flags += ["--push-point", "com"]
    sets = ["env.seed=3", "env.reset_noise_rad=0.1", "env.reset_noise_rad_s=1.0", "env.random_phase=false"]
    sets += ["env.pushes.count=2", "env.pushes.force=20", "env.pushes.point=com"]
    trained = EnvConfig(seed=7, reset_noise_rad=0.3, reset_noise_rad_s=0.0, pushes=PushConfig(count=5, force=9.0))
    given = evaluated_env(parser.parse_args(["eval", *flags]), trained)
    assert given == evaluated_env(parser.parse_args(["eval", *(f"--set={a}" for a in sets)]), trained)
    assert (given.seed, given.reset_noise_rad, given.reset_noise_rad_s, given.random_phase) == (3, 0.1, 1.0, False)
    assert given.pushes == PushConfig(count=2, force=20.0, point="com")
    plain = evaluated_env(parser.parse_args(["eval", "--seconds", "7"]), trained)
    default = EnvConfig()
    assert (plain.seed, plain.reset_noise_rad, plain.reset_noise_rad_s) == (0, default.reset_noise_rad, 0.5)
    assert (plain.pushes, plain.random_phase, plain.episode_seconds) == (PushConfig(), True, 7.0)
    with pytest.raises(ValueError, match="--push-earliest"):
        evaluated_env(parser.parse_args(["eval", "--push", "1", "--push-earliest", "30"]), trained)


def test_eval_bad_input_exits_2(capsys):
    assert main(["eval", "--controller", "policy", "--episodes", "1", "--device", "cpu"]) == 2
    assert "--checkpoint" in capsys.readouterr().err
    assert main(SHORT + ["--reset-noise", "-0.1"]) == 2
    assert "--reset-noise=-0.1" in capsys.readouterr().err
    assert main(SHORT + ["--push", "1", "--push-point", "pelvis"]) == 2
    assert "point='pelvis'" in capsys.readouterr().err
    assert main(SHORT + ["--soil", "soft", "mud"]) == 2
    assert "mud" in capsys.readouterr().err


def test_eval_checks_every_condition_before_it_runs_one(tmp_path, capsys):
    """The reference gait's rates at the fastest command are checked with the other conditions' settings, before
    the first condition's episodes: a command whose gait outruns the motors ends the call at once, nothing
    written."""
    out = tmp_path / "out"
    args = SHORT + ["--command", "0.5", "3.0", "--set", "env.gait_config.follows_command=true", "--out", str(out)]
    assert main(args) == 2
    err = capsys.readouterr().err
    assert "at the command 3 m/s" in err and "omega_0" in err
    assert not out.exists() or not any(out.iterdir())


def synthetic(steps: int, worlds: int, dt: float = 0.5, **fields) -> Recording:
    """A Recording of ``steps`` control steps of ``dt`` in ``worlds`` worlds: all alive, nothing loaded, nothing
    moving, then ``fields``."""
    joints = len(JOINT_NAMES)
    values = dict(
        time_s=dt * np.arange(1, steps + 1),
        distance_m=np.zeros((steps, worlds)),
        foot_force_n=np.zeros((steps, worlds, 2)),
        sole_depth_m=np.zeros((steps, worlds, 2)),
        foot_loaded=np.zeros((steps, worlds, 2), bool),
        airborne_share=np.ones((steps, worlds)),
        foot_xy_m=np.zeros((steps, worlds, 2, 2)),
        foot_yaw_rad=np.zeros((steps, worlds, 2)),
        joint_power_w=np.zeros((steps, worlds, joints)),
        joint_speed_peak_rad_s=np.zeros((steps, worlds, joints)),
        envelope_share=np.zeros((steps, worlds)),
        action_bound_share=np.zeros((steps, worlds)),
        command_m_s=np.zeros((steps, worlds)),
        command_error_m_s=np.zeros((steps, worlds)),
        alive=np.ones((steps, worlds), bool),
        pelvis_roll_rad=np.zeros((steps, worlds)),
        pelvis_yaw_rad=np.zeros((steps, worlds)),
        pelvis_drift_m=np.zeros((steps, worlds)),
        fell=np.zeros(worlds, bool),
        nonfinite=np.zeros(worlds, bool),
        omega_0_rad_s=np.array(ActuatorConfig().no_load_speeds()),
        snapshots=[],
        pushes=np.zeros((worlds, 0, 4)),
        push_window_s=1.2,
        gait_offset_s=np.zeros(worlds),
        grounds=[GroundConfig()] * worlds,
        joint_names=JOINT_NAMES,
        free_root=False,
    )
    return Recording(**(values | fields))


def strict_json(value) -> dict:
    """``value`` through strict JSON (no NaN, no Infinity) and back."""
    return json.loads(json.dumps(value, allow_nan=False))


def test_metrics_arithmetic():
    """Two worlds, 4 steps of 0.5 s: world 1 falls after 2 steps; hand-computed numbers."""
    alive = np.array([[1, 1], [1, 1], [1, 0], [1, 0]], dtype=bool)
    distance = np.array([[0.1, 0.2], [0.2, 0.3], [0.3, 0.0], [0.4, 0.0]])
    power = np.zeros((4, 2, 7))
    power[..., 2] = 10.0  # the left knee's 10 W
    pushes = np.array([[[1.5, 50.0, 0, 0]], [[1.5, -50.0, 0, 0]]])  # world 1 fell at 1 s, before its push
    rec = synthetic(
        4,
        2,
        distance_m=distance,
        foot_force_n=np.ones((4, 2, 2)),
        sole_depth_m=np.full((4, 2, 2), 0.05),
        joint_power_w=power,
        alive=alive,
        fell=np.array([False, True]),
        pushes=pushes,
    )
    m = metrics(rec, RobotConfig(), success_distance=0.35)
    d = m["distance_m"]
    assert (d["mean"], d["median"], d["min"], d["max"]) == pytest.approx((0.35, 0.35, 0.3, 0.4))
    assert d["std"] == pytest.approx(0.05) and d["p10"] == pytest.approx(0.3 + 0.1 * 0.1)
    assert m["success_rate"] == 0.5 and m["fall_rate"] == 0.5 and m["fall_x_m"] == pytest.approx([0.3])
    assert m["pushes"] == 1 and m["nonfinite_resets"] == 0
    assert m["mean_forward_speed_m_s"] == pytest.approx((0.4 / 2.0 + 0.3 / 1.0) / 2)
    weight = 17.5 * 9.81
    assert m["cost_of_transport"] == pytest.approx((20.0 + 10.0) / (weight * (0.4 + 0.3)))
    gait = m["gait"]  # per episode: 10 W at 0.2 m/s and at 0.3 m/s
    assert gait["cost_of_transport"]["mean"] == pytest.approx((10 / (weight * 0.2) + 10 / (weight * 0.3)) / 2)
    assert gait["joints"]["left_knee"]["power_mean_w"]["median"] == 10.0
    assert gait["joints"]["right_knee"]["power_peak_w"]["max"] == 0.0


def test_push_outcomes_give_each_fall_to_the_push_whose_window_holds_it():
    """Four worlds of 10 s (steps of 0.5 s), pushes' windows 1.2 s; hand-counted outcomes per direction. World 2's
    fall is in no window: its last push before it, sideways, came through and fell it later."""
    alive = np.ones((20, 4), dtype=bool)
    alive[9:, 1] = False  # world 1 falls at 4.5 s: 0.5 s into its backward push at 4 s
    alive[13:, 2] = False  # world 2 falls at 6.5 s, 3.5 s after its sideways push: no push's fall
    pushes = np.array(
        [
            [[2.0, 80.0, 10.0, 0.0], [9.5, -80.0, 0.0, 0.0]],  # forwards, came through; backwards, cut by the end
            [[1.0, 70.0, 0.0, 0.0], [4.0, -80.0, 5.0, 0.0]],  # forwards, came through; backwards, fell it
            [[3.0, 20.0, -60.0, 0.0], [8.0, -80.0, 0.0, 0.0]],  # sideways, came through; backwards, after the fall
            [[5.0, -50.0, 50.0, 0.0], [5.5, 10.0, 40.0, 0.0]],  # backwards (on the diagonal), sideways: both through
        ]
    )
    rec = synthetic(20, 4, alive=alive, fell=np.array([False, True, True, False]), pushes=pushes)
    m = metrics(rec, RobotConfig())
    assert m["pushes"] == 7
    assert m["push_outcomes"] == {
        "forwards": {"pushes": 2, "fell": 0, "came_through": 2, "fell_later": 0},
        "backwards": {"pushes": 3, "fell": 1, "came_through": 1, "fell_later": 0},
        "sideways": {"pushes": 2, "fell": 0, "came_through": 2, "fell_later": 1},
    }
    table = format_table({"soft": m})
    assert "pushes: fell / came through (of), fell later" in table
    assert "1 / 1 (3), 0" in table and "0 / 2 (2), 1" in table
    assert "pushes:" not in format_table({"soft": metrics(synthetic(4, 1), RobotConfig())})


def test_feet_loaded_by_soil_force_or_on_rigid_ground_by_sole_height():
    weight = 100.0  # stance above 20 N on soil; below 5 mm of sole height on rigid ground
    force = np.array([19.0, 21.0, 0.0])
    height = np.array([0.0, 0.01, 0.004])
    np.testing.assert_array_equal(feet_loaded(force, height, weight, rigid=False), [False, True, False])
    np.testing.assert_array_equal(feet_loaded(force, height, weight, rigid=True), [True, False, True])
    assert STANCE_WEIGHT_SHARE == 0.2


def test_gait_measures_of_a_known_walk():
    """One world, 10 steps of 0.1 s, 1 m: left stance steps 0-3, flight 4-5 (both soles off the ground in half
    of step 4's physics steps and all of step 5's), right stance 6-9; the left knee
    reaches k rad/s at step k, the hip's power alternates 0 / 20 W, 30 % of the torques on the envelope."""
    steps, dt, weight = 10, 0.1, 100.0
    force = np.zeros((steps, 1, 2))
    force[:4, 0, 0] = force[6:, 0, 1] = 50.0
    speed = np.zeros((steps, 1, 7))
    speed[:, 0, 2] = np.arange(steps)
    power = np.zeros((steps, 1, 7))
    power[1::2, 0, 1] = 20.0
    airborne = np.zeros((steps, 1))
    airborne[4:6, 0] = (0.5, 1.0)
    rec = synthetic(
        steps,
        1,
        dt,
        distance_m=np.linspace(0.1, 1.0, steps)[:, None],
        foot_force_n=force,
        foot_loaded=feet_loaded(force, np.zeros_like(force), weight, rigid=False),
        airborne_share=airborne,
        joint_power_w=power,
        joint_speed_peak_rad_s=speed,
        envelope_share=np.full((steps, 1), 0.3),
        action_bound_share=np.linspace(0.0, 0.9, steps)[:, None],
    )
    robot = RobotConfig()
    gait = episode_gait(rec, robot)
    assert gait.speed_m_s[0] == pytest.approx(1.0)
    assert gait.froude[0] == pytest.approx(1.0 / (9.81 * 0.48)) and robot.standing_hip_height == pytest.approx(0.48)
    assert gait.flight_share[0] == pytest.approx(0.2) and gait.airborne_share[0] == pytest.approx(0.15)
    np.testing.assert_allclose(gait.duty_factor[0], [0.4, 0.4])
    assert gait.cadence_hz[0] == pytest.approx(1.0)  # one touchdown (the right foot's, at step 6) in 1 s
    assert gait.step_length_m[0] == pytest.approx(1.0)
    knee_omega_0 = ActuatorConfig().no_load_speeds()[2]
    assert gait.joint_speed_peak_rad_s[0, 2] == 9.0 and gait.joint_speed_p95_rad_s[0, 2] == pytest.approx(8.55)
    assert gait.speed_peak_share[0] == pytest.approx(9.0 / knee_omega_0)
    assert gait.speed_p95_share[0] == pytest.approx(8.55 / knee_omega_0)
    assert (gait.power_mean_w[0], gait.power_peak_w[0]) == pytest.approx((10.0, 20.0))
    assert gait.cost_of_transport[0] == pytest.approx(10.0 / (robot.weight * 1.0))
    assert gait.envelope_share[0] == pytest.approx(0.3) and gait.action_bound_share[0] == pytest.approx(0.45)
    assert gait.stance_slip_median_mm[0] == 0.0  # the left stance, unmoved (the right one is still on at the end)
    block = metrics(rec, robot)["gait"]
    assert block["flight_share"] == {"episodes": 1, "mean": 0.2, "p10": 0.2, "median": 0.2, "p90": 0.2, "max": 0.2}
    assert block["joints"]["left_knee"]["omega_0_rad_s"] == knee_omega_0


def test_a_zero_length_episode_and_a_standing_one_write_no_nan(tmp_path):
    """World 0 stands still for 4 steps; world 1's state turns non-finite at its first step (NaN readings)."""
    rec = synthetic(4, 2, sole_depth_m=np.full((4, 2, 2), 0.01))
    rec.alive[:, 1] = False
    rec.fell[1] = rec.nonfinite[1] = True
    for readings in (rec.joint_power_w, rec.joint_speed_peak_rad_s, rec.envelope_share, rec.foot_force_n):
        readings[0, 1] = np.nan
    m = strict_json(metrics(rec, RobotConfig()))
    assert m["nonfinite_resets"] == 1 and m["distance_m"]["max"] == 0.0 and m["fall_rate"] == 0.5
    gait = m["gait"]
    assert gait["speed_m_s"] == {"episodes": 1, "mean": 0.0, "p10": 0.0, "median": 0.0, "p90": 0.0, "max": 0.0}
    assert gait["cost_of_transport"]["episodes"] == 0 and gait["cost_of_transport"]["median"] is None
    assert gait["flight_share"]["episodes"] == 1 and gait["joints"]["torso"]["power_mean_w"]["episodes"] == 1
    assert m["cost_of_transport"] is None and m["mean_forward_speed_m_s"] == 0.0
    config = SimpleNamespace(soil="rigid", seed=0)
    env = SimpleNamespace(robot=RobotConfig(), soils=None, config=config, blocks=(config,), block_worlds=2)
    rows = episode_rows(rec, env)
    assert rows[1]["nonfinite"] is True and rows[1]["duration_s"] == 0.0
    assert rows[1]["speed_m_s"] == rows[1]["flight_share"] == rows[1]["left_knee_speed_peak_rad_s"] == ""
    assert rows[0]["froude"] == 0.0 and rows[0]["cost_of_transport"] == ""
    write_report(tmp_path, {"seed": 0}, {"rigid": metrics(rec, RobotConfig())}, rows)
    json.loads((tmp_path / "metrics.json").read_text(), parse_constant=refuse)
    text = (tmp_path / "episodes.csv").read_text().lower()
    assert "nan" not in text and "inf" not in text
    table = format_table({"rigid": m})
    assert "nan" not in table.lower() and "gait (medians)" in table


def test_steps_count_touchdowns_that_alternate_feet():
    """World 0: the left foot lands at step 1 and lifts at 4, the right one scuffs at 3 and lands at 5, the left
    lands again at 8: 3 steps (the scuff stands for the right foot's landing). World 1: both feet loaded
    throughout, no step. World 2: the right foot lands at steps 2 and 6, but its episode ends at step 4: one step."""
    loaded = np.zeros((10, 3, 2), bool)
    loaded[1:4, 0, 0] = loaded[8:, 0, 0] = True
    loaded[3, 0, 1] = loaded[5:7, 0, 1] = True
    loaded[:, 1] = True
    loaded[2:4, 2, 1] = loaded[6:, 2, 1] = True
    alive = np.ones((10, 3), bool)
    alive[4:, 2] = False
    rec = synthetic(10, 3, foot_loaded=loaded, alive=alive)
    np.testing.assert_array_equal(steps_taken(rec), [3, 0, 1])


def test_stance_slips_measure_each_completed_stance():
    """Two stances of the left foot (5 mm and 0 mm of slip), one unfinished stance of the right foot."""
    steps = 8
    loaded = np.zeros((steps, 1, 2), bool)
    loaded[1:4, 0, 0] = loaded[5:7, 0, 0] = True  # left: stances at steps 1-3 and 5-6
    loaded[6:, 0, 1] = True  # right: still standing at the end
    xy = np.zeros((steps, 1, 2, 2))
    xy[2:, 0, 0, 0] = 0.002
    xy[3:, 0, 0, 0] = 0.005
    rec = synthetic(steps, 1, 0.02, foot_loaded=loaded, foot_xy_m=xy)
    (slips,) = stance_slips(rec)
    np.testing.assert_allclose(slips, [0.005, 0.0], atol=1e-9)
    assert stance_summary(1e3 * slips)["stances"] == 2
    assert episode_gait(rec, RobotConfig()).stance_slip_median_mm[0] == pytest.approx(2.5)


def test_stance_turns_measure_each_completed_stance_across_the_wrap():
    """The left sole turns 0.3 rad in its first stance (from 3.0 rad, across +-pi) and 0 in its second; the
    right sole's turn in its unfinished stance is not counted."""
    steps = 8
    loaded = np.zeros((steps, 1, 2), bool)
    loaded[1:4, 0, 0] = loaded[5:7, 0, 0] = True
    loaded[6:, 0, 1] = True
    yaw = np.zeros((steps, 1, 2))
    yaw[:, 0, 0] = 3.0
    yaw[3:, 0, 0] = 3.3 - 2.0 * np.pi  # 0.3 rad on, wrapped
    yaw[7, 0, 1] = 1.0
    rec = synthetic(steps, 1, 0.02, foot_loaded=loaded, foot_yaw_rad=yaw)
    (turns,) = stance_turns(rec)
    np.testing.assert_allclose(turns, [0.3, 0.0], atol=1e-9)
    assert stance_summary(np.degrees(turns))["median"] == pytest.approx(np.degrees(0.15))
    assert episode_gait(rec, RobotConfig()).stance_turn_median_deg[0] == pytest.approx(np.degrees(0.15))


def test_record_ends_a_blown_up_world_at_its_last_finite_step(monkeypatch):
    """World 1 is reported non-finite (NaN distance and power) at the third control step of rigid-ground walking."""
    env = BipedEnv(2, "cpu", reference_env_config(EnvConfig(soil="rigid", episode_seconds=0.1)))
    step, calls = env.step, []

    def blow_up_world_1(actions):
        obs, reward, terminated, truncated, info = step(actions)
        calls.append(actions)
        if len(calls) == 3:
            info["nonfinite"][1] = terminated[1] = True
            info["episode_distance_m"][1] = info["joint_power_w"][1, 0] = float("nan")
        return obs, reward, terminated, truncated, info

    monkeypatch.setattr(env, "step", blow_up_world_1)
    rec = record(env, zero_policy(env), 0.1)
    assert rec.alive[:, 1].tolist() == [True, True] + [False] * (len(rec.alive) - 2)
    assert rec.nonfinite.tolist() == [False, True] and rec.fell.tolist() == [False, True]
    m = strict_json(metrics(rec, env.robot))
    assert m["nonfinite_resets"] == 1 and m["gait"]["power_mean_w"]["episodes"] == 2
    distance, duration = episode_distances(rec)
    assert distance[1] == rec.distance_m[1, 1] and np.isfinite(distance).all() and duration[1] == 2 * env.control_dt
    assert [row["nonfinite"] for row in episode_rows(rec, env)] == [False, True]


def test_eval_batch_runs_each_condition_in_its_block_as_alone(tmp_path, capsys):
    """``--batch``: soft and mid soil in one env of two blocks walk as they do each in its own env (without reset
    noise or a random phase every episode of a condition is the same, so only float rounding may differ), and
    each block's rows name its soil, its soil's k_phi and worlds counted from the block's first."""
    args = SHORT + ["--soil", "soft", "mid", "--seconds", "0.5", "--reset-noise", "0", "--fixed-phase"]
    assert main(args + ["--out", str(tmp_path / "alone")]) == 0
    assert main(args + ["--batch", "--out", str(tmp_path / "batch")]) == 0
    assert "2 conditions x 2 episodes at once in" in capsys.readouterr().err
    alone, batch = episodes(tmp_path / "alone"), episodes(tmp_path / "batch")
    assert [(r["soil"], r["world"], r["k_phi"]) for r in batch] == [(r["soil"], r["world"], r["k_phi"]) for r in alone]
    assert [r["k_phi"] for r in batch] == ["200000.0", "200000.0", "2000000.0", "2000000.0"]
    for a, b in zip(alone, batch):
        assert float(b["distance_m"]) == pytest.approx(float(a["distance_m"]), rel=0.01)
    soft, mid = (float(batch[i]["sinkage_peak_m"]) for i in (0, 2))
    assert soft > 2.0 * mid  # the blocks are on their own soils


@pytest.mark.parametrize(
    "extra, match",
    [
        (["--soil", "soft", "rigid"], "rigid ground takes one env to itself"),
        (["--video", "x.gif"], "--batch runs the conditions together"),
    ],
)
def test_eval_batch_bad_combinations_exit_2(extra, match, tmp_path, capsys):
    assert main(SHORT + ["--batch", *extra, "--out", str(tmp_path / "out")]) == 2
    assert match in capsys.readouterr().err


def test_blocks_may_differ_only_in_soil_ground_and_command():
    base = EnvConfig(soil="soft")
    other = dataclasses.replace(base, physics_dt=0.0005)
    with pytest.raises(ValueError, match=r"block 1 differs in physics_dt"):
        BipedEnv(2, "cpu", base, blocks=(base, other))
    with pytest.raises(ValueError, match="block 1 is on rigid ground"):
        BipedEnv(2, "cpu", base, blocks=(base, dataclasses.replace(base, soil="rigid")))
    with pytest.raises(ValueError, match="num_worlds=3 does not split into 2 equal blocks"):
        BipedEnv(3, "cpu", base, blocks=(base, base))
