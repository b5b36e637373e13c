"""The proper scores of Table II: CRPS, interval score, percentile, the mismatched null,
skill and its bootstrap; a wide interval cannot win."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from dalog.replication import scores as sc

unit = st.floats(0.0, 1.0, allow_nan=False)


def _crps_by_definition(x: list[float], y: float) -> float:
    a = np.asarray(x)
    return float(np.abs(a - y).mean() - 0.5 * np.abs(a[:, None] - a[None, :]).mean())


@settings(max_examples=200, deadline=None)
@given(st.lists(unit, min_size=1, max_size=30), unit)
def test_crps_is_its_definition_and_never_negative(x: list[float], y: float) -> None:
    got = float(sc.crps(np.asarray([x]), [y])[0])
    assert got == pytest.approx(_crps_by_definition(x, y), abs=1e-12)
    assert got >= -1e-12


def test_crps_of_a_uniform_sample_is_the_uniform_formula() -> None:
    x = np.linspace(0, 1, 2001)[None, :].repeat(3, axis=0)
    got = sc.crps(x, [0.0, 0.5, 0.9])
    assert got == pytest.approx([1 / 3, 1 / 12, 0.81 - 0.9 + 1 / 3], abs=1e-3)


def test_crps_rewards_sharpness_and_punishes_distance() -> None:
    rng = np.random.default_rng(0)
    sharp = 0.5 + 0.02 * rng.standard_normal(500)
    wide = rng.random(500)
    off = 0.8 + 0.02 * rng.standard_normal(500)
    c = sc.crps(np.stack([sharp, wide, off]), [0.5, 0.5, 0.5])
    assert c[0] < c[1] < c[2]
    assert float(sc.crps(np.full((1, 7), 0.3), [0.3])[0]) == pytest.approx(0.0, abs=1e-15)


def test_crps_leaves_nan_samples_out() -> None:
    x = np.asarray([[0.1, 0.4, np.nan, 0.9, np.nan]])
    assert sc.crps(x, [0.5])[0] == pytest.approx(_crps_by_definition([0.1, 0.4, 0.9], 0.5))
    assert np.isnan(sc.crps(np.full((1, 3), np.nan), [0.5])[0])


def test_interval_score_is_the_width_plus_twenty_times_the_miss() -> None:
    got = sc.interval_score([0.2, 0.2, 0.2], [0.6, 0.6, 0.6], [0.4, 0.1, 0.7])
    assert got == pytest.approx([0.4, 0.4 + 20 * 0.1, 0.4 + 20 * 0.1])


def test_percentile_is_the_mid_rank() -> None:
    x = np.asarray([[0.1, 0.2, 0.3, 0.4]])
    assert sc.percentile(x, [0.3])[0] == pytest.approx(2.5 / 4)
    assert sc.percentile(x, [0.0])[0] == 0.0 and sc.percentile(x, [1.0])[0] == 1.0


def _two(own_a: float, own_b: float, paper: tuple[float, float]) -> tuple[np.ndarray, ...]:
    samples = np.stack([np.full(50, own_a), np.full(50, own_b)])
    return samples, np.asarray(paper)


def test_the_null_scores_a_row_against_the_other_participants() -> None:
    samples, paper = _two(0.2, 0.8, (0.2, 0.8))
    null = sc.mismatched(samples, paper, ["A", "B"], ["c", "c"])
    assert null == pytest.approx([0.6, 0.6])
    model, nul = sc.resampled(samples, paper, ["A", "B"], ["c", "c"], resamples=20)
    k = sc.skill_of(model, nul)
    assert k.value == pytest.approx(1.0) and k.lo == pytest.approx(1.0)
    # the right values on the wrong participants: worse than the null
    samples, paper = _two(0.8, 0.2, (0.2, 0.8))
    model, nul = sc.resampled(samples, paper, ["A", "B"], ["c", "c"], resamples=20)
    assert sc.skill_of(model, nul).value < 0


def test_the_null_uses_only_the_same_column() -> None:
    samples = np.stack([np.full(10, 0.2), np.full(10, 0.9), np.full(10, 0.5)])
    null = sc.mismatched(samples, [0.2, 0.9, 0.5], ["A", "B", "A"], ["c", "c", "d"])
    assert null[:2] == pytest.approx([0.7, 0.7]) and np.isnan(null[2])  # no other in d


def test_no_wide_interval_can_win() -> None:
    """Paper values spread over [0, 1]: a uniform [0, 1] simulation has every value
    inside its interval, but its skill is below that of sharp, nearly right ones."""
    rng = np.random.default_rng(1)
    paper = rng.random(20)
    who = [f"P{i}" for i in range(20)]
    col = ["c"] * 20
    wide = rng.random((20, 200))
    sharp = paper[:, None] + 0.03 + 0.02 * rng.standard_normal((20, 200))
    cw, cs = sc.cell_scores(wide, paper, who, col), sc.cell_scores(sharp, paper, who, col)
    assert cw.counts()["wide"] >= 17 and cs.counts()["sharp"] == cs.counts()["inside"]
    assert sc.skill_value(sharp, paper, who, col) > 0.5 > sc.skill_value(wide, paper, who,
                                                                          col)


def test_the_bootstrap_is_reproducible_and_brackets_the_value() -> None:
    rng = np.random.default_rng(2)
    samples = rng.random((6, 40))
    paper = rng.random(6)
    who, col = ["A", "B", "C"] * 2, ["x"] * 3 + ["y"] * 3
    a = sc.skill_of(*sc.resampled(samples, paper, who, col, resamples=200))
    b = sc.skill_of(*sc.resampled(samples, paper, who, col, resamples=200))
    assert a == b and a.lo <= a.value <= a.hi and a.cells == 6
    c = sc.skill_of(*sc.resampled(samples, paper, who, col, resamples=200, key=5))
    assert (c.lo, c.hi) != (a.lo, a.hi)


def test_counts_split_hits_by_width() -> None:
    x = np.stack([np.linspace(0.4, 0.6, 101), np.linspace(0, 1, 101), np.linspace(0.3, 0.7,
                                                                                  101)])
    cs = sc.cell_scores(x, [0.5, 0.5, 0.95], ["A", "B", "C"], ["c"] * 3)
    assert cs.counts() == {"inside": 2, "sharp": 1, "wide": 1, "cells": 3}
    assert cs.counts(np.asarray([True, False, False]))["cells"] == 1
