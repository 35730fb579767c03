"""Run configuration: the loop's own settings, ``section.field=value`` overrides of any (nested, frozen)
dataclass, and the run folder's ``config.json``.

A run has three sections of hyperparameters, each a frozen dataclass: ``algo`` (the algorithm's config, e.g.
:class:`warpbiped.train.ddpg.DDPGConfig`), ``env`` (:class:`warpbiped.env.EnvConfig`) and ``train``
(:class:`LoopConfig`). :func:`apply_overrides` sets any of their fields from text such as
``algo.batch_size=1024`` or ``env.rewards.alive=1.0``, parsing the value by the field's annotation.
"""

from __future__ import annotations

import copy
import dataclasses
import json
import math
import platform
import subprocess
from importlib import metadata
from pathlib import Path
from typing import get_type_hints

from warpbiped.paths import json_text, write_text_atomic
from warpbiped.values import parse_value

CONFIG_FILE = "config.json"
"""The run folder's record of its hyperparameters, package versions and git commit."""

RESUME_KEYS = ("algorithm", "algo", "env", "num_worlds")
"""Keys of ``config.json`` a resumed run must repeat exactly (the loop's settings and versions may change)."""

TASKS = {
    "study": (),
    "command": (
        "env.command.observed=true",
        "env.gait_config.follows_command=true",
        "env.rewards.forward=0",
        "env.rewards.tracking=1",
        "env.rewards.power=0.02",
        "env.rewards.action_rate=0.05",
        "env.rewards.foot_slip=0.2",
        "env.rewards.flight=1.0",
        "env.pushes.curriculum_step=0.25",
        "env.gait_config.acceleration=1.0",
    ),
}
"""The env's changes of each training task (``warpbiped train --task``), as ``--set`` assignments applied before the
run's own:

* ``study``: none, the study's task (forward progress, lateral and vertical displacement penalised);
* ``command``: commanded walking. The commanded forward speed (``env.command``: uniform in [0, 1.5] m/s, redrawn
  every 4 s) is observed; ``forward`` is off, since the command, not the most speed, is the goal; ``tracking`` 1
  (in (0, 1] per control step, so also the reward of staying up); the study's ``lateral`` and ``vertical`` stay.
  The penalties are set so that a walk at the commanded speed keeps most of its tracking reward: ``power`` 0.02
  (per unit cost of transport at the command: the reference gait's 1 to 15 on rigid to soft ground costs 0.02 to
  0.3 per step); ``action_rate`` 0.05 (an action that jumps by 1 on every joint costs 0.05: smooth torques without
  freezing the residual); ``foot_slip`` 0.2 (a loaded sole sliding at 0.5 m/s costs 0.05); ``flight`` 1 (neither
  sole in stance costs a whole step's tracking: walking, not hopping, which a 0.48 m leg needs below a Froude
  number of 0.5, i.e. up to 1.5 m/s). Pushes, where the run asks for them (``env.pushes.count``), come with the push
  curriculum (``env.pushes.curriculum_step`` 0.25: a world meets its full pushes after four episodes it survived, from
  none at first, and only a fall that a push may have caused sets it back; evaluations push in full). The actions
  stay what ``--gait`` says (default ``residual``: the reference gait's joint PD as the base, on which the residual
  torques balance the robot). The gait's cadence follows the
  command (``env.gait_config.follows_command``: at 1.5 m/s it steps three times as often as at its own 0.5 m/s, with
  the same stride), so its foot placement and joint rates pull towards the commanded speed; its speed changes by at
  most 1 m/s² (``env.gait_config.acceleration``: an episode walks off at 0.25 m/s and reaches 1.5 m/s after 1.25 s,
  and a redrawn command is met as smoothly).
"""


@dataclasses.dataclass(frozen=True)
class LoopConfig:
    """The training loop's settings (the ``train`` section), shared by every algorithm. Counts are env steps
    (one ``env.step`` of all worlds of every rank) unless they say transitions (env steps × worlds × ranks)."""

    total_transitions: int = 6400
    """Transitions to collect in all, over every rank (the run stops at the first env step reaching it)."""
    log_every: int = 100
    """Env steps between rows of metrics (and lines of plain progress output)."""
    checkpoint_every: int = 5000
    """Env steps between checkpoints (one is also written at the end and on Ctrl-C, SIGTERM or SIGHUP)."""
    checkpoint_every_s: float | None = 600.0
    """Wall-clock seconds after which the next metrics row also writes a checkpoint (a slow run is never long
    without one); None: by env steps only."""
    keep_checkpoints: int = 3
    """Newest checkpoints kept (older ones are deleted after each write; ``best.pt`` apart)."""
    seed: int = 0
    """Seed of the networks' initialisation (rank 0's) and, plus the rank, of each rank's exploration."""
    max_wall_s: float | None = None
    """Stop once the run's training wall time (summed over resumed sessions) reaches this [s]; None: no limit."""

    def __post_init__(self):
        for name in ("total_transitions", "log_every", "checkpoint_every", "keep_checkpoints"):
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool) or value < 1:
                raise ValueError(f"{name}={value!r} is invalid: must be a positive int")
        if not isinstance(self.seed, int) or isinstance(self.seed, bool) or self.seed < 0:
            raise ValueError(f"seed={self.seed!r} is invalid: must be an int >= 0")
        for name in ("checkpoint_every_s", "max_wall_s"):
            value = getattr(self, name)
            if value is not None and not (math.isfinite(value) and value > 0):
                raise ValueError(f"{name}={value!r} is invalid: must be finite and > 0 (or None)")


# ---------------------------------------------------------------------------------------------------------------
# section.field=value overrides
# ---------------------------------------------------------------------------------------------------------------
def replace_field(config, path: list[str], text: str, key: str):
    """A copy of the (frozen, nested) dataclass ``config`` with the field at ``path`` set from ``text``, not yet
    validated (the dataclasses' own checks run once all assignments are in: :func:`apply_overrides`)."""
    name = path[0]
    hints = get_type_hints(type(config))
    known = [field.name for field in dataclasses.fields(config)]
    if name not in known:
        raise ValueError(f"unknown key {key!r}: {type(config).__name__} has no field {name!r} (fields: {known})")
    annotation = hints[name]
    current = getattr(config, name)
    if dataclasses.is_dataclass(current) and not dataclasses.is_dataclass(annotation) and len(path) > 1:
        annotation = type(current)  # a union of a dataclass and other types, holding the dataclass
    if dataclasses.is_dataclass(annotation):
        if len(path) == 1:
            fields = [field.name for field in dataclasses.fields(annotation)]
            raise ValueError(f"{key!r} is a section: set one of its fields ({key}.FIELD=VALUE, fields: {fields})")
        value = replace_field(getattr(config, name), path[1:], text, key)
    elif len(path) > 1:
        raise ValueError(f"unknown key {key!r}: {type(config).__name__}.{name} has no fields")
    else:
        value = parse_value(text, annotation, key)
    changed = copy.copy(config)
    object.__setattr__(changed, name, value)
    return changed


def apply_overrides(sections: dict[str, object], assignments: list[str], flag: str = "--set") -> dict[str, object]:
    """Apply ``section.field[.field...]=value`` assignments to ``sections`` (name -> frozen dataclass); ``flag``
    names the assignments' option in the errors.

    Returns the new sections, rebuilt once all assignments are in, so that the dataclasses validate the
    combination in any order (``env.action=position`` with ``env.reference=stand``). Raises ValueError naming
    the bad key or value: an unknown section or field, a value of the wrong type, or one the dataclass rejects.
    """
    sections, touched = dict(sections), set()
    for assignment in assignments:
        key, equals, text = assignment.partition("=")
        key = key.strip()
        path = key.split(".")
        if not equals or len(path) < 2:
            raise ValueError(f"{flag} {assignment!r}: expected SECTION.FIELD=VALUE, e.g. algo.batch_size=1024")
        if path[0] not in sections:
            raise ValueError(f"{flag} {assignment!r}: unknown section {path[0]!r} (sections: {sorted(sections)})")
        sections[path[0]] = replace_field(sections[path[0]], path[1:], text.strip(), key)
        touched.add(path[0])
    for name in touched:
        sections[name] = dataclass_from_dict(type(sections[name]), as_dict(sections[name]))
    return sections


def dataclass_from_dict(cls, values: dict):
    """Rebuild a (nested) dataclass from :func:`as_dict`'s or ``dataclasses.asdict``'s output (JSON lists become
    tuples, nested ones too)."""
    hints = get_type_hints(cls)
    fields = {}
    for name, value in values.items():
        field_type = hints.get(name)
        if dataclasses.is_dataclass(field_type) and isinstance(value, dict):
            value = dataclass_from_dict(field_type, value)
        fields[name] = _tuples(value)
    return cls(**fields)


def _tuples(value):
    return tuple(_tuples(item) for item in value) if isinstance(value, list) else value


# ---------------------------------------------------------------------------------------------------------------
# config.json
# ---------------------------------------------------------------------------------------------------------------
def package_versions() -> dict[str, str | None]:
    """Versions of python and of the packages a run's numbers depend on (None: not installed)."""
    versions = {"python": platform.python_version()}
    for name, distribution in (("torch", "torch"), ("warp", "warp-lang"), ("newton", "newton"), ("numpy", "numpy")):
        try:
            versions[name] = metadata.version(distribution)
        except metadata.PackageNotFoundError:
            versions[name] = None
    return versions


def git_commit() -> str | None:
    """The commit of the warpbiped git checkout this package sits in (None if it is not in one, e.g. installed
    from a wheel, or git is missing)."""
    folder = Path(__file__).resolve().parent
    try:
        result = subprocess.run(
            ["git", "-C", str(folder), "rev-parse", "--show-toplevel", "HEAD"],
            capture_output=True,
            text=True,
            timeout=10,
            check=False,
        )
    except (OSError, subprocess.SubprocessError):
        return None
    lines = result.stdout.split()
    if result.returncode != 0 or len(lines) != 2:
        return None
    pyproject = Path(lines[0]) / "pyproject.toml"
    try:
        ours = 'name = "warpbiped"' in pyproject.read_text()
    except OSError:
        ours = False
    return lines[1] if ours else None


def as_dict(config) -> dict | None:
    """A dataclass as plain JSON-ready data (tuples as lists); None stays None."""
    if config is None:
        return None
    return json.loads(json.dumps(dataclasses.asdict(config)))


def run_record(algorithm: str, algo, env, loop: LoopConfig, num_worlds: int, world_size: int) -> dict:
    """The content of ``config.json``: every hyperparameter section, the sizes, versions and git commit."""
    return {
        "algorithm": algorithm,
        "algo": as_dict(algo),
        "env": as_dict(env),
        "train": as_dict(loop),
        "num_worlds": num_worlds,
        "world_size": world_size,
        "versions": package_versions(),
        "git_commit": git_commit(),
    }


def differing_keys(old, new, prefix: str = "") -> list[str]:
    """Dotted keys whose values differ between two JSON-like values (nested dicts compared key by key)."""
    if isinstance(old, dict) and isinstance(new, dict):
        keys = sorted(old.keys() | new.keys())
        return [key for name in keys for key in differing_keys(old.get(name), new.get(name), f"{prefix}{name}.")]
    return [] if old == new else [prefix.rstrip(".")]


def check_resume_record(path: Path, record: dict, configs: dict | None = None) -> list[str]:
    """Raise ValueError naming every key of :data:`RESUME_KEYS` in which ``record`` differs from the file's; return
    the keys the file lacks that were let through.

    A key the file lacks is let through when ``configs`` (the record's dataclasses by section, e.g.
    ``{"env": env_config}``) declares it a field holding its default: the run began before the field existed, and
    resumes with its default (which the caller should report, since the earlier code may have behaved otherwise)."""
    try:
        saved = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as error:
        raise ValueError(f"{path} cannot be read ({error}): cannot check the resumed run's config") from error
    keys = [key for name in RESUME_KEYS for key in differing_keys(saved.get(name), record.get(name), f"{name}.")]
    added = [key for key in keys if _lookup(saved, key, _ABSENT) is _ABSENT and _holds_default(configs or {}, key)]
    differences = [key for key in keys if key not in added]
    if differences:
        shown = ", ".join(f"{key} ({_lookup(saved, key)!r} -> {_lookup(record, key)!r})" for key in differences)
        raise ValueError(
            f"--resume: this run's config differs from {path} in {shown}; use the same settings or another --out"
        )
    return added


_ABSENT = object()


def _holds_default(configs: dict, dotted: str) -> bool:
    """Whether the dataclass field at ``dotted`` (``section.field.field...``) holds its declared default."""
    section, *parts = dotted.split(".")
    owner = configs.get(section)
    for part in parts[:-1]:
        owner = getattr(owner, part, None)
    if not parts or not dataclasses.is_dataclass(owner):
        return False
    for field in dataclasses.fields(owner):
        if field.name == parts[-1]:
            if field.default is not dataclasses.MISSING:
                default = field.default
            elif field.default_factory is not dataclasses.MISSING:
                default = field.default_factory()
            else:
                return False
            return getattr(owner, field.name) == default
    return False


def _lookup(record: dict, dotted: str, missing=None):
    value = record
    for part in dotted.split("."):
        if not isinstance(value, dict) or part not in value:
            return missing
        value = value[part]
    return value


def write_json_atomic(path: Path, data: dict) -> None:
    """Write ``data`` as strict JSON (:func:`~warpbiped.paths.json_text`) to ``path``, durably and atomically
    (:func:`~warpbiped.paths.write_text_atomic`)."""
    write_text_atomic(path, json_text(data, indent=2) + "\n")
