"""dalog.learners.rng: counter-based draws (common random numbers), versions v1 (BLAKE2b) and v2
(Philox4x32-10), scalar and vectorised."""

from __future__ import annotations

import hashlib
import random

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from dalog.errors import ParameterError
from dalog.learners import rng
from dalog.learners.rng import (
    LEARNER,
    V1,
    V2,
    Domain,
    philox4x32,
    philox4x32_array,
    uniform,
    uniforms,
)

#: Random123's own known-answer vectors (tests/kat_vectors, "philox4x32 10" lines):
#: counter (4 words), key (2 words), expected output (4 words).
KAT = [
    ((0, 0, 0, 0), (0, 0), (0x6627E8D5, 0xE169C58D, 0xBC57AC4C, 0x9B00DBD8)),
    ((0xFFFFFFFF,) * 4, (0xFFFFFFFF,) * 2, (0x408F276D, 0x41C83B0E, 0xA20BC7C6, 0x6D5451FD)),
    ((0x243F6A88, 0x85A308D3, 0x13198A2E, 0x03707344), (0xA4093822, 0x299F31D0),
     (0xD16CFE09, 0x94FDCCEB, 0x5001E420, 0x24126EA1)),
]


@pytest.mark.parametrize(("counter", "key", "expected"), KAT)
def test_philox_matches_random123_known_answers(counter: tuple[int, int, int, int],
                                                key: tuple[int, int],
                                                expected: tuple[int, int, int, int]) -> None:
    """Both Philox forms reproduce Random123's published outputs (rounds, schedule, P-box)."""
    assert philox4x32(counter, key) == expected
    got = philox4x32_array(*(np.array([c]) for c in counter), *(np.array([k]) for k in key))
    assert tuple(int(g[0]) for g in got) == expected


words = st.integers(0, 2**32 - 1)


@given(st.lists(st.tuples(words, words, words, words, words, words), min_size=1,
                max_size=40))
def test_vectorised_philox_equals_scalar(rows: list[tuple[int, ...]]) -> None:
    """The numpy form is the scalar form element by element (any counters and keys)."""
    cols = [np.array(c, dtype=np.uint64) for c in zip(*rows, strict=True)]
    got = philox4x32_array(*cols)
    for i, r in enumerate(rows):
        assert tuple(int(g[i]) for g in got) == philox4x32(r[:4], r[4:])  # type: ignore[arg-type]


def test_vectorised_philox_crosses_its_block_size() -> None:
    """Arrays longer than one internal pass give the same words as element by element."""
    n = rng._BLOCK * 2 + 17
    c0 = np.arange(n, dtype=np.uint64)
    got = philox4x32_array(c0, 5, 6, 7, 8, 9)
    for i in (0, rng._BLOCK - 1, rng._BLOCK, n - 1):
        assert tuple(int(g[i]) for g in got) == philox4x32((i, 5, 6, 7), (8, 9))


def test_v2_draw_is_the_documented_philox_word() -> None:
    """uniform = lane of Philox(counter=(turn lo, turn hi, group, domain), key=seed) / 2**32."""
    seed, turn = 2**40 + 12345, 2**33 + 7
    group, lane = LEARNER.place("speech")
    assert (group, lane) == (0, 2)
    w = philox4x32((turn & 0xFFFFFFFF, turn >> 32, 0, LEARNER.word),
                   (seed & 0xFFFFFFFF, seed >> 32))
    assert uniform(seed, turn, "speech", V2) == w[2] / 2**32


def test_a_name_without_a_slot_draws_from_its_own_group() -> None:
    group, lane = LEARNER.place("gesture")
    assert group >= 2**31 and lane == 0
    assert LEARNER.place("gesture") == (group, lane)  # stable
    assert uniform(3, 4, "gesture") != uniform(3, 4, "memory")


@given(st.integers(0, 2**53 - 1), st.integers(0, 2**40),
       st.lists(st.sampled_from(["memory", "motion", "speech", "process", "x", "blink"]),
                min_size=1, max_size=6))
def test_uniforms_and_arrays_equal_one_at_a_time(seed: int, turn: int, names: list[str]
                                                 ) -> None:
    one = [uniform(seed, turn, n) for n in names]
    assert uniforms(seed, turn, names) == one
    arr = rng.uniforms_array(np.array([seed], dtype=np.uint64), np.array([turn]), names)
    assert arr[:, 0].tolist() == one


def test_arrays_broadcast_seeds_against_turns() -> None:
    seeds = np.array([0, 1, 2**52], dtype=np.uint64)
    turns = np.arange(1, 6)
    got = rng.uniforms_array(seeds[:, None], turns[None, :], ("motion", "speech"))
    assert got.shape == (2, 3, 5)
    assert got[1, 2, 3] == uniform(2**52, 4, "speech")


def test_domains_never_share_numbers() -> None:
    other = Domain("other", 99, ("memory",))
    assert other.uniform(1, 1, "memory") != LEARNER.uniform(1, 1, "memory")


def test_v1_is_the_top_53_bits_of_blake2b_over_the_fixed_encoding() -> None:
    """Old recordings keep their numbers: v1 is unchanged, pinned by its definition."""
    h = hashlib.blake2b(digest_size=8, person=b"dalog.rng.v1")
    h.update((42).to_bytes(8, "big") + (3).to_bytes(8, "big") + b"memory")
    expect = (int.from_bytes(h.digest(), "big") >> 11) / 2**53
    assert uniform(42, 3, "memory", V1) == expect
    assert uniform(0, 1, "motion", V1) == 0.5442944270077913
    assert uniform(2**63 - 1, 10**6, "speech", V1) == 0.43888646359688743
    assert uniforms(42, 3, ["memory", "x"], V1) == [expect, uniform(42, 3, "x", V1)]
    arr = rng.uniforms_array(np.array([42], dtype=np.uint64), 3, ["memory"], V1)
    assert arr[0, 0] == expect


@pytest.mark.parametrize("version", [V1, V2])
def test_draws_lie_in_unit_interval_and_look_uniform(version: str) -> None:
    xs = [uniform(9, t, "motion", version) for t in range(20000)]
    assert all(0.0 <= x < 1.0 for x in xs)
    mean = sum(xs) / len(xs)
    assert abs(mean - 0.5) < 0.01
    below = sum(x < 0.25 for x in xs) / len(xs)
    assert abs(below - 0.25) < 0.015


def test_v2_lanes_of_one_call_are_uncorrelated() -> None:
    """The four slots of a learner's turn come from one Philox call: not correlated."""
    a = LEARNER.uniforms_array(np.arange(20000, dtype=np.uint64), 1, ("memory", "motion",
                                                                          "speech", "process"))
    corr = np.corrcoef(a)
    assert np.all(np.abs(corr[np.triu_indices(4, 1)]) < 0.03)


@pytest.mark.parametrize("version", [V1, V2])
def test_keys_are_independent_and_order_does_not_matter(version: str) -> None:
    """Same key -> same number whatever was drawn before; other keys -> other numbers."""
    keys = [(s, t, b) for s in (0, 1, 99) for t in range(1, 30)
            for b in ("process", "speech", "memory", "motion")]
    first = {k: uniform(*k, version) for k in keys}
    shuffled = keys[:]
    random.Random(1).shuffle(shuffled)
    assert {k: uniform(*k, version) for k in shuffled} == first
    assert len(set(first.values())) == len(keys)


def test_out_of_range_seed_or_turn_or_version_is_a_parameter_error() -> None:
    with pytest.raises(ParameterError, match="seed"):
        uniform(-1, 0, "motion")
    with pytest.raises(ParameterError, match="turn"):
        uniform(0, -1, "motion", V1)
    with pytest.raises(ParameterError, match="rng version"):
        uniform(0, 0, "motion", "dalog.rng.v9")
    with pytest.raises(ParameterError, match="seeds must be >= 0"):
        rng.uniforms_array(np.array([-1]), 1, ["motion"])


def test_fresh_seeds_stay_below_two_to_the_53() -> None:
    seeds = [rng.fresh_seed() for _ in range(200)]
    assert all(0 <= s < 2**53 for s in seeds)
    assert len(set(seeds)) == 200
