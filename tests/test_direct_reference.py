"""``benchmarks/direct_reference.py``: a direct MFPT run in resumable chunks is the user's direct
estimate of the same episodes, however often it was stopped and resumed."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from headstab_gym.mfpt import mfpt

SCRIPT = Path(__file__).resolve().parents[1] / "benchmarks" / "direct_reference.py"


def _run(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, str(SCRIPT), *args], capture_output=True, text=True, timeout=120
    )


def test_resumed_chunks_equal_one_direct_call(tmp_path) -> None:
    out = tmp_path / "direct.jsonl"
    common = ["--model", "B", "--sigma", "0.03", "--seed", "3", "--out", str(out)]
    first = _run(*common, "--chunk", "8", "--budget-s", "0.5")
    assert first.returncode == 0, first.stderr
    n_first = sum(json.loads(line)["count"] for line in out.read_text().splitlines())
    second = _run(*common, "--chunk", "5", "--budget-s", "0.5")
    assert second.returncode == 0, second.stderr
    chunks = [json.loads(line) for line in out.read_text().splitlines()]
    episodes = sum(c["count"] for c in chunks)
    assert episodes > n_first
    # the resumed run continued at the next episode: the chunks tile 0 .. episodes
    assert sorted(c["first"] for c in chunks) == [
        sum(c["count"] for c in chunks[:i]) for i in range(len(chunks))
    ]
    ref = mfpt("B", 0.03, "direct", episodes=episodes, max_steps=4_000_000, seed=3, progress=False)
    line = second.stdout.strip().splitlines()[0]
    assert f"direct MFPT {ref.estimate:.4g} [{ref.ci95[0]:.4g}, {ref.ci95[1]:.4g}]" in line
    assert f"from {episodes} episodes, {ref.falls} falls" in line


@pytest.mark.parametrize("change", [["--seed", "4"], ["--max-steps", "1000"]])
def test_other_settings_refuse_the_file(tmp_path, change) -> None:
    out = tmp_path / "direct.jsonl"
    common = ["--model", "B", "--sigma", "0.03", "--out", str(out)]
    assert _run(*common, "--seed", "3", "--budget-s", "0.2").returncode == 0
    args = [*common, "--seed", "3", "--budget-s", "0", *change]
    refused = _run(*args)
    assert refused.returncode != 0
    assert "other settings" in refused.stderr


def test_a_chunk_cut_short_by_a_kill_is_dropped_and_rerun(tmp_path) -> None:
    out = tmp_path / "direct.jsonl"
    common = ["--model", "B", "--sigma", "0.03", "--seed", "3", "--out", str(out)]
    assert _run(*common, "--chunk", "4", "--budget-s", "0.3").returncode == 0
    whole = out.read_text().splitlines()
    assert len(whole) >= 2
    # the last chunk half written, as a kill during the append leaves it
    out.write_text("\n".join(whole[:-1]) + "\n" + whole[-1][: len(whole[-1]) // 2])
    resumed = _run(*common, "--chunk", "4", "--budget-s", "0")
    assert resumed.returncode == 0, resumed.stderr
    assert out.read_text().splitlines() == whole[:-1]
    again = _run(*common, "--chunk", "4", "--budget-s", "0.3")
    assert again.returncode == 0, again.stderr
    rows = [json.loads(line) for line in out.read_text().splitlines()]
    assert json.loads(whole[-1])["first"] in [r["first"] for r in rows]
    assert [r["first"] for r in rows] == [4 * i for i in range(len(rows))]
