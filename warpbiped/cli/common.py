"""What several subcommands share: number checks, error naming, the device, the controller, and the flags that
are shorthands of one ``--set env.FIELD=VALUE`` each (:class:`EnvFlag`)."""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import math
import typing

import warp as wp

from warpbiped.env import EnvConfig
from warpbiped.frontends.evaluate import CONTROLLERS, check_controller
from warpbiped.soil import SOIL_PRESETS
from warpbiped.values import field_docs


def soil_help() -> str:
    """The soils every ``--soil`` takes, for its help: the presets' names and the changed-preset form."""
    return ", ".join(SOIL_PRESETS) + ", PRESET:FIELD=VALUE,... (a preset changed, e.g. soft:k_phi=1e5,n=1.0)"


def check_numbers(args, positive=(), non_negative=()) -> None:
    """The numeric flags named (as argparse attributes) that were given must be finite and positive, or
    non-negative: a ValueError naming the first that is not (exit status 2, before anything is written)."""
    for names, valid, rule in ((positive, lambda v: v > 0, "positive"), (non_negative, lambda v: v >= 0, ">= 0")):
        for name in names:
            values = getattr(args, name)
            for value in values if isinstance(values, (list, tuple)) else [values]:
                if value is not None and not (math.isfinite(value) and valid(value)):
                    raise ValueError(f"--{name.replace('_', '-')}={value} is invalid: must be {rule}")


@contextlib.contextmanager
def naming_flags(flags: dict[str, str]):
    """A ValueError raised inside that names a config field (``field=value``) of ``flags`` (field -> the CLI flag
    that set it) is raised again led by the flag, so that the message says what to change on the command line."""
    try:
        yield
    except ValueError as error:
        named = [flag for field, flag in flags.items() if f"{field}=" in str(error)]
        if not named:
            raise
        raise ValueError(f"{', '.join(named)}: {error}") from error


def default_device(device: str | None) -> str:
    """``device``, or cuda:0 when CUDA is available, else cpu."""
    return device or ("cuda:0" if wp.is_cuda_available() else "cpu")


def add_controller_arguments(parser: argparse.ArgumentParser) -> None:
    """``--controller`` and ``--checkpoint`` (see :func:`controller`)."""
    parser.add_argument(
        "--controller",
        choices=CONTROLLERS,
        help="reference: the gait's joint PD (the default without --checkpoint); policy: a trained checkpoint "
        "(the default with --checkpoint)",
    )
    parser.add_argument("--checkpoint", help="checkpoint file of a trained policy (--controller policy)")


def controller(args) -> str:
    """``--controller``, by default policy with a ``--checkpoint`` and reference without; a checkpoint given to
    the reference controller, or none to the policy, is refused."""
    chosen = args.controller or ("policy" if args.checkpoint else "reference")
    check_controller(chosen, args.checkpoint)
    return chosen


def add_set_argument(parser: argparse.ArgumentParser, example: str) -> None:
    """``--set env.FIELD=VALUE`` (repeatable), applied after the flags as ``train --set`` does."""
    parser.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="env.FIELD=VALUE",
        help=f"change the env after the flags, as train --set does, e.g. {example}; repeatable",
    )


def env_field_doc(path: str) -> str:
    """The docstring of the :class:`~warpbiped.env.EnvConfig` field at the dotted ``path`` (``pushes.count``)."""
    *parents, name = path.split(".")
    cls = EnvConfig
    for parent in parents:
        cls = typing.get_type_hints(cls)[parent]
    return field_docs(cls).get(name, "")


@dataclasses.dataclass(frozen=True)
class EnvFlag:
    """A flag that is a shorthand of ``--set env.FIELD=VALUE``: ``--flag VALUE`` (or, with ``switch``, the bare
    ``--flag`` setting the field to ``switch``); its help is the field's docstring."""

    flag: str
    field: str
    """Dotted path of the field in :class:`~warpbiped.env.EnvConfig`."""
    type: type = str
    switch: bool | None = None
    rule: str = ""
    """``positive`` or ``non_negative``: checked by :func:`check_numbers` before anything runs."""
    help_note: str = ""

    @property
    def dest(self) -> str:
        return self.flag.removeprefix("--").replace("-", "_")

    def add_to(self, parser: argparse.ArgumentParser) -> None:
        metavar = self.field.rsplit(".", 1)[-1].upper()
        value = str(self.switch).lower() if self.switch is not None else metavar
        text = f"--set env.{self.field}={value}: {env_field_doc(self.field)} {self.help_note}".strip()
        if self.switch is not None:
            parser.add_argument(self.flag, action="store_const", const=self.switch, help=text)
        else:
            parser.add_argument(self.flag, type=self.type, metavar=metavar, help=text)


def add_env_flags(parser: argparse.ArgumentParser, flags: tuple[EnvFlag, ...]) -> None:
    for flag in flags:
        flag.add_to(parser)


def check_env_flags(args, flags: tuple[EnvFlag, ...]) -> None:
    """:func:`check_numbers` for the ``flags`` that have a rule."""
    check_numbers(
        args,
        [f.dest for f in flags if f.rule == "positive"],
        [f.dest for f in flags if f.rule == "non_negative"],
    )


def env_flag_overrides(args, flags: tuple[EnvFlag, ...]) -> list[str]:
    """The ``env.FIELD=VALUE`` assignment of each of ``flags`` given on the command line."""
    given = [(flag, getattr(args, flag.dest)) for flag in flags]
    return [f"env.{flag.field}={value}" for flag, value in given if value is not None]


def env_flag_names(flags: tuple[EnvFlag, ...]) -> dict[str, str]:
    """Field -> flag of ``flags``, for :func:`naming_flags` (the field's last name, as the errors name it)."""
    return {flag.field.rsplit(".", 1)[-1]: flag.flag for flag in flags}
