"""Every numeric flag of the CLI refuses a bad value before anything runs: exit status 2, a message naming it,
nothing written."""

import pytest

from warpbiped.cli import main

PLATE = ["--plate", "0.09", "0.06"]
CASES = [  # (arguments, the flag the error must name)
    (["eval", "--episodes", "0"], "--episodes"),
    (["eval", "--seconds", "-1"], "--seconds"),
    (["eval", "--seconds", "nan"], "--seconds"),
    (["eval", "--reset-noise", "-0.1"], "--reset-noise"),
    (["eval", "--push", "-1"], "--push"),
    (["eval", "--push-force", "-5"], "--push-force"),
    (["eval", "--push-duration", "0"], "--push-duration"),
    (["eval", "--success-distance", "0"], "--success-distance"),
    (["eval", "--seed", "-3"], "--seed"),
    (["eval", "--fps", "0"], "--fps"),
    (["play", "--worlds", "0"], "--worlds"),
    (["play", "--seconds", "-2"], "--seconds"),
    (["train", "--num-worlds", "0"], "--num-worlds"),
    (["train", "--total-steps", "-10"], "--total-steps"),
    (["bevameter", "sinkage", *PLATE, "--depth", "-0.1"], "--depth"),
    (["bevameter", "sinkage", "--plate", "0.09", "0"], "--plate"),
    (["bevameter", "load", *PLATE, "--mass", "0"], "--mass"),
    (["bevameter", "shear", *PLATE, "--pressure", "2e4", "--speed", "-1"], "--speed"),
    (["bevameter", "hold", *PLATE, "--pressure", "2e4", "--lateral", "-0.5"], "--lateral"),
    (["bevameter", "hold", *PLATE, "--pressure", "2e4", "--lateral", "0.5", "--hold", "0"], "--hold"),
    (["bevameter", "load", *PLATE, "--mass", "1", "--grid", "0"], "--grid"),
    (["bevameter", "load", *PLATE, "--mass", "1", "--dt", "-0.001"], "--dt"),
]


@pytest.mark.parametrize("args, flag", CASES, ids=[" ".join(args) for args, _ in CASES])
def test_bad_numbers_exit_2_naming_the_flag(args, flag, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)  # the commands' default output folders are relative
    assert main([*args, "--device", "cpu"]) == 2
    assert f"{flag}=" in capsys.readouterr().err
    assert not any(tmp_path.iterdir())  # nothing written
