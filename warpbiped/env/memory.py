"""Memory checks made before the large arrays are allocated: too many worlds or too fine a soil grid is then an
error naming the flag, not an allocation failure deep inside Warp (or, on Linux, a kill by the kernel's
out-of-memory killer once the arrays are touched)."""

from __future__ import annotations

from pathlib import Path

MEMINFO = Path("/proc/meminfo")
"""Where Linux tells the host memory still available (``MemAvailable``)."""


def available_bytes(device) -> int | None:
    """Memory ``device`` can still give [bytes]: a CUDA device's free memory, on the CPU the host's
    ``MemAvailable``; None where the host does not tell."""
    import warp as wp

    device = wp.get_device(device)
    if device.is_cuda:
        return int(device.free_memory)
    try:
        lines = MEMINFO.read_text().splitlines()
    except OSError:
        return None
    for line in lines:
        name, _, value = line.partition(":")
        if name == "MemAvailable":
            return int(value.split()[0]) * 1024  # kB
    return None


def check_fits(needed: int, device, what: str, advice: str) -> None:
    """Raise ValueError when ``needed`` bytes exceed what ``device`` has available; ``what`` says what needs them
    (naming the flag), ``advice`` how to need less."""
    available = available_bytes(device)
    if available is not None and needed > available:
        gib = 2.0**30
        raise ValueError(
            f"{what} needs {needed / gib:.3g} GiB, but {device} has {available / gib:.3g} GiB available: {advice}"
        )


def soil_bytes(config, num_worlds: int) -> int:
    """Soil memory of ``num_worlds`` worlds of an :class:`~warpbiped.env.EnvConfig` [bytes] (0 on rigid ground):
    worlds x the window's bytes per world, counting the patch arrays of a cohesive soil."""
    from warpbiped.soil import RIGID

    return 0 if config.soil == RIGID else num_worlds * config.terrain.bytes_per_world(cohesive=True)


def check_env_fits(config, num_worlds: int, device, flag: str) -> None:
    """:func:`check_fits` for the soil of an env of ``num_worlds`` worlds set by the CLI flag ``flag``."""
    check_fits(
        soil_bytes(config, num_worlds),
        device,
        f"{flag} {num_worlds}: the soil of {num_worlds} worlds",
        "use fewer worlds, a smaller soil window (env.terrain.length, width) or a coarser env.terrain.spacing",
    )
