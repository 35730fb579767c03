"""Write the generated tables of the docs pages: the env's term tables and the results tables.

Each table sits between two marker lines of its page, ``<!-- BEGIN TABLE name -->`` and ``<!-- END TABLE name -->``;
everything between them is replaced. The tables come from:

* ``docs/environment.md``: the observation and reward terms (``OBSERVATION_TERMS``, ``REWARD_TERMS`` of
  ``kernels/terms.py``), the observation sets (``OBSERVATION_SETS``) and the study's weights (``STUDY_REWARD``, both of
  ``warpbiped.env``);
* ``docs/results.md``: the run folders ``docs/results/runs/<run>/`` (``run.json``, ``config.json``,
  ``metrics.jsonl`` and the ``eval_*.json`` of ``warpbiped eval``).

    python tools/docs_tables.py           # rewrite the tables
    python tools/docs_tables.py --check   # exit 1, naming the tables, when a committed page differs
"""

import argparse
import inspect
import json
import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
RUNS = ROOT / "docs" / "results" / "runs"
RUN_LINK = "results/runs"
"""Run folders relative to the docs pages."""


def markdown_table(header: list[str], rows: list[list[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(row) + " |" for row in rows]
    return "\n".join(lines)


def escape(text: str) -> str:
    """Table-cell text: pipes escaped."""
    return text.replace("|", "\\|")


# ---------------------------------------------------------------- docs/environment.md: the env's terms


def observation_table() -> str:
    """The terms' rows; widths and columns of the default robot, a ``per_joint`` term's width per robot, a robot's
    own terms (``ROBOT_OBSERVATIONS``) marked with its name."""
    from warpbiped.env import OBSERVATION_SETS, ROBOT_OBSERVATIONS
    from warpbiped.kernels.terms import OBSERVATION_TERMS
    from warpbiped.robot import JOINT_NAMES, ROBOT_JOINTS

    rows = []
    for term in OBSERVATION_TERMS:
        sets = [name for name, terms in OBSERVATION_SETS.items() if term.name in terms]
        sets += [f"appended ({robot})" for robot, terms in ROBOT_OBSERVATIONS.items() if term.name in terms]
        columns = ", ".join(f"`{name}`" for name in term.entry_names(JOINT_NAMES))
        widths = sorted({term.width(len(joints)) for joints in ROBOT_JOINTS.values()})
        width = " / ".join(map(str, widths)) if term.per_joint else str(widths[0])
        rows.append([f"`{term.name}`", width, columns, escape(term.doc), ", ".join(sets) or "appended"])
    return markdown_table(["term", "width", "columns", "what", "`EnvConfig.observation`"], rows)


def formula(func) -> str:
    """The docstring of a term's ``wp.func`` on one line, Sphinx roles dropped; "—" without one."""
    doc = inspect.getdoc(func.func)
    return re.sub(r":\w+:`([^`]*)`", r"``\1``", " ".join(doc.split())) if doc else "—"


def reward_table() -> str:
    from warpbiped.env import STUDY_REWARD
    from warpbiped.kernels.terms import REWARD_TERMS

    rows = [
        [f"`{t.name}`", escape(formula(t.func)), escape(t.doc), f"{STUDY_REWARD.get(t.name, 0.0):g}"]
        for t in REWARD_TERMS
    ]
    return markdown_table(["term", "value (unweighted)", "the weight is paid", "study weight"], rows)


# ---------------------------------------------------------------- docs/results.md: the run folders


def load_runs() -> dict[str, dict]:
    """Run name -> {"run": run.json, "config": config.json, "metrics": rows of metrics.jsonl, "evals": {file: JSON}}."""
    runs = {}
    for folder in sorted(p for p in RUNS.iterdir() if p.is_dir()):
        runs[folder.name] = {
            "run": json.loads((folder / "run.json").read_text()),
            "config": json.loads((folder / "config.json").read_text()),
            "metrics": [json.loads(line) for line in (folder / "metrics.jsonl").read_text().splitlines() if line],
            "evals": {p.name: json.loads(p.read_text()) for p in sorted(folder.glob("eval_*.json"))},
        }
    return runs


def link(name: str) -> str:
    return f"[`{name}`]({RUN_LINK}/{name}/)"


def percent(share: float) -> str:
    return f"{100.0 * share:.0f} %"


def scientific(value: float) -> str:
    """1.9e5, not 1.9e+05."""
    mantissa, exponent = f"{value:.1e}".split("e")
    return f"{mantissa}e{int(exponent)}"


def rows_of(run: dict, kind: str) -> list[dict]:
    return [row for row in run["metrics"] if row["row"] == kind]


def best_eval(run: dict) -> dict | None:
    """The evaluation row during training that ``checkpoints/best.pt`` holds: the highest
    :func:`~warpbiped.train.evaluator.evaluation_score` (a commanded task's rows hold a tracking error)."""
    from warpbiped.train.evaluator import evaluation_score

    def score(row):
        result = {key.removeprefix("eval/"): value for key, value in row.items()}
        return evaluation_score(result, tracking="eval/tracking_rms_m_s" in row)

    evals = rows_of(run, "eval")
    return max(evals, key=score) if evals else None


def time_to_walk(run: dict) -> str:
    times = [r["time_to_walk_s"] for r in rows_of(run, "eval") if "time_to_walk_s" in r]
    return f"{times[0]:.1f}" if times else "—"


def card(run: dict) -> str:
    info = run["run"]
    return info["card"] + (", shared" if info["card_shared"] else "")


def runs_table(runs: dict) -> str:
    rows = []
    for name, run in runs.items():
        info, best, train = run["run"], best_eval(run), rows_of(run, "train")
        success = f"{percent(best['eval/success_rate'])} at {best['wall_s']:.0f} s" if best else "—"
        checkpoint = "`checkpoint.pt`" if (RUNS / name / "checkpoint.pt").exists() else "—"
        rows.append(
            [
                link(name),
                escape(info["label"]),
                run["config"]["algorithm"],
                card(run),
                f"`{info['commit']}`",
                info["date"],
                f"{train[-1]['wall_s']:.0f}",
                success,
                time_to_walk(run),
                checkpoint,
            ]
        )
    header = ["run", "setup", "algo", "card", "code", "date", "training s", "best eval", "≥ 95 % at [s]", "kept"]
    return markdown_table(header, rows)


def distance_cell(soil: dict) -> str:
    d = soil["distance_m"]
    return f"{d['mean']:.1f} ({d['p10']:.1f}, {d['min']:.1f})"


def number(value: float | None, digits: int) -> str:
    return "—" if value is None else f"{value:.{digits}f}"


def evals_table(runs: dict) -> str:
    rows = []
    for name, run in runs.items():
        for file, result in run["evals"].items():
            where = run["run"]["evals"][file]["card"]
            for soil_name, soil in result["soils"].items():
                rows.append(
                    [
                        link(name),
                        f"`{file}`",
                        where,
                        f"{result['episodes']} × {result['seconds']:g} s, seed {result['seed']}",
                        soil_name,
                        f"{result['success_distance_m']:g} m",
                        percent(soil["success_rate"]),
                        percent(soil["fall_rate"]),
                        distance_cell(soil),
                        number(soil["mean_forward_speed_m_s"], 2),
                        number(soil["cost_of_transport"], 1),
                    ]
                )
    header = ["run", "file", "where", "episodes", "soil", "success: ≥", "success", "falls", "distance mean (p10, min)"]
    return markdown_table([*header, "speed [m/s]", "CoT"], rows)


def residual_soft_table(runs: dict) -> str:
    rows = []
    for name, run in runs.items():
        if not name.startswith(("ppo_residual_soft_seed", "td3_residual_soft_seed")):
            continue
        best = best_eval(run)
        rows.append(
            [
                link(name),
                run["config"]["algorithm"].upper(),
                str(run["config"]["train"]["seed"]),
                time_to_walk(run),
                f"{percent(best['eval/success_rate'])} ({best['eval/distance_m']:.1f} m mean"
                f" at {best['wall_s']:.0f} s)",
                scientific(rows_of(run, "train")[-1]["transitions_per_s"]),
            ]
        )
    header = ["run", "algorithm", "seed", "time to ≥ 95 % [s]", "best success in the run", "transitions/s (last row)"]
    return markdown_table(header, rows)


def four_soils_table(runs: dict) -> str:
    soils = ("soft", "mid", "lete_sand", "soft_half_kphi")
    rows = []
    for name, run in runs.items():
        result = run["evals"].get("eval_four_soils.json")
        if result is None:
            continue
        per_soil = [result["soils"][soil] for soil in soils]
        cells = [f"{percent(s['success_rate'])}, {s['distance_m']['mean']:.1f} m" for s in per_soil]
        rows.append([link(name), escape(run["run"]["label"]), *cells])
    return markdown_table(["run", "setup", *soils], rows)


GAIT_HEADER = ["success", "falls", "distance [m]", "speed [m/s]", "Fr", "flight", "airborne"]
GAIT_HEADER += ["peak \\|q̇\\|/ω₀ (max)"]
GAIT_HEADER += ["power mean / peak [W]", "CoT", "on envelope"]


def gait_cells(soil: dict) -> list[str]:
    """A condition's outcome and gait: success, falls, mean distance, then medians over episodes (the peak joint
    speed share: its largest; the airborne share: — for an evaluation older than it)."""
    gait = soil["gait"]
    median = {key: value["median"] for key, value in gait.items() if isinstance(value, dict) and "median" in value}
    return [
        percent(soil["success_rate"]),
        percent(soil["fall_rate"]),
        f"{soil['distance_m']['mean']:.1f}",
        f"{median['speed_m_s']:.2f}",
        f"{median['froude']:.2f}",
        f"{median['flight_share']:.2f}",
        f"{median['airborne_share']:.3f}" if "airborne_share" in median else "—",
        f"{gait['speed_peak_share']['max']:.2f}",
        f"{median['power_mean_w']:.0f} / {median['power_peak_w']:.0f}",
        f"{median['cost_of_transport']:.1f}",
        f"{median['envelope_share']:.2f}",
    ]


def episodes_cell(run: dict, file: str, result: dict) -> str:
    """``256, NVIDIA H100 80GB HBM3``: the evaluation's episode count and where it ran."""
    return f"{result['episodes']}, {run['run']['evals'][file]['card']}"


def matching_evals(runs: dict, pattern: str):
    """(run name, run, file, evaluation, match) of every evaluation file whose name matches ``pattern``."""
    for name, run in runs.items():
        for file, result in run["evals"].items():
            found = re.fullmatch(pattern, file)
            if found is not None:
                yield name, run, file, result, found


def robot_model_table(runs: dict) -> str:
    """The committed checkpoints under the robot model: ``eval_robot_model_{before,after}_WHERE.json``."""
    rows = []
    for name, run, file, result, found in matching_evals(runs, r"eval_robot_model_(before|after)_(\w+)\.json"):
        where, success = episodes_cell(run, file, result), f"{result['success_distance_m']:g} m"
        for soil_name, soil in result["soils"].items():
            rows.append([link(name), soil_name, found.group(1), where, success, *gait_cells(soil)])
    rows.sort(key=lambda row: (row[0], row[3], row[2] != "before"))
    return markdown_table(["run", "soil", "model", "episodes, where", "success: ≥", *GAIT_HEADER], rows)


def soil_laws_table(runs: dict) -> str:
    """The soft walkers trained under each soil law, evaluated under each: ``eval_law_LAW_WHERE.json``."""
    rows = []
    for name, run, file, result, found in matching_evals(runs, r"eval_law_(\w+?)_(\w+)\.json"):
        trained = run["config"]["env"]["terrain"]["soil_law"]
        for soil in result["soils"].values():
            rows.append([link(name), trained, found.group(1), episodes_cell(run, file, result), *gait_cells(soil)])
    return markdown_table(["run", "trained under", "evaluated under", "episodes, where", *GAIT_HEADER], rows)


COMMAND_RUNS = (
    "ppo_command_ramp_com_seed",
    "ppo_command_airborne5_seed",
    "ppo_command_ramp_finetune_seed",
    "ppo_command_no_ramp_finetune_seed",
    "ppo_command_ramp_seed",
    "ppo_command_slow_reach_seed",
)
"""Name prefixes of the command task's current series, the runs of the ``command`` table (the earlier series stay in
the ``runs`` and ``evals`` tables)."""


def command_table(runs: dict) -> str:
    """The command-task seeds (:data:`COMMAND_RUNS`) per condition (``eval_command_PART_WHERE.json``): falls, the
    per-episode tracking RMS (1 s averages after the first 2 s; median / p90 over episodes) and the gait, without the
    distance's success."""
    rows = []
    current = {name: run for name, run in runs.items() if name.startswith(COMMAND_RUNS)}
    for name, run, file, result, _ in matching_evals(current, r"eval_command_(\w+?)_(\w+)\.json"):
        for condition, soil in result["soils"].items():
            rms = soil["gait"]["tracking_rms_m_s"]
            tracking = f"{rms['median']:.3f} / {rms['p90']:.3f}" if rms.get("median") is not None else "—"
            push = result["pushes"]
            point = push.get("point", "torso")  # the files of the code before push points were pushed at the torso
            pushes = f", {push['count']} pushes of {push['force']:g} N at the {point}" if push["count"] else ""
            where = episodes_cell(run, file, result)
            rows.append([link(name), condition + pushes, where, tracking, *gait_cells(soil)[1:]])
    header = ["run", "condition", "episodes, where", "tracking RMS median / p90 [m/s]", *GAIT_HEADER[1:]]
    return markdown_table(header, rows)


def page_tables() -> dict[Path, dict[str, str]]:
    """Page -> {table name: its markdown}."""
    runs = load_runs()
    return {
        ROOT / "docs" / "environment.md": {"observation_terms": observation_table(), "reward_terms": reward_table()},
        ROOT / "docs" / "results.md": {
            "runs": runs_table(runs),
            "evals": evals_table(runs),
            "residual_soft": residual_soft_table(runs),
            "four_soils": four_soils_table(runs),
            "robot_model": robot_model_table(runs),
            "soil_laws": soil_laws_table(runs),
            "command": command_table(runs),
        },
    }


def fill(text: str, tables: dict[str, str], page: Path) -> str:
    """``text`` with each table put between its markers; a missing marker pair is a ``ValueError`` naming it."""
    for name, table in tables.items():
        pattern = re.compile(rf"(<!-- BEGIN TABLE {name} -->\n).*?(<!-- END TABLE {name} -->)", re.DOTALL)
        if not pattern.search(text):
            raise ValueError(f"{page}: no markers for table {name!r}")
        text = pattern.sub(lambda m, table=table: m.group(1) + table + "\n" + m.group(2), text)
    return text


def stale_tables() -> list[str]:
    """'page: table' of every committed table that differs from the generated one."""
    stale = []
    for page, tables in page_tables().items():
        text = page.read_text()
        for name, table in tables.items():
            if fill(text, {name: table}, page) != text:
                stale.append(f"{page.relative_to(ROOT)}: {name}")
    return stale


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--check", action="store_true", help="only compare: exit 1 when a committed table differs")
    args = parser.parse_args(argv)
    if args.check:
        stale = stale_tables()
        for entry in stale:
            print(f"stale table {entry}: run python tools/docs_tables.py", file=sys.stderr)
        return 1 if stale else 0
    for page, tables in page_tables().items():
        page.write_text(fill(page.read_text(), tables, page))
        print(f"wrote {len(tables)} tables into {page.relative_to(ROOT)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
