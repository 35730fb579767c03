"""The ``warpbiped`` command line: ``train``, ``eval``, ``play``, ``export``, ``curves`` and ``bevameter``.

Each subcommand is a module of this package (:data:`COMMANDS`) with ``add_arguments(parser)`` and ``run(args)``.
Only the module of the subcommand named on the command line is imported (``warpbiped --help`` imports none), so a
command loads what it needs and nothing else.
"""

from __future__ import annotations

import argparse
import importlib
import signal
import sys

COMMANDS = {
    "train": "train a walking policy with DDPG, TD3 or PPO (short CPU run by default without CUDA)",
    "eval": "run randomised episodes of a walking controller, write metrics and plots",
    "play": "run a controller in real time in one of Newton's viewers, soil shown",
    "export": "write a checkpoint's policy as ONNX (.onnx) or TorchScript (.pt), checked against the checkpoint "
    "(prints one JSON line)",
    "curves": "draw learning curves of training runs: each seed and the seeds' mean ± std per group",
    "bevameter": "virtual plate tests on the SCM soil (prints one JSON line)",
}
"""Each subcommand's help line; its module is ``warpbiped.cli.<name>``."""

EXPECTED_ERRORS = (ValueError, OSError, FloatingPointError, OverflowError, MemoryError)
"""What bad input, missing or existing files, corrupt checkpoints, a run that blew up (NaN) and sizes too large
raise: ``warpbiped: error: ...`` and exit status 2, no traceback."""


def command_module(name: str):
    """The module of subcommand ``name`` (:data:`COMMANDS`)."""
    return importlib.import_module(f"{__name__}.{name}")


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """The ``warpbiped`` parser; the arguments of ``command`` (a key of :data:`COMMANDS`) are added, the other
    subcommands are listed with their help only."""
    parser = argparse.ArgumentParser(prog="warpbiped", description=__doc__.split("\n\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)
    for name, help_line in COMMANDS.items():
        subparser = sub.add_parser(name, help=help_line, description=help_line)
        if name == command:
            module = command_module(name)
            module.add_arguments(subparser)
            subparser.set_defaults(func=module.run)
    return parser


def named_command(argv: list[str]) -> str | None:
    """The subcommand that ``argv`` names: its first word that is not an option, if it is one of :data:`COMMANDS`."""
    first = next((word for word in argv if not word.startswith("-")), None)
    return first if first in COMMANDS else None


def allocation_failure(error: BaseException) -> bool:
    """Whether ``error`` is an allocator's refusal: torch's (CUDA out of memory, or the CPU allocator) or Warp's."""
    text = str(error)
    return isinstance(error, RuntimeError) and (
        "out of memory" in text or "can't allocate memory" in text or text.startswith("Failed to allocate")
    )


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    args = build_parser(named_command(argv)).parse_args(argv)
    try:
        return args.func(args) or 0
    except EXPECTED_ERRORS as error:
        message = str(error) or type(error).__name__
    except RuntimeError as error:
        if not allocation_failure(error):
            raise
        message = f"out of memory ({error}): use fewer worlds or smaller buffers"
    except KeyboardInterrupt:  # outside training, which checkpoints and returns on Ctrl-C itself
        print("warpbiped: interrupted", file=sys.stderr)
        return 128 + signal.SIGINT
    print(f"warpbiped: error: {message}", file=sys.stderr)
    return 2
