"""The Table 5.3-style comparison: measured columns, 'not trained' methods, thesis reference."""

import csv


import mjquad  # noqa: F401
from mjquad.cli import main
from mjquad.evaluation.compare import THESIS_TABLE_5_3, compare, markdown_table, thesis_row


def test_thesis_reference_numbers():
    assert len(THESIS_TABLE_5_3) == 12
    assert thesis_row("forest_0") == (3.86, 0.96, 0.98, 1.30)
    assert thesis_row("office_0") == (7.34, 1.93, 1.62, 4.38)
    assert thesis_row("racing_2") == (4.94, 1.37, 1.38, 3.80)
    assert thesis_row("obstacle_course_0") is None


def test_missing_policies_are_not_trained_and_never_get_numbers(tmp_path):
    comparison = compare(["office_0"], ["polynomial", f"ours={tmp_path}/{{track}}.npz"], runs=2)
    assert comparison.results[("office_0", "ours")] is None
    measured = comparison.results[("office_0", "polynomial")]
    assert measured.success_rate == 1.0 and measured.runs == 2
    table = markdown_table(comparison, runs=2)
    row = next(line for line in table.splitlines() if "office_0" in line)
    cells = [cell.strip() for cell in row.strip("|").split("|")]
    assert cells[:3] == ["office", "office_0", f"{measured.best_time_s:.2f}"]
    assert cells[3] == "100%" and cells[4:6] == ["not trained", "not trained"]
    assert cells[6:] == ["7.34", "1.93", "1.62", "4.38"]


def test_compare_command_writes_table_csv_and_plot(tmp_path):
    out = tmp_path / "cmp"
    assert main(["compare", "--tracks", "office_0", "--methods", "polynomial", "--runs", "2",
                 "--out", str(out)]) == 0
    with (out / "comparison.csv").open() as handle:
        rows = list(csv.reader(handle))
    assert rows[0][:4] == ["scene", "track", "polynomial best [s]", "polynomial success"]
    assert rows[1][1] == "office_0" and float(rows[1][2]) > 0
    from matplotlib.image import imread

    assert imread(out / "comparison.png")[..., :3].std() > 0.05
    assert "not ours" in (out / "comparison.md").read_text()
