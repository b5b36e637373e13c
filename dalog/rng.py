"""Counter-based random numbers: the only randomness of the learners.

``uniform(seed, turn, block)`` is a pure function of its three arguments. It hashes a fixed
byte encoding of them with BLAKE2b and turns the top 53 bits of the digest into a float in
[0, 1). There is no generator state, so the numbers are the same on any machine, in any
order of evaluation, and a re-reduction with other parameters sees the *same* random
number for the same (turn, block): common random numbers.

Encoding (version 1, never to change without a new personalisation string)::

    BLAKE2b(digest_size=8, person=b"dalog.rng.v1")
        .update(seed as 8 bytes big-endian unsigned)
        .update(turn as 8 bytes big-endian unsigned)
        .update(block as UTF-8)

The seed and the turn have fixed widths, so the block name (the rest) is unambiguous.
"""

from __future__ import annotations

from hashlib import blake2b
from typing import Final

from dalog.errors import ParameterError

_PERSON: Final = b"dalog.rng.v1"
_SCALE: Final = 2.0**-53
_LIMIT: Final = 2**64


def _check(seed: int, turn: int) -> None:
    if not 0 <= seed < _LIMIT or not 0 <= turn < _LIMIT:
        raise ParameterError(
            f"rng: seed and turn must be integers in [0, 2**64) (got seed={seed}, turn={turn})"
        )


def uniform(seed: int, turn: int, block: str) -> float:
    """The random number in [0, 1) of ``block`` on ``turn`` of a session with ``seed``."""
    _check(seed, turn)
    h = blake2b(digest_size=8, person=_PERSON)
    h.update(seed.to_bytes(8, "big"))
    h.update(turn.to_bytes(8, "big"))
    h.update(block.encode("utf-8"))
    return (int.from_bytes(h.digest(), "big") >> 11) * _SCALE


def uniforms(seed: int, turn: int, blocks: tuple[bytes, ...]) -> list[float]:
    """``[uniform(seed, turn, b) for b in blocks]``, the block names given UTF-8 encoded.

    Faster for several blocks of one turn: the hash of (seed, turn) is computed once and
    copied for each block (the same bytes are hashed, so the same numbers come out).
    """
    _check(seed, turn)
    h0 = blake2b(seed.to_bytes(8, "big") + turn.to_bytes(8, "big"), digest_size=8,
                 person=_PERSON)
    from_bytes = int.from_bytes
    out = []
    for block in blocks:
        h = h0.copy()
        h.update(block)
        out.append((from_bytes(h.digest(), "big") >> 11) * _SCALE)
    return out
