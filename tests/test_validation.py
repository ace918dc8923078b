"""Long validations, selected by ``-m slow`` (CI runs them; the default run leaves them out).

Each compares two independent estimators of the same number: the direct Monte Carlo mean of
Model B at sigma = 0.02 (MFPT about 450 steps, so a few thousand episodes pin it to a few
percent) against the rare-event estimators, which reach it by a different route (importance
sampling of the slopes, and multilevel splitting, over excursions from the limit kernel).
"""

from __future__ import annotations

import math

import pytest

from headstab_gym.mfpt import mfpt

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def direct_b_002():
    r = mfpt("B", 0.02, "direct", episodes=2500, seed=11)
    assert r.censored == 0 and r.falls == 2500
    assert r.relative_ci < 0.06, r
    return r


def _overlap(a, b) -> bool:
    return a.ci95[0] <= b.ci95[1] and b.ci95[0] <= a.ci95[1]


@pytest.mark.parametrize("rare_method", ["is", "ams", "kick"])
def test_rare_event_mfpt_of_model_b_agrees_with_direct_at_sigma_002(direct_b_002, rare_method):
    r = mfpt("B", 0.02, "rare", rare_method=rare_method, seed=5, max_wall_s=240.0)
    assert math.isfinite(r.estimate) and r.estimate > 0
    assert r.reliable, r.diagnostics
    assert _overlap(r, direct_b_002), (r.estimate, r.ci95, direct_b_002.ci95)
    # and the estimates within 12 % (each side's relative half-width is near 5 % and 9 %). The
    # excursions start from the kernel's entrance pool: from the limit cycle, importance
    # sampling read 6.4 % high over 20 seeds; from the pool, 2.3 % (within 1.4 combined s.e.),
    # its intervals covering a 6000-episode direct value in 19 of 20 runs (`-m calibration`).
    # (splitting: 15 %; its p_f is the mean of 8 right-skewed runs, see rust/tests/mfpt_coverage.rs)
    # (the kick's conditional Monte Carlo: its relative half-width here is near 10 %)
    tol = 0.15 if rare_method == "ams" else 0.12
    assert abs(math.log(r.estimate / direct_b_002.estimate)) < tol


def test_renewal_mfpt_of_model_b_agrees_with_direct_at_sigma_002(direct_b_002):
    r = mfpt("B", 0.02, "renewal", seed=3)
    assert _overlap(r, direct_b_002), (r.estimate, r.ci95, direct_b_002.ci95)
