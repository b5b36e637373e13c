"""Counter-based random numbers: the only randomness of learners and simulated teachers.

A draw is a pure function of (seed, turn, name) in a *domain* (the learners' draws and the
simulated teachers' draws never coincide although they share the session seed). There is
no generator state, so the numbers are the same on any machine, in any order of
evaluation, and a re-reduction with other parameters sees the *same* random number for
the same (turn, block): common random numbers.

Two versions exist; a recording names its own in ``SessionStart.rng``:

``dalog.rng.v2`` (the default since schema v2): **Philox4x32-10** (Salmon et al., SC'11:
the generator of Random123, cuRAND and TensorFlow), key = the seed (low word, high word),
counter = (turn low word, turn high word, group, domain). A domain lists its *slots*
(names); slot ``i`` is lane ``i % 4`` of group ``i // 4``, so the four draws of a
learner's turn come from one Philox call. A name that is not a slot has group
``2**31 | h`` (``h``: 31 bits of ``BLAKE2b-4(name, person=b"dalog.rng.v2")``) and lane 0,
so a new learner's block draws without registering anything. A draw is the 32-bit
output word times ``2**-32`` (resolution 2.3e-10, plenty for a choice among actions).
The same function is vectorised over numpy arrays of seeds and turns
(:meth:`Domain.uniforms_array`): the batch simulator and the sweep draw millions of
numbers in a few hundred numpy passes. Both forms are tested against Random123's own
known-answer vectors and against each other.

``dalog.rng.v1`` (recordings of schema v1, read through the upcaster): the learners'
draws were ``BLAKE2b(digest_size=8, person=b"dalog.rng.v1")`` of seed (8 bytes big
endian), turn (8 bytes) and the block name (UTF-8), top 53 bits. Kept so that every old
recording still verifies; it has no vectorised form (a loop over hashlib).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import cache, lru_cache
from hashlib import blake2b
from typing import Any, Final, Literal

import numpy as np
import numpy.typing as npt

from dalog.errors import ParameterError

RngVersion = Literal["dalog.rng.v1", "dalog.rng.v2"]
V1: Final = "dalog.rng.v1"
V2: Final = "dalog.rng.v2"
VERSIONS: Final[tuple[RngVersion, ...]] = (V1, V2)
DEFAULT: Final = V2

_MASK32: Final = 0xFFFFFFFF
_SCALE: Final = 2.0**-53
_SCALE32: Final = 2.0**-32
_LIMIT: Final = 1 << 64
# Philox4x32 multipliers and Weyl key increments (Random123).
_M0: Final = 0xD2511F53
_M1: Final = 0xCD9E8D57
_W0: Final = 0x9E3779B9
_W1: Final = 0xBB67AE85
_ROUNDS: Final = 10

U64 = npt.NDArray[np.uint64]
F64 = npt.NDArray[np.float64]


def _check(seed: int, turn: int) -> None:
    if not 0 <= seed < _LIMIT or not 0 <= turn < _LIMIT:
        raise ParameterError(
            f"rng: seed and turn must be integers in [0, 2**64) (got seed={seed}, turn={turn})"
        )


# --------------------------------------------------------------------------- Philox


def philox4x32(counter: tuple[int, int, int, int], key: tuple[int, int]
               ) -> tuple[int, int, int, int]:
    """Philox4x32-10 of one 128-bit counter (4 words) under a 64-bit key (2 words)."""
    c0, c1, c2, c3 = counter
    k0, k1 = key
    for _ in range(_ROUNDS):
        p0 = _M0 * c0
        p1 = _M1 * c2
        c0, c1, c2, c3 = (p1 >> 32) ^ c1 ^ k0, p1 & _MASK32, (p0 >> 32) ^ c3 ^ k1, \
            p0 & _MASK32
        k0 = (k0 + _W0) & _MASK32
        k1 = (k1 + _W1) & _MASK32
    return c0, c1, c2, c3


#: Elements per pass of :func:`philox4x32_array`: its ~100 numpy operations then work on
#: arrays that stay in the CPU cache (measured: several times faster than one pass over
#: 10**6 elements).
_BLOCK: Final = 16384
_LO32: Final = np.uint64(_MASK32)
_S32: Final = np.uint64(32)


def philox4x32_array(c0: npt.ArrayLike, c1: npt.ArrayLike, c2: npt.ArrayLike,
                     c3: npt.ArrayLike, k0: npt.ArrayLike, k1: npt.ArrayLike
                     ) -> tuple[U64, U64, U64, U64]:
    """:func:`philox4x32` over numpy arrays of 32-bit words (held as uint64), broadcast."""
    inputs = [np.asarray(x, dtype=np.uint64) for x in (c0, c1, c2, c3, k0, k1)]
    shape = np.broadcast_shapes(*(a.shape for a in inputs))
    # A word that is the same everywhere (a domain, a group) stays a scalar: only the
    # words that vary are laid out element by element.
    flat: list[U64 | np.uint64] = [
        np.uint64(a.reshape(-1)[0]) if a.size == 1 else
        np.ascontiguousarray(np.broadcast_to(a, shape)).reshape(-1) for a in inputs]
    n = math.prod(shape)
    out = [np.empty(n, dtype=np.uint64) for _ in range(4)]
    for lo in range(0, n, _BLOCK):
        hi = min(n, lo + _BLOCK)
        words = _philox_block(*(a if isinstance(a, np.uint64) else a[lo:hi] for a in flat))
        for o, w in zip(out, words, strict=True):
            o[lo:hi] = w
    return (out[0].reshape(shape), out[1].reshape(shape), out[2].reshape(shape),
            out[3].reshape(shape))


def _philox_block(c0: Any, c1: Any, c2: Any, c3: Any, k0: Any, k1: Any
                  ) -> tuple[U64, U64, U64, U64]:
    m0, m1 = np.uint64(_M0), np.uint64(_M1)
    w0, w1 = np.uint64(_W0), np.uint64(_W1)
    for _ in range(_ROUNDS):
        p0 = c0 * m0
        p1 = c2 * m1
        c0, c1, c2, c3 = (p1 >> _S32) ^ c1 ^ k0, p1 & _LO32, (p0 >> _S32) ^ c3 ^ k1, \
            p0 & _LO32
        k0 = (k0 + w0) & _LO32
        k1 = (k1 + w1) & _LO32
    return c0, c1, c2, c3


@lru_cache(maxsize=1024)
def _words(seed: int, turn: int, group: int, word: int) -> tuple[int, int, int, int]:
    """The four output words of one (seed, turn, group, domain); the last ones are kept,
    so the several draws a caller takes one at a time from a group cost one Philox call."""
    return philox4x32((turn & _MASK32, turn >> 32, group, word), (seed & _MASK32, seed >> 32))


@cache
def _name_group(name: str) -> int:
    digest = blake2b(name.encode("utf-8"), digest_size=4, person=b"dalog.rng.v2").digest()
    return (1 << 31) | (int.from_bytes(digest, "big") >> 1)


@dataclass(frozen=True)
class Domain:
    """A family of draws that never coincides with another domain's (its own key word).

    ``slots``: the names drawn most often, four to a Philox call (append only: moving a
    name changes its numbers).
    """

    label: str
    #: The counter's last word (32 bits).
    word: int
    slots: tuple[str, ...] = ()
    _where: dict[str, tuple[int, int]] = field(default_factory=dict, repr=False,
                                                compare=False)

    def __post_init__(self) -> None:
        for i, name in enumerate(self.slots):
            self._where[name] = divmod(i, 4)

    def place(self, name: str) -> tuple[int, int]:
        """(group, lane) of ``name``: its counter word and which of the 4 outputs."""
        got = self._where.get(name)
        return got if got is not None else (_name_group(name), 0)

    def uniform(self, seed: int, turn: int, name: str) -> float:
        """The number in [0, 1) of ``name`` on ``turn`` of a session with ``seed``."""
        _check(seed, turn)
        group, lane = self.place(name)
        return self._words(seed, turn, group)[lane] * _SCALE32

    def _words(self, seed: int, turn: int, group: int) -> tuple[int, int, int, int]:
        return _words(seed, turn, group, self.word)

    def uniforms(self, seed: int, turn: int, names: Sequence[str]) -> list[float]:
        """``[self.uniform(seed, turn, n) for n in names]``, one Philox call per group."""
        _check(seed, turn)
        words: dict[int, tuple[int, int, int, int]] = {}
        out = []
        for name in names:
            group, lane = self.place(name)
            w = words.get(group)
            if w is None:
                w = words[group] = self._words(seed, turn, group)
            out.append(w[lane] * _SCALE32)
        return out

    def uniform_array(self, seeds: npt.ArrayLike, turns: npt.ArrayLike, name: str) -> F64:
        """:meth:`uniform` over arrays of seeds and turns (broadcast together)."""
        out: F64 = self.uniforms_array(seeds, turns, (name,))[0]
        return out

    def uniforms_array(self, seeds: npt.ArrayLike, turns: npt.ArrayLike,
                       names: Sequence[str]) -> F64:
        """Shape ``(len(names), *broadcast(seeds, turns).shape)``: every name's draws."""
        s = _as_u64(seeds, "seed")
        t = _as_u64(turns, "turn")
        shape = np.broadcast_shapes(s.shape, t.shape)
        out = np.empty((len(names), *shape))
        done: dict[int, tuple[U64, U64, U64, U64]] = {}
        t_lo, t_hi = t & _LO32, t >> _S32
        s_lo, s_hi = s & _LO32, s >> _S32
        for i, name in enumerate(names):
            group, lane = self.place(name)
            w = done.get(group)
            if w is None:
                w = done[group] = philox4x32_array(t_lo, t_hi, group, self.word, s_lo, s_hi)
            out[i] = w[lane].astype(np.float64) * _SCALE32
        return out


def _as_u64(x: npt.ArrayLike, what: str) -> U64:
    a = np.asarray(x)
    if a.dtype == np.uint64:
        return a
    if a.dtype.kind not in "iu":
        raise ParameterError(f"rng: {what}s must be integers, got dtype {a.dtype}")
    if a.size and (a.min() < 0):
        raise ParameterError(f"rng: {what}s must be >= 0")
    return a.astype(np.uint64)


#: The learners' domain: the paper's four sampled blocks fill one Philox call.
LEARNER: Final = Domain("learner", 1, ("memory", "motion", "speech", "process"))


# --------------------------------------------------------------------------- v1


def _uniform_v1(seed: int, turn: int, block: str) -> float:
    h = blake2b(digest_size=8, person=b"dalog.rng.v1")
    h.update(seed.to_bytes(8, "big"))
    h.update(turn.to_bytes(8, "big"))
    h.update(block.encode("utf-8"))
    return (int.from_bytes(h.digest(), "big") >> 11) * _SCALE


def _uniforms_v1(seed: int, turn: int, blocks: Sequence[str]) -> list[float]:
    h0 = blake2b(seed.to_bytes(8, "big") + turn.to_bytes(8, "big"), digest_size=8,
                 person=b"dalog.rng.v1")
    out = []
    for block in blocks:
        h = h0.copy()
        h.update(block.encode("utf-8"))
        out.append((int.from_bytes(h.digest(), "big") >> 11) * _SCALE)
    return out


# --------------------------------------------------------------------------- learners


def check_version(version: str) -> RngVersion:
    """``version`` if it is a known rng version, else ParameterError."""
    if version not in VERSIONS:
        raise ParameterError(f"unknown rng version '{version}' (known: {', '.join(VERSIONS)})")
    return version


def uniform(seed: int, turn: int, block: str, version: str = DEFAULT) -> float:
    """The learner's random number in [0, 1) of ``block`` on ``turn`` of a session."""
    if version == V2:
        return LEARNER.uniform(seed, turn, block)
    _check(seed, turn)
    check_version(version)
    return _uniform_v1(seed, turn, block)


def uniforms(seed: int, turn: int, blocks: Sequence[str], version: str = DEFAULT
             ) -> list[float]:
    """``[uniform(seed, turn, b, version) for b in blocks]``, computed together."""
    if version == V2:
        return LEARNER.uniforms(seed, turn, blocks)
    _check(seed, turn)
    check_version(version)
    return _uniforms_v1(seed, turn, blocks)


def uniforms_array(seeds: npt.ArrayLike, turns: npt.ArrayLike, blocks: Sequence[str],
                   version: str = DEFAULT) -> F64:
    """The learner's draws over arrays: shape ``(len(blocks), *broadcast shape)``."""
    if version == V2:
        return LEARNER.uniforms_array(seeds, turns, blocks)
    check_version(version)
    s = np.asarray(seeds)
    t = np.asarray(turns)
    shape = np.broadcast_shapes(s.shape, t.shape)
    sb, tb = np.broadcast_to(s, shape), np.broadcast_to(t, shape)
    out = np.empty((len(blocks), *shape))
    for idx in np.ndindex(*shape):
        row = _uniforms_v1(int(sb[idx]), int(tb[idx]), blocks)
        for i, x in enumerate(row):
            out[(i, *idx)] = x
    return out


#: Seeds a session draws by default stay below 2**53, which JSON readers in JavaScript
#: (Foxglove) hold exactly.
SAFE_SEED_LIMIT: Final = 1 << 53


def fresh_seed() -> int:
    """A new random seed in [0, 2**53) from the operating system (recorded by the caller)."""
    import os

    return int.from_bytes(os.urandom(8), "big") >> 11
