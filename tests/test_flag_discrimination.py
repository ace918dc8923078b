"""``benchmarks/flag_discrimination.py``: its 2 x 2 table counts what a hand count of the runs
gives, and a short end-to-end run resumes without rerunning a seed."""

from __future__ import annotations

import csv
import importlib.util
import json
import subprocess
import sys
from pathlib import Path

SCRIPT = Path(__file__).resolve().parents[1] / "benchmarks" / "flag_discrimination.py"


def _module():
    spec = importlib.util.spec_from_file_location("flag_discrimination", SCRIPT)
    assert spec and spec.loader
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _row(lo: float, hi: float, reliable: bool, ess: float, k: float) -> dict:
    return {
        "ci95": [lo, hi],
        "estimate": (lo + hi) / 2,
        "relative_ci": (hi - lo) / (lo + hi),
        "reliable": reliable,
        "diagnostics": {"ess_falls": ess, "pareto_k": k},
    }


def test_the_table_counts_covering_and_missing_runs_by_flag() -> None:
    mod = _module()
    ref = {"estimate": 100.0, "ci95": [99.0, 101.0], "relative_ci": 0.01, "episodes": 10}
    rows = [
        _row(90, 110, True, 500, 0.2),  # reliable, covers
        _row(101, 130, True, 400, 0.3),  # reliable, misses high
        _row(80, 99.5, False, 50, 0.3),  # flagged by ESS, misses low
        _row(95, 105, False, 50, 0.9),  # flagged by both, covers
        _row(60, 70, False, 300, 0.8),  # flagged by k, misses
    ]
    text = mod.table(ref, rows)
    assert "| reliable | 1 | 1 | 1/2 (50 %) |" in text
    assert "| flagged | 1 | 2 | 2/3 (67 %) |" in text
    assert "| all | 2 | 3 | 3/5 (60 %) |" in text
    # ESS flags rows 3 and 4, one of them a miss; k flags rows 4 and 5, one a miss
    assert "| effective falls < 100 | 2 | 1/3 (33 %) | 1/2 (50 %) |" in text
    assert "| pareto_k >= 0.7 | 2 | 1/3 (33 %) | 1/2 (50 %) |" in text
    assert "| replicates disagree | 0 | 0/3 (0 %) | 0/0 |" in text


def test_a_short_run_writes_its_table_and_resumes(tmp_path) -> None:
    out = tmp_path / "fd"
    args = [
        sys.executable,
        str(SCRIPT),
        "--sigma",
        "0.03",
        "--seeds",
        "3",
        "--reference-episodes",
        "40",
        "--options",
        '{"excursions": 200, "pilot": 100}',
        "--out",
        str(out),
    ]
    first = subprocess.run(args, capture_output=True, text=True, timeout=300)
    assert first.returncode == 0, first.stderr
    runs = [json.loads(line) for line in (out / "runs.jsonl").read_text().splitlines()]
    assert sorted(r["seed"] for r in runs) == [0, 1, 2]
    assert (out / "flag_discrimination.png").stat().st_size > 0
    with (out / "flag_discrimination.csv").open() as f:
        table_rows = list(csv.DictReader(f))
    assert [int(r["seed"]) for r in table_rows] == [0, 1, 2]
    # the CSV's `misses` is the interval against the reference it names
    for r in table_rows:
        inside = float(r["ci_low"]) <= float(r["reference"]) <= float(r["ci_high"])
        assert int(r["misses"]) == (not inside)
    table = (out / "flag_discrimination.md").read_text()
    assert "| all |" in table
    again = subprocess.run(args, capture_output=True, text=True, timeout=300)
    assert again.returncode == 0, again.stderr
    # nothing rerun: the runs file and the table are unchanged
    assert len((out / "runs.jsonl").read_text().splitlines()) == 3
    assert (out / "flag_discrimination.md").read_text() == table
    assert "direct reference" not in again.stdout  # read back, not recomputed
    # a run killed while appending its line: the cut line is dropped and that seed rerun, to
    # the same result (each run is deterministic by its seed)
    lines = (out / "runs.jsonl").read_text().splitlines(keepends=True)
    (out / "runs.jsonl").write_text("".join(lines[:2]) + lines[2][:40])
    third = subprocess.run(args, capture_output=True, text=True, timeout=300)
    assert third.returncode == 0, third.stderr
    rerun = [json.loads(x) for x in (out / "runs.jsonl").read_text().splitlines()]
    before = [json.loads(x) for x in lines]
    assert [(r["seed"], r["estimate"], r["ci95"]) for r in rerun] == [
        (r["seed"], r["estimate"], r["ci95"]) for r in before
    ]
    assert (out / "flag_discrimination.md").read_text() == table
