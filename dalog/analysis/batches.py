"""The per-session tables of many sessions, computed a batch of sessions at a time.

Every table of :mod:`dalog.analysis` has rows of one session each (a test holds them to
it), so the table of many sessions is the concatenation of those of its batches: memory
is bounded by a batch, not by the number of sessions (``dalog table --from``). Pure: the
batches are tables (lazy frames) like any other, from :meth:`dalog.dataset.Dataset.batches`.

Give every batch the particles of all the sessions (``"_particles"``, see
:func:`~dalog.analysis.with_turns`) so that columns and state order agree across batches.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence

import polars as pl

from dalog.analysis._base import Tables
from dalog.analysis.tables import KEY_ACTIONS, outcomes, pivot_outcomes


def across(fn: Callable[[Tables], pl.DataFrame], batches: Iterable[Tables]) -> pl.DataFrame:
    """``fn`` of every batch, concatenated, by participant then file (each session's rows
    in the order ``fn`` gave them)."""
    parts = [fn(b) for b in batches]
    if not parts:
        raise ValueError("no batches")
    return (pl.concat(parts, how="diagonal_relaxed")
            .sort("participant", "file", nulls_last=True, maintain_order=True))


def outcome_table(batches: Iterable[Tables], base: pl.DataFrame, particles: Sequence[str], *,
                  at_turn: int | None = None,
                  key_actions: Mapping[str, Sequence[tuple[str, str | None, str]]]
                  = KEY_ACTIONS, by_state: bool = False) -> pl.DataFrame:
    """Table II of the batches' sessions (``base``: file, participant, learner, turns)."""
    long = across(lambda b: outcomes(b, at_turn=at_turn, key_actions=key_actions), batches)
    return pivot_outcomes(long, base, particles, key_actions=key_actions, by_state=by_state)


def in_order(fn: Callable[[Tables], pl.DataFrame], batches: Iterable[Tables],
             then: Sequence[str] = ()) -> Iterator[pl.DataFrame]:
    """``fn`` of each batch in turn, its sessions in the order of the batches' sessions
    table, then by ``then`` (a table too large to hold at once, e.g. curves, is written
    part by part)."""
    for b in batches:
        order = b["sessions"].lazy().select("file").with_row_index("_rank").collect()
        yield (fn(b).join(order, on="file", how="left")
               .sort("_rank", *then, maintain_order=True).drop("_rank"))
