"""Calibration of the rare-event intervals on Model B, where direct Monte Carlo can check them.

Selected by ``-m calibration`` (about an hour on 2 cores for the three proposals, the direct
references computed once and shared; the template's sigma 0.0175 case alone, its reference
included, took 20 minutes at the last measurement. CI leaves it out; the closing notes of
issue 10 record its measured runs). At each texture a direct estimate with an interval several
times tighter than a rare-event one is the reference; then ``SEEDS`` independent runs of
``mfpt(..., "rare")`` (importance sampling from the kernel's entrance distribution, under the
default mixture proposal, under the state tilt, and under the state tilt with the fall-path
template) must cover it with their 95 % intervals in 85-100 % of the runs: with 20 runs that
is 17 or more (a correct 95 % interval passes with probability 0.98; one covering 75 % of the
time passes with probability 0.23, one covering 60 % with 0.016). The run-to-run spread of the
estimates must also match their stated widths (the intervals are not padded): the standard
deviation of the log estimates lies within a factor 2 of the mean stated log half-width / 1.96.
"""

from __future__ import annotations

import functools
import math
import statistics

import pytest

from headstab_gym.mfpt import MfptResult, mfpt

pytestmark = pytest.mark.calibration

SEEDS = 20


@functools.cache
def _reference(sigma: float, episodes: int) -> MfptResult:
    return mfpt("B", sigma, "direct", episodes=episodes, seed=99, max_steps=1_000_000)


@pytest.mark.parametrize(
    ("proposal", "options"),
    [
        pytest.param("mixture", {}, id="mixture"),
        pytest.param("state_tilt", {}, id="state_tilt"),
        pytest.param("state_tilt", {"path_template": True}, id="state_tilt+path_template"),
    ],
)
# sigma 0.02 needs the larger reference since the rare-event runs grow in place (half-widths
# near 0.06): with 6000 episodes it read 439.0 [427.9, 450.2], 2 of its sds below a 16,000-episode
# run (453.0 [446.0, 460.0], seed 7), and 16 of 20 state-tilt intervals covered it (mean 454.4)
# sigma 0.0175 likewise since the template's runs reach half-widths near 0.06: against 4000
# episodes (1955 [1895, 2015], relative half-width 0.031) they failed the tightness check
@pytest.mark.parametrize(("sigma", "episodes"), [(0.02, 16000), (0.0175, 16000)])
def test_rare_event_intervals_cover_the_direct_value(
    sigma: float, episodes: int, proposal: str, options: dict[str, bool]
) -> None:
    ref = _reference(sigma, episodes)
    assert ref.censored == 0, ref
    runs = [
        mfpt("B", sigma, "rare", seed=1000 + s, max_wall_s=60.0, proposal=proposal, **options)
        for s in range(SEEDS)
    ]
    # the reference is much tighter than a single rare-event run
    assert ref.relative_ci < 0.5 * statistics.median(r.relative_ci for r in runs)
    covers = [r.ci95[0] <= ref.estimate <= r.ci95[1] for r in runs]
    covered = sum(covers)
    # whether `reliable` flagged the runs that miss (benchmarks/flag_discrimination.py tabulates
    # this over many short runs); recorded, not asserted: 20 runs hold about one miss
    flagged_misses = sum(not c and not r.reliable for c, r in zip(covers, runs, strict=True))
    logs = [math.log(r.estimate) for r in runs]
    stated = statistics.mean(math.log(r.ci95[1] / r.ci95[0]) / 2 / 1.96 for r in runs)
    spread = statistics.stdev(logs)
    mean = statistics.mean(r.estimate for r in runs)
    label = "+".join([proposal, *options])
    summary = (
        f"{label}, sigma {sigma}: direct {ref.estimate:.1f} {ref.ci95}; rare mean "
        f"{mean:.1f}, covered {covered}/{SEEDS}, log sd {spread:.3f} vs stated {stated:.3f}; "
        f"reliable {sum(r.reliable for r in runs)}/{SEEDS}; of the {SEEDS - covered} misses "
        f"{flagged_misses} flagged"
    )
    print(summary)
    assert covered >= 17, summary
    assert 0.5 * stated < spread < 2.0 * stated, summary
