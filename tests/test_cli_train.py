"""`warpbiped train` end to end on the CPU (tiny), then `warpbiped eval --controller policy` on its checkpoint."""

import json

from warpbiped.cli import main
from warpbiped.env import observation_names
from warpbiped.robot import JOINT_NAMES
from warpbiped.train.algorithms import load_env_config


def eval_policy(checkpoint, out, episodes: int, seconds: float) -> int:
    """`warpbiped eval --controller policy` of ``checkpoint`` on the CPU; its exit status."""
    args = ["--checkpoint", str(checkpoint), "--episodes", str(episodes), "--seconds", str(seconds)]
    return main(["eval", "--controller", "policy", *args, "--device", "cpu", "--out", str(out)])


def test_train_writes_logs_checkpoint_and_summary_then_eval_runs_the_policy(tmp_path, capsys):
    run = tmp_path / "run"
    args = ["train", "--device", "cpu", "--num-worlds", "2", "--total-steps", "120", "--out", str(run)]
    assert main(args) == 0
    summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert summary["transitions"] == 120 and summary["env_steps"] == 60
    checkpoints = sorted((run / "checkpoints").glob("*.pt"))
    assert checkpoints and summary["checkpoint"] == str(checkpoints[-1])
    assert (run / "metrics.jsonl").read_text().strip()
    assert any((run / "tensorboard").iterdir())
    assert json.loads((run / "config.json").read_text())["algorithm"] == "ddpg"  # the cpu preset's default

    assert main(args) == 2  # a second fresh run refuses to overwrite the checkpoints
    assert "resume" in capsys.readouterr().err

    record = json.loads((run / "config.json").read_text())
    del record["env"]["terrain"]["earth_pressure"]  # a config.json written before the field existed
    (run / "config.json").write_text(json.dumps(record))
    longer = [arg if arg != "120" else "160" for arg in args]
    assert main([*longer, "--resume"]) == 0  # resumed with the field at its default, and told so
    assert "predates env.terrain.earth_pressure: resumed at their defaults" in capsys.readouterr().err
    assert json.loads((run / "config.json").read_text())["env"]["terrain"]["earth_pressure"] is True
    checkpoints = sorted((run / "checkpoints").glob("*.pt"))

    out = tmp_path / "eval"
    assert eval_policy(checkpoints[-1], out, episodes=2, seconds=0.5) == 0
    assert json.loads((out / "metrics.json").read_text())["soils"]["soft"]["episodes"] == 2

    exported = tmp_path / "policy.pt"
    assert main(["export", "--checkpoint", str(checkpoints[-1]), "--out", str(exported)]) == 0
    report = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    trained = load_env_config(checkpoints[-1])
    assert report["observation_names"] == observation_names(trained) and report["action_names"] == list(JOINT_NAMES)
    assert report["checked_with"] == "torchscript" and report["max_abs_diff"] <= 1e-5 and exported.stat().st_size > 0


def test_fast_preset_trains_ppo_unless_an_algorithm_is_named(tmp_path, capsys):
    base = ["train", "--device", "cpu", "--preset", "fast", "--num-worlds", "2", "--total-steps", "96"]
    assert main([*base, "--out", str(tmp_path / "default")]) == 0
    assert json.loads((tmp_path / "default" / "config.json").read_text())["algorithm"] == "ppo"
    capsys.readouterr()


def test_set_overrides_nested_hyperparameters_and_lands_in_config_json(tmp_path, capsys):
    """PPO with --set overrides in all three sections and evaluation during training; then a resume with another
    hyperparameter is refused, bad keys and values are errors, and `warpbiped eval` runs the PPO checkpoint."""
    run = tmp_path / "run"
    base = ["train", "--device", "cpu", "--num-worlds", "2", "--total-steps", "40", "--algo", "ppo"]
    sets = ["--set", "algo.num_mini_batches=2", "--set", "env.rewards.alive=0.5", "--set", "train.checkpoint_every=5"]
    evaluation = ["--eval-worlds", "2", "--eval-seconds", "0.2", "--eval-distance", "0.01", "--eval-every-s", "1e-3"]
    assert main([*base, "--out", str(run), *sets, *evaluation, "--eval-set", "env.reset_noise_rad=0"]) == 0
    config = json.loads((run / "config.json").read_text())
    assert config["eval_env"]["reset_noise_rad"] == 0.0 and config["eval_env"]["episode_seconds"] == 0.2
    assert config["env"]["reset_noise_rad"] > 0.0  # the training env keeps its own
    assert config["algorithm"] == "ppo" and config["algo"]["num_mini_batches"] == 2
    assert config["env"]["rewards"]["alive"] == 0.5 and config["train"]["checkpoint_every"] == 5
    assert config["num_worlds"] == 2 and config["world_size"] == 1
    assert set(config["versions"]) == {"python", "torch", "warp", "newton", "numpy"}
    assert "git_commit" in config
    rows = [json.loads(line) for line in (run / "metrics.jsonl").read_text().splitlines()]
    evals = [row for row in rows if row["row"] == "eval"]  # due at every metrics row (one per checkpoint)
    assert [row["env_step"] for row in evals] == [5, 10, 15, 20] and all(r["eval/episodes"] == 2 for r in evals)
    assert (run / "checkpoints" / "best.pt").exists()
    before = (run / "config.json").read_text()
    capsys.readouterr()

    resume = [
        *base,
        "--out",
        str(run),
        "--set",
        "algo.num_mini_batches=4",
        "--set",
        "env.rewards.alive=0.5",
        "--resume",
    ]
    assert main(resume) == 2  # a different hyperparameter: refused, naming it, nothing written
    assert "num_mini_batches" in capsys.readouterr().err
    assert (run / "config.json").read_text() == before
    for bad, named in [
        ("algo.no_such_field=1", "no_such_field"),
        ("env.rewards.alive=abc", "env.rewards.alive"),
        ("algo.gamma=2", "gamma"),
        ("env.rewards=1", "env.rewards"),
        ("nope.x=1", "nope"),
    ]:
        assert main([*base, "--out", str(tmp_path / "bad"), "--set", bad]) == 2
        assert named in capsys.readouterr().err
    assert not (tmp_path / "bad").exists()

    checkpoint = sorted((run / "checkpoints").glob("checkpoint_*.pt"))[-1]
    out = tmp_path / "eval"
    assert eval_policy(checkpoint, out, episodes=1, seconds=0.2) == 0
    assert json.loads((out / "metrics.json").read_text())["episodes"] == 1


def test_bad_numeric_train_flags_exit_2_and_write_nothing(tmp_path, capsys):
    for flag, value in [
        ("--num-worlds", "0"),
        ("--total-steps", "-5"),
        ("--seed", "-1"),
        ("--eval-worlds", "0"),
        ("--eval-seconds", "0"),
        ("--eval-every-s", "-1"),
    ]:
        assert main(["train", "--device", "cpu", "--out", str(tmp_path / "run"), flag, value]) == 2
        assert flag in capsys.readouterr().err
    assert main(["train", "--device", "cpu", "--out", str(tmp_path / "run"), "--soil", "soft:n=x"]) == 2
    assert "n='x'" in capsys.readouterr().err
    assert not (tmp_path / "run").exists()


def test_init_from_needs_a_file_and_no_resume(tmp_path, capsys):
    base = ["train", "--device", "cpu", "--out", str(tmp_path / "run"), "--init-from"]
    assert main([*base, str(tmp_path / "missing.pt")]) == 2
    assert "--init-from" in capsys.readouterr().err
    (tmp_path / "present.pt").write_bytes(b"")
    assert main([*base, str(tmp_path / "present.pt"), "--resume"]) == 2
    assert "--resume continues one" in capsys.readouterr().err
    assert not (tmp_path / "run").exists()


def test_bad_eval_set_exits_2_naming_it_and_writes_nothing(tmp_path, capsys):
    base = ["train", "--device", "cpu", "--num-worlds", "2", "--total-steps", "40", "--out", str(tmp_path / "run")]
    for flags, named in [
        (["--eval-set", "env.pushes.count=1"], "--eval-set 'env.pushes.count=1' needs --eval-worlds"),
        (["--eval-worlds", "2", "--eval-set", "env.nope=1"], "nope"),
        (["--eval-worlds", "2", "--eval-set", "algo.gamma=0.9"], "--eval-set 'algo.gamma=0.9': unknown section"),
        (["--eval-worlds", "2", "--eval-set", "env.robot=biped11"], "the policy cannot run there"),
        (["--eval-worlds", "2", "--eval-seconds", "1", "--set", "env.pushes.count=1"], "--eval-seconds"),
    ]:
        assert main([*base, *flags]) == 2
        assert named in capsys.readouterr().err
    assert not (tmp_path / "run").exists()
