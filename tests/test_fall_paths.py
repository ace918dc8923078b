"""``headstab fall-paths``: the heaviest falls of a rare-event run written as CSV, JSON and a
plot, and its bad settings refused before any work."""

from __future__ import annotations

import csv
import json

import pytest

from headstab_gym.cli import main


def test_fall_paths_writes_one_csv_row_per_recorded_draw(tmp_path, capsys) -> None:
    out = tmp_path / "fp"
    argv = ["fall-paths", "--model", "A", "--sigma", "0.01", "--top", "4"]
    argv += ["--excursions", "2000", "--out", str(out), "--quiet"]
    assert main(argv) == 0
    result = json.loads((out / "fall_paths.json").read_text())
    paths = result["fall_paths"]
    assert len(paths) == 4
    with open(out / "fall_paths.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == sum(len(p["draws"]) for p in paths)
    # the slope in rad is sigma times the standardised draw, row by row
    for r in rows:
        assert abs(float(r["slope_rad"]) - 0.01 * float(r["draw"])) < 1e-12
    assert {int(r["rank"]) for r in rows} == {0, 1, 2, 3}
    assert (out / "fall_paths.png").stat().st_size > 0
    printed = capsys.readouterr().out
    assert "heaviest falls carry" in printed and "pareto_k" in printed


@pytest.mark.parametrize(
    "bad",
    [
        ["--top", "0"],
        ["--top", "1000001"],
        ["--model", "C"],
        ["--excursions", "-3"],
        ["--ladder-top", "0.02", "--no-ladder"],
    ],
)
def test_bad_settings_are_usage_errors(tmp_path, bad) -> None:
    with pytest.raises(SystemExit) as e:
        main(["fall-paths", "--out", str(tmp_path / "x"), *bad])
    assert e.value.code == 2
