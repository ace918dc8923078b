"""``headstab fall-paths``: the heaviest falls of a rare-event run written as CSV, JSON and a
plot, and its bad settings refused before any work."""

from __future__ import annotations

import csv
import json

import pytest

from headstab_gym.cli import main


def run_model_a(out, top: int, excursions: int) -> dict:
    """``headstab fall-paths`` on Model A at sigma 0.01, as a user calls it; its JSON."""
    argv = ["fall-paths", "--model", "A", "--sigma", "0.01", "--top", str(top)]
    argv += ["--excursions", str(excursions), "--out", str(out), "--quiet"]
    assert main(argv) == 0
    return json.loads((out / "fall_paths.json").read_text())


def test_fall_paths_writes_one_csv_row_per_recorded_draw(tmp_path, capsys) -> None:
    out = tmp_path / "fp"
    result = run_model_a(out, top=4, excursions=2000)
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


def test_largest_draw_bins_hold_every_fall_and_give_back_the_runs_effective_falls(
    tmp_path, capsys
) -> None:
    # every fall recorded (--top above the run's falls): the bins hold them all, their shares
    # of p_f (the core's weight shares) add up to 1, and the effective falls of the whole
    # sample follow from the bins alone, 1 / sum_b share_b^2 / ess_b, since a bin's Kish number
    # is share_b^2 / sum_{i in b} share_i^2: they must give back the estimator's own
    # `ess_falls`, computed by the core from the final sample's weights
    out = tmp_path / "fp"
    result = run_model_a(out, top=100_000, excursions=1500)
    bins = result["by_kick"]
    assert result["falls"] > 50 and sum(b["falls"] for b in bins) == result["falls"]
    assert abs(sum(b["share_of_p_f"] for b in bins) - 1.0) < 1e-9
    for b in bins:
        assert 1.0 - 1e-9 <= b["effective_falls"] <= b["falls"] + 1e-9
    pooled = 1.0 / sum(b["share_of_p_f"] ** 2 / b["effective_falls"] for b in bins)
    ess = result["diagnostics"]["ess_falls"]
    assert abs(pooled / ess - 1.0) < 1e-6, (pooled, ess)
    # each fall sits in the bin of its largest draw
    for p in result["fall_paths"]:
        k = max(p["draws"])
        assert any(b["kick_lo"] <= k < b["kick_hi"] for b in bins)
    with open(out / "fall_paths_by_kick.csv", newline="") as f:
        assert len(list(csv.DictReader(f))) == len(bins)
    assert "every fall, by largest draw" in capsys.readouterr().out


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
