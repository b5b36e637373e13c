"""The numpy helpers of dalog.learners.batch.numeric (for batch simulations) equal the
scalar learners' functions set by set."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from dalog.learners.base import argmax, sample, softmax
from dalog.learners.batch import numeric
from dalog.learners.batch._tables import SplitTable

rows = st.lists(st.lists(st.floats(-1.0, 1.0), min_size=3, max_size=3), min_size=1,
                max_size=6)


@settings(max_examples=60, deadline=None)
@given(rows, st.floats(0.02, 2.0), st.floats(0.0, 0.999999))
def test_softmax_sample_diverges_argmax_equal_the_scalar_ones(
        q: list[list[float]], tau: float, draw: float) -> None:
    arr = np.array(q).T  # (actions, P)
    taus = np.full(arr.shape[1], tau)
    p = numeric.softmax(arr.copy(), taus)
    for j, row in enumerate(q):
        want = softmax(row, tau)
        np.testing.assert_allclose(p[:, j], want, rtol=0, atol=1e-15)
    d = np.full(arr.shape[1], draw)
    own = numeric.sample(p, d)
    for j in range(arr.shape[1]):
        assert own[j] == sample(list(p[:, j]), draw)
        assert numeric.argmax(p)[j] == argmax(list(p[:, j]))
        for a in range(3):
            assert bool(numeric.diverges(p, d, a)[j]) == (own[j] != a)
    before = arr[1].copy()
    numeric.learn(arr, 1, -1.0, np.full(arr.shape[1], 0.25))
    np.testing.assert_array_equal(arr[1], before + 0.25 * (-1.0 - before))


def test_a_split_table_routes_each_set_to_its_own_rows() -> None:
    q0, tau = np.zeros(2), np.full(2, 0.16)
    t = SplitTable(3, 2, q0, tau)
    assert t.mode(1) == 0
    det = np.array([True, False])
    t.do_split(1, det, np.array([[0.5, 0.5], [0.1, 0.1]]), np.full((2, 2), 0.5),
               np.array([False, False]))
    assert t.mode(1) == 1 and t.n_split == [0, 1, 0]
    parent, child = t.rows(1, 0)
    got = t.get(t.q, parent, child, t.mode(1))
    np.testing.assert_array_equal(got[:, 0], [0.5, 0.1])  # set 0 reads its child
    np.testing.assert_array_equal(got[:, 1], [0.0, 0.0])  # set 1 its unsplit parent
    vis = t.visible()
    assert vis[:3].all() and vis[3 + 2, 0] and not vis[3 + 2, 1]
