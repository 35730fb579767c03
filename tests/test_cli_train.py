"""`warpbiped train` end to end on the CPU (tiny), then `warpbiped eval --controller policy` on its checkpoint."""

import json

from warpbiped.cli import main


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

    assert main(args) == 2  # a second fresh run refuses to overwrite the checkpoints
    assert "resume" in capsys.readouterr().err

    out = tmp_path / "eval"
    assert main(["eval", "--controller", "policy", "--checkpoint", str(checkpoints[-1]), "--episodes", "2", "--seconds", "0.5", "--device", "cpu", "--out", str(out)]) == 0
    assert json.loads((out / "metrics.json").read_text())["episodes"] == 2
