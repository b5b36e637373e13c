"""dalog.rng: counter-based, keyed-hash draws (common random numbers)."""

from __future__ import annotations

import hashlib
import random

import pytest

from dalog.errors import ParameterError
from dalog.rng import uniform


def test_golden_values_pin_the_encoding() -> None:
    """Fixed numbers: any change of the byte encoding or hash changes every recording."""
    assert uniform(0, 1, "motion") == 0.5442944270077913
    assert uniform(12345, 7, "process") == 0.13314241125706083
    assert uniform(2**63 - 1, 10**6, "speech") == 0.43888646359688743


def test_top_53_bits_of_blake2b_over_fixed_encoding() -> None:
    h = hashlib.blake2b(digest_size=8, person=b"dalog.rng.v1")
    h.update((42).to_bytes(8, "big") + (3).to_bytes(8, "big") + b"memory")
    expect = (int.from_bytes(h.digest(), "big") >> 11) / 2**53
    assert uniform(42, 3, "memory") == expect


def test_draws_lie_in_unit_interval_and_look_uniform() -> None:
    xs = [uniform(9, t, "motion") for t in range(20000)]
    assert all(0.0 <= x < 1.0 for x in xs)
    mean = sum(xs) / len(xs)
    assert abs(mean - 0.5) < 0.01
    below = sum(x < 0.25 for x in xs) / len(xs)
    assert abs(below - 0.25) < 0.015


def test_keys_are_independent_and_order_does_not_matter() -> None:
    """Same key -> same number whatever was drawn before; other keys -> other numbers."""
    keys = [(s, t, b) for s in (0, 1, 99) for t in range(1, 30)
            for b in ("process", "speech", "memory", "motion")]
    first = {k: uniform(*k) for k in keys}
    shuffled = keys[:]
    random.Random(1).shuffle(shuffled)
    assert {k: uniform(*k) for k in shuffled} == first
    assert len(set(first.values())) == len(keys)


def test_out_of_range_seed_or_turn_is_a_parameter_error() -> None:
    with pytest.raises(ParameterError, match="seed"):
        uniform(-1, 0, "motion")
    with pytest.raises(ParameterError, match="turn"):
        uniform(0, -1, "motion")
