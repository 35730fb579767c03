"""The docs' generated tables: the committed pages hold what tools/docs_tables.py makes of the code and the runs."""

import importlib.util
from pathlib import Path

import pytest

TOOL = Path(__file__).resolve().parents[1] / "tools" / "docs_tables.py"
spec = importlib.util.spec_from_file_location("docs_tables", TOOL)
docs_tables = importlib.util.module_from_spec(spec)
spec.loader.exec_module(docs_tables)


def test_committed_tables_are_the_generated_ones():
    assert docs_tables.stale_tables() == []


def test_fill_replaces_only_between_the_markers():
    text = "a\n<!-- BEGIN TABLE t -->\nold\nrows\n<!-- END TABLE t -->\nb\n"
    filled = docs_tables.fill(text, {"t": "| x |"}, Path("page.md"))
    assert filled == "a\n<!-- BEGIN TABLE t -->\n| x |\n<!-- END TABLE t -->\nb\n"


def test_fill_names_a_table_without_markers():
    with pytest.raises(ValueError, match="'missing'"):
        docs_tables.fill("no markers here\n", {"missing": "| x |"}, Path("page.md"))


def test_every_run_names_its_command_commit_card_and_date_and_each_of_its_evaluations():
    for name, run in docs_tables.load_runs().items():
        info = run["run"]
        assert {"label", "command", "commit", "card", "date"} <= set(info), name
        assert set(info["evals"]) == set(run["evals"]), name
