"""`--set SECTION.FIELD=VALUE` parsing (warpbiped.train.config) and the config.json comparison."""

from __future__ import annotations

import dataclasses
import json

import pytest

from warpbiped.train.config import (
    LoopConfig,
    apply_overrides,
    as_dict,
    check_resume_record,
    dataclass_from_dict,
    differing_keys,
)
from warpbiped.train.ddpg import DDPGConfig


@dataclasses.dataclass(frozen=True)
class Inner:
    weight: float = 1.0
    flag: bool = False


@dataclasses.dataclass(frozen=True)
class Outer:
    name: str = "a"
    sizes: tuple[int, ...] = (1, 2)
    limit: float | None = None
    inner: Inner = Inner()


def test_values_are_parsed_by_the_fields_types():
    sections = {"algo": DDPGConfig(), "train": LoopConfig(), "env": Outer()}
    sets = [
        "algo.batch_size=1e3",
        "algo.hidden_sizes=64,32",
        "algo.td3=true",
        "algo.noise=gaussian",
        "train.max_wall_s=90",
        "env.inner.weight=-2.5",
        "env.inner.flag=off",
        "env.limit=none",
        "env.sizes=(3, 4)",
    ]
    result = apply_overrides(sections, sets)
    assert (result["algo"].batch_size, result["algo"].hidden_sizes, result["algo"].td3) == (1000, (64, 32), True)
    assert result["algo"].noise == "gaussian" and result["train"].max_wall_s == 90.0
    assert result["env"] == Outer(sizes=(3, 4), limit=None, inner=Inner(weight=-2.5, flag=False))
    assert sections["algo"] == DDPGConfig()  # the inputs are left as they were
    assert apply_overrides({"env": Outer()}, ["env.limit=0.5"])["env"].limit == 0.5


@pytest.mark.parametrize(
    ("assignment", "message"),
    [
        ("algo.batch_size=1.5", "algo.batch_size='1.5' is not an int"),
        ("algo.td3=maybe", "is not a bool"),
        ("algo.gamma=x", "is not a float"),
        ("algo.gamma=1.5", "DDPGConfig.gamma=1.5"),
        ("algo.nope=1", "unknown key 'algo.nope'"),
        ("env.inner=1", "'env.inner' is a section"),
        ("env.name.x=1", "has no fields"),
        ("other.x=1", "unknown section 'other'"),
        ("algo.batch_size", "expected SECTION.FIELD=VALUE"),
        ("train.log_every=0", "log_every=0 is invalid"),
    ],
)
def test_bad_assignments_name_the_key_or_value(assignment, message):
    with pytest.raises(ValueError, match=message.replace("(", r"\(").replace(".", r"\.")):
        apply_overrides({"algo": DDPGConfig(), "train": LoopConfig(), "env": Outer()}, [assignment])


def test_assignments_are_validated_together_in_any_order():
    from warpbiped.env import EnvConfig

    sets = ["env.action=position", "env.reference=stand"]  # position actions alone need a reference
    for order in (sets, sets[::-1]):
        env = apply_overrides({"env": EnvConfig(gait="off")}, order)["env"]
        assert (env.action, env.reference) == ("position", "stand")
    with pytest.raises(ValueError, match="env action='position' needs a reference"):
        apply_overrides({"env": EnvConfig(gait="off")}, sets[:1])


def test_round_trip_and_differences():
    config = Outer(sizes=(5,), inner=Inner(flag=True))
    values = {"name": "a", "sizes": [5], "limit": None, "inner": {"weight": 1.0, "flag": True}}
    assert dataclass_from_dict(Outer, values) == config
    assert differing_keys({"a": 1, "b": {"c": 2, "d": 3}}, {"a": 1, "b": {"c": 4, "e": 3}}) == ["b.c", "b.d", "b.e"]


def test_a_resume_accepts_fields_added_since_at_their_defaults_only(tmp_path):
    """A config.json written before ``inner.flag`` existed resumes while the field holds its default; a changed
    value elsewhere, the new field at another value, or an absent key without the dataclasses is refused."""
    path = tmp_path / "config.json"

    def check(saved: dict, config: Outer) -> list[str]:
        path.write_text(json.dumps({"env": saved}))
        return check_resume_record(path, {"env": as_dict(config)}, {"env": config})

    older = as_dict(Outer())
    del older["inner"]["flag"]
    assert check(older, Outer()) == ["env.inner.flag"]  # let through, and named for the caller to report
    assert check(as_dict(Outer()), Outer()) == []
    with pytest.raises(ValueError, match=r"env\.inner\.flag \(None -> True\)"):
        check(older, Outer(inner=Inner(flag=True)))
    with pytest.raises(ValueError, match=r"env\.inner\.weight \(1\.0 -> 2\.0\)"):
        check(older, Outer(inner=Inner(weight=2.0)))
    with pytest.raises(ValueError, match=r"env\.name"):
        path.write_text(json.dumps({"env": {k: v for k, v in as_dict(Outer()).items() if k != "name"}}))
        check_resume_record(path, {"env": as_dict(Outer())})  # no dataclasses given: every absent key differs
