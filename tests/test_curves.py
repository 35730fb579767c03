"""Learning curves over seeds: evaluation or training rows held on a grid, the seeds' band, the CLI's plot and its
errors."""

import json

import numpy as np
import pytest

from warpbiped.cli import main
from warpbiped.train.curves import (
    band_limits,
    chained_curve,
    on_grid,
    parse_target,
    run_curve,
    seed_band,
    stack_runs,
    time_to_target,
)


def write_run(folder, evals):
    folder.mkdir()
    rows = [{"row": "train", "wall_s": 0.5, "env_step": 50, "episode_length": 7.0}]
    rows += [{"row": "eval", "wall_s": t, "env_step": 100 * t, "eval/success_rate": v} for t, v in evals]
    (folder / "metrics.jsonl").write_text("".join(json.dumps(row) + "\n" for row in rows))
    return folder


def test_curve_is_held_at_its_latest_evaluation(tmp_path):
    wall, value = run_curve(write_run(tmp_path / "a", [(1.0, 0.0), (3.0, 0.5), (5.0, 1.0)]) / "metrics.jsonl")
    np.testing.assert_array_equal(wall, [1.0, 3.0, 5.0])
    held = on_grid(wall, value, np.array([0.0, 1.0, 2.9, 3.0, 4.0, 6.0]))
    np.testing.assert_array_equal(held, [np.nan, 0.0, 0.0, 0.5, 0.5, 1.0])


def test_curve_of_a_training_column_reads_the_training_rows(tmp_path):
    steps, value = run_curve(write_run(tmp_path / "a", [(1.0, 0.0)]) / "metrics.jsonl", "episode_length", "env_step")
    np.testing.assert_array_equal(steps, [50.0])
    np.testing.assert_array_equal(value, [7.0])
    with pytest.raises(ValueError, match="no train row with 'tracking_error_m_s'"):
        run_curve(tmp_path / "a" / "metrics.jsonl", "tracking_error_m_s")


def test_curve_against_env_steps_reads_their_column(tmp_path):
    steps, value = run_curve(write_run(tmp_path / "a", [(1.0, 0.0), (3.0, 0.5)]) / "metrics.jsonl", x="env_step")
    np.testing.assert_array_equal(steps, [100.0, 300.0])
    np.testing.assert_array_equal(value, [0.0, 0.5])


def test_chained_curve_draws_each_continuation_after_the_runs_before_it(tmp_path):
    first = write_run(tmp_path / "a", [(1.0, 0.0), (3.0, 0.5)]) / "metrics.jsonl"
    second = write_run(tmp_path / "b", [(2.0, 1.0)]) / "metrics.jsonl"
    wall, value = chained_curve([first, second])
    np.testing.assert_array_equal(wall, [1.0, 3.0, 3.0 + 2.0])  # b begins where a's last row is, at 3 s
    np.testing.assert_array_equal(value, [0.0, 0.5, 1.0])
    steps, _ = chained_curve([first, second], x="env_step")
    np.testing.assert_array_equal(steps, [100.0, 300.0, 300.0 + 200.0])
    alone = chained_curve([first])
    np.testing.assert_array_equal(alone[0], run_curve(first)[0])


def test_band_is_the_mean_and_std_over_the_runs_that_have_started():
    curves = [(np.array([1.0, 2.0]), np.array([0.0, 1.0])), (np.array([2.0]), np.array([0.5]))]
    mean, std = seed_band(stack_runs(curves, np.array([0.0, 1.5, 2.5])))
    np.testing.assert_allclose(mean, [np.nan, 0.0, 0.75])
    np.testing.assert_allclose(std, [np.nan, 0.0, 0.25])


def test_band_limits_are_the_lowest_and_highest_run_once_any_has_started():
    curves = [(np.array([1.0, 2.0]), np.array([0.0, 1.0])), (np.array([2.0]), np.array([0.5]))]
    lowest, highest = band_limits(stack_runs(curves, np.array([0.0, 1.5, 2.5])))
    np.testing.assert_array_equal(lowest, [np.nan, 0.0, 0.5])
    np.testing.assert_array_equal(highest, [np.nan, 0.0, 1.0])


def test_time_to_target_is_the_first_position_meeting_it():
    position, value = np.array([1.0, 2.0, 3.0, 4.0]), np.array([0.5, 0.97, 0.9, 1.0])
    assert time_to_target(position, value, parse_target(">=0.97")) == 2.0
    assert time_to_target(position, value, parse_target(" <= 0.5 ")) == 1.0
    assert time_to_target(position, value, parse_target(">=1.5")) is None
    assert parse_target("<=1e-1") == ("<=", 0.1)
    for bad in ("0.97", ">0.97", ">=", ">=x", "=>1"):
        with pytest.raises(ValueError, match="expected >=VALUE or <=VALUE"):
            parse_target(bad)


def test_cli_prints_each_runs_time_to_target_and_refuses_a_bad_one(tmp_path, capsys):
    a = write_run(tmp_path / "a", [(1.0, 0.0), (2.0, 1.0)])
    b = write_run(tmp_path / "b", [(1.5, 0.5)])
    out = tmp_path / "curves.png"
    assert main(["curves", "--group", "PPO", str(a), str(b), "--target", ">=0.95", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert (
        "PPO: a eval/success_rate >=0.95: 2 (wall_s)" in printed
        and "PPO: b eval/success_rate >=0.95: not reached" in printed
    )
    assert main(["curves", "--group", "PPO", f"{b}+{a}", "--target", ">=0.95", "--out", str(out)]) == 0
    assert "PPO: b+a eval/success_rate >=0.95: 3.5 (wall_s)" in capsys.readouterr().out  # a's 2 s after b's 1.5 s
    assert main(["curves", "--group", "PPO", f"{a}+{tmp_path / 'missing'}", "--out", str(out)]) == 2
    assert "missing" in capsys.readouterr().err
    out.unlink()
    assert main(["curves", "--group", "PPO", str(a), "--target", "0.95", "--out", str(out)]) == 2
    assert "--target '0.95'" in capsys.readouterr().err and not out.exists()


def test_cli_draws_groups_and_names_bad_runs(tmp_path, capsys):
    a = write_run(tmp_path / "a", [(1.0, 0.0), (2.0, 1.0)])
    b = write_run(tmp_path / "b", [(1.5, 0.5)])
    out = tmp_path / "curves.png"
    assert main(["curves", "--group", "PPO", str(a), str(b / "metrics.jsonl"), "--out", str(out)]) == 0
    assert out.stat().st_size > 0
    out.unlink()
    assert main(["curves", "--group", "PPO", str(a), "--x", "env_steps", "--out", str(out)]) == 2
    assert "--x='env_steps'" in capsys.readouterr().err
    assert not out.exists()
    assert main(["curves", "--group", "PPO", str(a), "--x", "env_step", "--out", str(out)]) == 0
    assert main(["curves", "--group", "TD3", str(tmp_path / "missing"), "--out", str(out)]) == 2
    assert "missing" in capsys.readouterr().err
    no_eval = tmp_path / "c"
    no_eval.mkdir()
    (no_eval / "metrics.jsonl").write_text(json.dumps({"row": "train", "wall_s": 1.0}) + "\n")
    assert main(["curves", "--group", "x", str(no_eval), "--out", str(out)]) == 2
    assert "no eval row" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["curves", "--out", str(out)])  # --group is required


def test_plot_draws_every_group_beyond_the_colour_cycle(tmp_path, monkeypatch):
    import matplotlib.figure

    from warpbiped.train.curves import plot_curves

    saved = []
    monkeypatch.setattr(matplotlib.figure.Figure, "savefig", lambda fig, *args, **kwargs: saved.append(fig))
    groups = {f"g{i}": [[write_run(tmp_path / f"r{i}", [(1.0, i / 12)]) / "metrics.jsonl"]] for i in range(12)}
    plot_curves(groups, tmp_path / "curves.png")
    labels = [text.get_text() for text in saved[0].axes[0].get_legend().get_texts()]
    assert labels == [f"g{i} (1 seed)" for i in range(12)]
