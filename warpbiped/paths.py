"""Checks of the output files the commands write, made before any simulation runs."""

from __future__ import annotations

import tempfile
from collections.abc import Sequence
from pathlib import Path


def check_output_file(path: str | Path, what: str, suffixes: Sequence[str]) -> Path:
    """``path`` as a Path once it names a file ``what`` (e.g. "USD file") that can be written: its extension is
    one of ``suffixes``, it is not a folder, and its folder (created if missing) takes a file.

    Raises:
        ValueError: naming the path and what is wrong with it (the OS error is the cause).
    """
    path = Path(path)
    if path.suffix not in suffixes:
        raise ValueError(f"{what} {path}: the extension must be one of {', '.join(suffixes)}")
    if path.is_dir():
        raise ValueError(f"{what} {path} is a folder")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryFile(dir=path.parent):
            pass
    except OSError as error:
        raise ValueError(f"{what} {path}: cannot write to the folder {path.parent} ({error.strerror})") from error
    return path
