"""Output files: the checks made before any simulation runs, durable atomic writes, and strict JSON."""

from __future__ import annotations

import json
import math
import os
import tempfile
from collections.abc import Sequence
from pathlib import Path

PLOT_SUFFIXES = (".png", ".svg", ".pdf")
"""Extensions of the plots the commands write (matplotlib's format follows the extension)."""


def check_output_folder(path: str | Path, what: str) -> Path:
    """``path`` as a Path once it names a folder (created if missing) that takes files; ``what`` names it in
    errors (e.g. "--out").

    Raises:
        ValueError: naming the path, if it is a file or cannot be created or written to (the OS error is the cause).
    """
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise ValueError(f"{what} {path} is a file, not a folder")
    try:
        _make_writable_folder(path)
    except OSError as error:
        raise ValueError(f"{what} {path}: cannot write to this folder ({error.strerror})") from error
    return path


def check_output_file(path: str | Path, what: str, suffixes: Sequence[str]) -> Path:
    """``path`` as a Path once it names a file ``what`` (e.g. "USD file") that can be written: its extension is
    one of ``suffixes``, it is not a folder nor a read-only file, and its folder (created if missing) takes a file.

    Raises:
        ValueError: naming the path and what is wrong with it (the OS error is the cause).
    """
    path = Path(path)
    if path.suffix not in suffixes:
        raise ValueError(f"{what} {path}: the extension must be one of {', '.join(suffixes)}")
    if path.is_dir():
        raise ValueError(f"{what} {path} is a folder")
    if path.exists() and not os.access(path, os.W_OK):
        raise ValueError(f"{what} {path} exists and is read-only")
    try:
        _make_writable_folder(path.parent)
    except OSError as error:
        raise ValueError(f"{what} {path}: cannot write to the folder {path.parent} ({error.strerror})") from error
    return path


def _make_writable_folder(folder: Path) -> None:
    """Create ``folder`` if missing and write a temporary file in it; raises the OSError of either."""
    folder.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryFile(dir=folder):
        pass


def fsync_folder(folder: Path) -> None:
    """Make a rename inside ``folder`` durable: fsync the folder entry (POSIX)."""
    descriptor = os.open(folder, os.O_RDONLY)
    try:
        os.fsync(descriptor)
    finally:
        os.close(descriptor)


def write_text_atomic(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` durably: a hidden temporary file beside it, fsynced, renamed over ``path``, the
    folder fsynced. A crash at any moment leaves the old file or the new one, never a part."""
    temporary = path.with_name(f".{path.name}.tmp")
    try:
        with open(temporary, "w") as file:
            file.write(text)
            file.flush()
            os.fsync(file.fileno())
        os.replace(temporary, path)
    finally:
        temporary.unlink(missing_ok=True)
    fsync_folder(path.parent)


def finite_or_null(value):
    """``value`` (nested dicts, lists and tuples of JSON values) with every NaN or infinite float as None."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {key: finite_or_null(item) for key, item in value.items()}
    if isinstance(value, (list, tuple)):
        return [finite_or_null(item) for item in value]
    return value


def json_text(value, indent: int | None = None) -> str:
    """``value`` as strict JSON (what every JSON file and line of this project is written with): non-finite floats
    become null, so that no ``NaN`` or ``Infinity``, which JSON does not have, is ever written."""
    return json.dumps(finite_or_null(value), indent=indent, allow_nan=False)
