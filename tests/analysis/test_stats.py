"""dalog.analysis.stats: censored times to criterion and paired bootstrap, on hand-worked
examples."""

from __future__ import annotations

import numpy as np
import pytest

from dalog.analysis import stats


def test_kaplan_meier_by_hand() -> None:
    """Times 2, 3, 3+, 5, 8+ (+: censored). At 2: 5 at risk, 1 event: S = 4/5 = 0.8.
    At 3: 4 at risk (the censored 3 still counts), 1 event: 0.8 * 3/4 = 0.6. At 5: 2 at
    risk, 1 event: 0.6 * 1/2 = 0.3. The median is 5, the first time S <= 0.5."""
    t, s = stats.kaplan_meier([2, 3, 3, 5, 8], [True, True, False, True, False])
    assert t.tolist() == [2, 3, 5]
    assert s == pytest.approx([0.8, 0.6, 0.3])
    assert stats.km_median([2, 3, 3, 5, 8], [True, True, False, True, False]) == 5


def test_km_median_is_none_when_half_never_reach() -> None:
    """Times 4, 6, then three censored at 10: S falls to 0.8, 0.6 and stays above 0.5."""
    assert stats.km_median([4, 6, 10, 10, 10], [1, 1, 0, 0, 0]) is None
    assert stats.reached([1, 1, 0, 0, 0]) == 0.4


def test_without_censoring_km_median_is_the_lower_median() -> None:
    assert stats.km_median([7, 1, 3, 9], [1, 1, 1, 1]) == 3  # S: 0.75, 0.5 at 3
    assert stats.km_median([5], [1]) == 5


def test_restricted_mean_counts_censored_sessions_at_the_horizon() -> None:
    """(2 + 4 + 10 + 10) / 4 = 6.5 with horizon 10; a time past the horizon counts 10."""
    assert stats.restricted_mean([2, 4, 10, 10], [1, 1, 0, 0], 10) == 6.5
    assert stats.restricted_mean([2, 12], [1, 1], 10) == 6.0


def test_interval_uses_linear_quantiles() -> None:
    """0..100: the median is 50, the 5 % and 95 % quantiles 5 and 95."""
    iv = stats.interval(np.arange(101))
    assert (iv.estimate, iv.lo, iv.hi, iv.n) == pytest.approx((50.0, 5.0, 95.0, 101))
    with pytest.raises(ValueError):
        stats.interval([])


def test_paired_bootstrap_of_a_constant_shift_is_exact() -> None:
    """b = a - 1 seed by seed: every resample's mean difference is exactly 1."""
    a = np.asarray([0.2, 0.9, 0.4, 0.7, 0.1])
    iv = stats.paired_bootstrap(a, a - 1.0)
    assert (iv.estimate, iv.lo, iv.hi, iv.n) == pytest.approx((1.0, 1.0, 1.0, 5))
    assert iv.excludes_zero()


def test_paired_bootstrap_pairs_the_seeds() -> None:
    """Large seed-to-seed spread but a small, consistent difference: the paired interval
    is narrow and excludes 0; an unpaired look (shuffled b) would not."""
    rng = np.random.default_rng(3)
    base = rng.normal(0, 10, size=200)
    a, b = base + 0.5 + rng.normal(0, 0.1, 200), base
    iv = stats.paired_bootstrap(a, b)
    assert 0.4 < iv.lo < 0.5 < iv.hi < 0.6
    shuffled = stats.paired_bootstrap(a, rng.permutation(b))
    assert not shuffled.excludes_zero()


def test_paired_bootstrap_is_reproducible_and_checks_its_input() -> None:
    a, b = np.arange(10.0), np.arange(10.0)[::-1]
    assert stats.paired_bootstrap(a, b) == stats.paired_bootstrap(a, b)
    assert stats.paired_bootstrap(a, b, key=1) != stats.paired_bootstrap(a, b)
    with pytest.raises(ValueError):
        stats.paired_bootstrap(a, b[:3])


def test_censored_rows_and_their_statistics() -> None:
    """Criterion turns 30, never (-1), 80, and 120 beyond a horizon of 100."""
    rows = stats.censored_rows([30, -1, 80, 120], 100)
    assert rows.tolist() == [[30, 1], [100, 0], [80, 1], [100, 0]]
    assert stats.reached_of_rows(rows) == 0.5
    assert stats.rmst_of_rows(100)(rows) == (30 + 100 + 80 + 100) / 4
    diff = stats.paired_bootstrap(stats.censored_rows([10, 20], 50),
                                  stats.censored_rows([30, -1], 50), stats.rmst_of_rows(50))
    assert diff.estimate == (15 - 40)


def test_paired_bootstrap_means_is_paired_bootstrap_for_many_rows() -> None:
    rng = np.random.default_rng(5)
    a, b = rng.normal(size=(3, 40)), rng.normal(size=(3, 40))
    est, lo, hi = stats.paired_bootstrap_means(a, b)
    for j in range(3):
        one = stats.paired_bootstrap(a[j], b[j])
        assert (est[j], lo[j], hi[j]) == pytest.approx((one.estimate, one.lo, one.hi),
                                                       abs=1e-12)
