"""`warpbiped eval`: the metrics file, the plots, and the metrics arithmetic."""

import json

import numpy as np
import pytest

from warpbiped.cli import main
from warpbiped.evaluate import Recording, metrics
from warpbiped.robot import RobotConfig


def test_eval_reference_writes_metrics_and_plots(tmp_path, capsys):
    out = tmp_path / "eval"
    assert main(["eval", "--controller", "reference", "--soil", "soft", "--episodes", "2", "--seconds", "1", "--device", "cpu", "--out", str(out)]) == 0
    result = json.loads((out / "metrics.json").read_text())
    for key in ("distance_m", "fall_rate", "mean_forward_speed_m_s", "cost_of_transport", "sinkage_m", "peak_foot_force_n"):
        assert key in result
    assert result["episodes"] == 2 and 0.0 <= result["fall_rate"] <= 1.0
    assert result["sinkage_m"]["peak"] > 0.03  # soft soil: the soles sink centimetres
    assert result["peak_foot_force_n"]["left"] > 0.3 * RobotConfig().total_mass * 9.81
    for name in ("foot_forces.png", "sinkage.png", "snapshots.png"):
        assert (out / name).stat().st_size > 10_000
    assert "fall rate" in capsys.readouterr().out


def test_eval_policy_needs_a_checkpoint(capsys):
    assert main(["eval", "--controller", "policy", "--episodes", "1", "--device", "cpu"]) == 2
    assert "--checkpoint" in capsys.readouterr().err


def test_metrics_arithmetic():
    """Two worlds, 4 steps of 0.5 s: world 1 falls after 2 steps; hand-computed numbers."""
    dt = 0.5
    alive = np.array([[1, 1], [1, 1], [1, 0], [1, 0]], dtype=bool)
    distance = np.array([[0.1, 0.2], [0.2, 0.3], [0.3, 0.0], [0.4, 0.0]])
    power = np.full((4, 2), 10.0)
    rec = Recording(
        time_s=dt * np.arange(1, 5), distance_m=distance, foot_force_n=np.ones((4, 2, 2)),
        sole_depth_m=np.full((4, 2, 2), 0.05), power_w=power, alive=alive, fell=np.array([False, True]), snapshots=[],
    )
    m = metrics(rec, RobotConfig())
    assert m["distance_m"] == {"mean": pytest.approx(0.35), "median": pytest.approx(0.35), "min": pytest.approx(0.3)}
    assert m["fall_rate"] == 0.5
    assert m["mean_forward_speed_m_s"] == pytest.approx((0.4 / 2.0 + 0.3 / 1.0) / 2)
    weight = 17.5 * 9.81
    assert m["cost_of_transport"] == pytest.approx((20.0 + 10.0) / (weight * (0.4 + 0.3)))
