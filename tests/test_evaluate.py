"""`warpbiped eval`: the metrics file, the episode table, the plots, randomised episodes, the metrics arithmetic."""

import csv
import json

import numpy as np
import pytest

from warpbiped.cli import main
from warpbiped.evaluate import Recording, metrics, slip_summary, stance_slips
from warpbiped.robot import RobotConfig

SHORT = ["eval", "--controller", "reference", "--episodes", "2", "--seconds", "0.25", "--device", "cpu"]


def episodes(out):
    with open(out / "episodes.csv") as file:
        return list(csv.DictReader(file))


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
    rows = episodes(out)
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
    table = capsys.readouterr().out.splitlines()
    assert table[0].split()[:2] == ["soil", "episodes"] and table[1].split()[:2] == ["rigid", "2"]
    rows = episodes(out)
    assert rows[0]["distance_m"] == rows[1]["distance_m"] and rows[0]["gait_offset_s"] == "0.0"


def test_eval_bad_input_exits_2(capsys):
    assert main(["eval", "--controller", "policy", "--episodes", "1", "--device", "cpu"]) == 2
    assert "--checkpoint" in capsys.readouterr().err
    assert main(SHORT + ["--reset-noise", "-0.1"]) == 2
    assert "--reset-noise=-0.1" in capsys.readouterr().err
    assert main(SHORT + ["--soil", "soft", "mud"]) == 2
    assert "mud" in capsys.readouterr().err


def test_metrics_arithmetic():
    """Two worlds, 4 steps of 0.5 s: world 1 falls after 2 steps; hand-computed numbers."""
    dt = 0.5
    alive = np.array([[1, 1], [1, 1], [1, 0], [1, 0]], dtype=bool)
    distance = np.array([[0.1, 0.2], [0.2, 0.3], [0.3, 0.0], [0.4, 0.0]])
    power = np.full((4, 2), 10.0)
    pushes = np.array([[[1.5, 50.0, 0, 0]], [[1.5, -50.0, 0, 0]]])  # world 1 fell at 1 s, before its push
    rec = Recording(
        time_s=dt * np.arange(1, 5),
        distance_m=distance,
        foot_force_n=np.ones((4, 2, 2)),
        sole_depth_m=np.full((4, 2, 2), 0.05),
        foot_xy_m=np.zeros((4, 2, 2, 2)),
        power_w=power,
        alive=alive,
        fell=np.array([False, True]),
        snapshots=[],
        pushes=pushes,
        gait_offset_s=np.zeros(2),
    )
    m = metrics(rec, RobotConfig(), success_distance=0.35)
    d = m["distance_m"]
    assert (d["mean"], d["median"], d["min"], d["max"]) == pytest.approx((0.35, 0.35, 0.3, 0.4))
    assert d["std"] == pytest.approx(0.05) and d["p10"] == pytest.approx(0.3 + 0.1 * 0.1)
    assert m["success_rate"] == 0.5 and m["fall_rate"] == 0.5 and m["fall_x_m"] == pytest.approx([0.3])
    assert m["pushes"] == 1
    assert m["mean_forward_speed_m_s"] == pytest.approx((0.4 / 2.0 + 0.3 / 1.0) / 2)
    weight = 17.5 * 9.81
    assert m["cost_of_transport"] == pytest.approx((20.0 + 10.0) / (weight * (0.4 + 0.3)))


def test_stance_slips_measure_each_completed_stance():
    """Two stances of the left foot (5 mm and 0 mm of slip), one unfinished stance of the right foot."""
    steps, weight = 8, 100.0
    force = np.zeros((steps, 1, 2))
    force[1:4, 0, 0] = force[5:7, 0, 0] = 50.0  # left: stances at steps 1-3 and 5-6
    force[6:, 0, 1] = 50.0  # right: still standing at the end
    xy = np.zeros((steps, 1, 2, 2))
    xy[2:, 0, 0, 0] = 0.002
    xy[3:, 0, 0, 0] = 0.005
    rec = Recording(
        time_s=0.02 * np.arange(1, steps + 1),
        distance_m=np.zeros((steps, 1)),
        foot_force_n=force,
        sole_depth_m=np.zeros((steps, 1, 2)),
        foot_xy_m=xy,
        power_w=np.zeros((steps, 1)),
        alive=np.ones((steps, 1), bool),
        fell=np.zeros(1, bool),
        snapshots=[],
        pushes=np.zeros((1, 0, 4)),
        gait_offset_s=np.zeros(1),
    )
    np.testing.assert_allclose(stance_slips(rec, weight), [0.005, 0.0], atol=1e-9)
    assert slip_summary(1e3 * stance_slips(rec, weight))["stances"] == 2
