"""The validation report keeps each case's latest rows (issue 35, item 4): a fast run
does not drop the slow cases' rows, and `--only` updates the rows of its cases (before,
the fast suite overwrote the slow report and `--only` wrote no report at all)."""

import importlib.util
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def validation():
    spec = importlib.util.spec_from_file_location("validation_run", ROOT / "validation" / "run.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _rows(validation, value):
    return [validation.row("a quantity", value, "1 +- 0.1", "a source", abs(value - 1) <= 0.1)]


def test_a_case_run_alone_replaces_only_its_own_rows(validation, tmp_path):
    results = tmp_path / "results"
    validation.record_case("fast_case", _rows(validation, 1.05), 2.0, results)
    validation.record_case("slow_case", _rows(validation, 0.5), 900.0, results)
    report = validation.render_report(["fast_case", "slow_case", "never_run"], results)
    assert "| fast_case | a quantity | 1.05 |" in report
    assert "| slow_case | a quantity | 0.5 |" in report and "**FAIL**" in report
    assert "Not run yet: never_run." in report
    # the fast case again (as `make validate` or `--only fast_case` runs it): the slow
    # case's row stays, the fast one is the new one
    validation.record_case("fast_case", _rows(validation, 0.98), 2.0, results)
    report = validation.render_report(["fast_case", "slow_case", "never_run"], results)
    assert "| fast_case | a quantity | 0.98 |" in report and "1.05" not in report
    assert "| slow_case | a quantity | 0.5 |" in report
    assert report.count("- fast_case: ") == 1 and "- slow_case: " in report


def test_the_report_names_each_cases_date_commit_and_machine(validation, tmp_path):
    record = validation.record_case("a_case", _rows(validation, 1.0), 3.5, tmp_path)
    assert record["date"].endswith("UTC") and record["machine"].startswith("cpu ")
    line = next(
        line for line in validation.render_report(["a_case"], tmp_path).splitlines()
        if line.startswith("- a_case:")
    )  # fmt: skip
    assert record["date"] in line and "3.5 s" in line and record["machine"] in line
