"""What the batch reducer derives, for every parameter set (axis 0 = P)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, fields, replace
from typing import Any, Final

import numpy as np
import numpy.typing as npt

F64 = npt.NDArray[np.float64]
I64 = npt.NDArray[np.int64]
Bool = npt.NDArray[np.bool_]


@dataclass(frozen=True)
class BatchHistory:
    """Per-decision and per-reward numbers (``history=True``; memory grows with D, R).

    ``decision_probabilities[block]``: (P, D, actions) of each draw block;
    ``decision_state[block]``: (P, D) row index (into ``BatchResult.states[block]``) of
    the state used; ``q_after``/``p_after[block]``: (P, R, rows, actions) after each
    reward; ``visible_after[block]``: (P, R, rows), the rows that reward's QSnapshot shows.
    """

    decision_probabilities: Mapping[str, F64]
    decision_state: Mapping[str, I64]
    q_after: Mapping[str, F64]
    p_after: Mapping[str, F64]
    visible_after: Mapping[str, Bool]


@dataclass(frozen=True)
class BatchResult:
    """What the batch reducer derived, for every parameter set (axis 0 = P).

    ``states``/``actions``: the row keys and actions of each block (stepwise motion and
    speech: the particles, then ``<particle>_yes``/``_no`` of each; stepwise memory:
    ``object_word``; switching memory: the objects with the words as actions).
    ``q``/``p``/``visible``: the final tables and the rows the last QSnapshot would show.
    ``divergence_total``/``divergence_first`` (P,): decisions with a divergent block,
    turn of the first (-1: none). Per decision (``run(..., decisions=True)``, else
    shape (P, 0)): ``divergence_bits`` (P, D), bit ``b`` set when block
    ``divergence_blocks[b]`` diverged on decision ``d`` (``divergent`` unpacks it to
    (P, D, blocks)); switching only: ``recall_probability`` (P, D, NaN after memorize)
    and ``verified`` (P, D) (stepwise: shape (P, 0)). ``split_turn``/``split_probability``
    (P, len(split_blocks), particles); ``policy_turn`` (P,); ``criterion_turn`` (P,
    len(criterion_blocks), particles) where ``criterion_defined``. -1 = none.
    """

    learner: str
    size: int
    particles: tuple[str, ...]
    states: Mapping[str, tuple[str, ...]]
    actions: Mapping[str, tuple[str, ...]]
    q: Mapping[str, F64]
    p: Mapping[str, F64]
    visible: Mapping[str, Bool]
    decision_turn: I64
    decision_attempt: I64
    divergence_blocks: tuple[str, ...]
    divergence_total: I64
    divergence_first: I64
    divergence_bits: npt.NDArray[np.uint8]
    recall_probability: F64
    verified: Bool
    split_blocks: tuple[str, ...]
    split_turn: I64
    split_probability: F64
    policy_turn: I64
    reward_turn: I64
    criterion_blocks: tuple[str, ...]
    criterion_turn: I64
    criterion_defined: Bool
    threshold: float
    history: BatchHistory | None = None

    @property
    def divergent(self) -> Bool:
        """(P, D, blocks): whether each block diverged on each decision."""
        bits = np.arange(len(self.divergence_blocks), dtype=np.uint8)
        return np.asarray((self.divergence_bits[:, :, None] >> bits) & 1, dtype=np.bool_)

    def divergence_count(self) -> I64:
        """Per parameter set, the decisions with at least one divergent block."""
        return self.divergence_total

    def first_divergence_turn(self) -> I64:
        """Per parameter set, the turn of the first divergent decision (-1: none)."""
        return self.divergence_first

    def divergences(self, j: int) -> list[tuple[int, int, tuple[str, ...]]]:
        """Parameter set ``j``'s divergences as (turn, attempt, blocks), in order (needs
        the per-decision bits: ``run(..., decisions=True)``)."""
        if self.divergence_bits.shape[1] != len(self.decision_turn):
            raise ValueError("this result keeps no per-decision divergences")
        out = []
        bits = self.divergence_bits[j]
        for d in np.flatnonzero(bits).tolist():
            blocks = tuple(b for k, b in enumerate(self.divergence_blocks)
                           if int(bits[d]) >> k & 1)
            out.append((int(self.decision_turn[d]), int(self.decision_attempt[d]), blocks))
        return out

    def splits(self, j: int) -> list[tuple[int, str, str]]:
        """Parameter set ``j``'s splits as (turn, block, parent), in StateSplit order."""
        out = []
        for b, block in enumerate(self.split_blocks):
            for i, particle in enumerate(self.particles):
                t = int(self.split_turn[j, b, i])
                if t >= 0:
                    out.append((t, b, block, particle))
        return [(t, block, parent) for t, _, block, parent in sorted(out)]



def pack_bits(div: Bool) -> npt.NDArray[np.uint8]:
    """(D, blocks, P) flags -> (P, D) bit flags."""
    out = np.zeros(div.shape[::2], dtype=np.uint8)
    for b in range(div.shape[1]):
        out |= div[:, b].astype(np.uint8) << np.uint8(b)
    return np.ascontiguousarray(out.T)


def to_p_first(x: npt.NDArray[Any]) -> npt.NDArray[Any]:
    """(..., P) -> (P, ...)."""
    return np.ascontiguousarray(np.moveaxis(x, -1, 0))



_PER_SET: Final = ("divergence_total", "divergence_first", "divergence_bits",
                   "recall_probability", "verified", "split_turn", "split_probability",
                   "policy_turn", "criterion_turn")
_PER_SET_MAPS: Final = ("q", "p", "visible")


def _cat_maps(maps: Sequence[Mapping[str, npt.NDArray[Any]]]) -> dict[str, npt.NDArray[Any]]:
    return {k: np.concatenate([m[k] for m in maps]) for k in maps[0]}


def concat(parts: Sequence[BatchResult]) -> BatchResult:
    """The results of consecutive blocks of parameter sets as one result."""
    if len(parts) == 1:
        return parts[0]
    first = parts[0]
    changes: dict[str, Any] = {k: np.concatenate([getattr(r, k) for r in parts])
                               for k in _PER_SET}
    changes |= {k: _cat_maps([getattr(r, k) for r in parts]) for k in _PER_SET_MAPS}
    changes["size"] = sum(r.size for r in parts)
    if first.history is not None:
        hs = [r.history for r in parts]
        changes["history"] = BatchHistory(**{
            f.name: _cat_maps([getattr(h, f.name) for h in hs if h is not None])
            for f in fields(BatchHistory)})
    return replace(first, **changes)
