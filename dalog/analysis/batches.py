"""The per-session tables of many sessions, computed a batch of sessions at a time.

Every table of :mod:`dalog.analysis` has rows of one session each (a test holds them to
it), so the table of many sessions is the concatenation of those of its batches: memory
is bounded by a batch, not by the number of sessions (``dalog table --from``). Pure: the
batches are tables (lazy frames) like any other, from :meth:`dalog.tables.dataset.Dataset.batches`.

Give every batch the particles of all the sessions (``"_particles"``, see
:func:`~dalog.analysis.with_turns`) so that columns and state order agree across batches.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import Final

import polars as pl

from dalog.analysis._base import Tables, collect, sessions
from dalog.analysis._tables import KEY_ACTIONS, outcomes, pivot_outcomes


def across(fn: Callable[[Tables], pl.DataFrame], batches: Iterable[Tables]) -> pl.DataFrame:
    """``fn`` of every batch, concatenated, by participant then file (each session's rows
    in the order ``fn`` gave them)."""
    return _joined([fn(b) for b in batches])


def _joined(parts: Sequence[pl.DataFrame]) -> pl.DataFrame:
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


#: The tables whose rows are snapshots (restricted to a part's turns).
_SNAPSHOTS: Final = ("q_snapshot", "q_values")
#: The tables of the per-turn table (:func:`dalog.analysis.turns`) restricted to a turn
#: range: the rest (sessions, undos, ...) are given whole, of the range's session.
TURN_ROWS: Final = ("perception", "utterance", "correction", "decision", "reward")


def across_ranges(fn: Callable[[Tables], pl.DataFrame],
                  of_ranges: Callable[[Iterator[Tables]], pl.DataFrame],
                  batches: Iterable[Tables], part_turns: int) -> pl.DataFrame:
    """:func:`across` ``fn`` of the batches, a session of more than ``part_turns``
    answered turns apart, a turn range at a time: ``of_ranges`` is given its tables of
    ``part_turns`` turns after ``part_turns`` turns (:data:`TURN_ROWS` restricted to the
    range, in turn order) and gives what ``fn`` gives of the whole session (a test holds
    each to it). Memory is bounded by a range and what ``of_ranges`` carries across."""
    parts: list[pl.DataFrame] = []
    for b in batches:
        reward = b.get("reward")
        spans = (pl.DataFrame() if reward is None else
                 _spans(reward).filter(pl.col("hi") - pl.col("lo") >= part_turns))
        if spans.is_empty():
            parts.append(fn(b))
            continue
        long = set(spans["file"].to_list())
        if short := [f for f in sessions(b)["file"].to_list() if f not in long]:
            parts.append(fn(_only(b, short)))
        for file, lo, hi in spans.sort("file").select("file", "lo", "hi").iter_rows():
            parts.append(of_ranges(
                _only(b, [file], (r, min(r + part_turns, hi + 1)), TURN_ROWS)
                for r in range(lo, hi + 1, part_turns)))
    return _joined(parts)


def in_order(fn: Callable[[Tables], pl.DataFrame], batches: Iterable[Tables],
             then: Sequence[str] = (), *, part_turns: int | None = None
             ) -> Iterator[pl.DataFrame]:
    """``fn`` of each batch in turn, its sessions in the order of the batches' sessions
    table, then by ``then`` (a table too large to hold at once, e.g. curves, is written
    part by part).

    ``part_turns``: a batch whose sessions' snapshots span more turns is computed a part
    at a time (:func:`_pieces`): a few short sessions together, a long one a range of
    ``part_turns`` turns at a time (only that range's snapshots read), each range's rows
    put aside on disk by ``then`` and given back by ``then``, range after range. The rows
    and their order are those of the whole batch at once (a test holds them to it): ``fn``
    must give each of ``then``'s groups of one session in turn order, its session
    columns (:data:`SESSION_KEYS`) and ``then`` the same on every row of a group.
    """
    for b in batches:
        order = b["sessions"].lazy().select("file").with_row_index("_rank").collect()
        pieces = None if part_turns is None else _pieces(b, order, part_turns)
        if pieces is None or part_turns is None:
            yield _ordered(fn(b), order, then)
            continue
        for files, turns in pieces:
            if turns is None:
                yield _ordered(fn(_only(b, files)), order, then)
            else:
                yield from _ranges(fn, b, files[0], turns, then, part_turns)


def _ordered(df: pl.DataFrame, order: pl.DataFrame, then: Sequence[str]) -> pl.DataFrame:
    return (df.join(order, on="file", how="left")
            .sort("_rank", *then, maintain_order=True).drop("_rank"))


def _only(tables: Tables, files: Sequence[str], turns: tuple[int, int] | None = None,
          ranged: Sequence[str] = _SNAPSHOTS) -> dict[str, pl.LazyFrame | pl.DataFrame]:
    """The rows of ``tables`` of ``files`` (the tables ``ranged``: of turns
    ``lo <= turn < hi`` only), the filters on the scans' columns (pushed into them)."""
    out: dict[str, pl.LazyFrame | pl.DataFrame] = {}
    for name, t in tables.items():
        lf = t.lazy()
        if "file" not in lf.collect_schema().names():
            out[name] = t
            continue
        keep = pl.col("file").is_in(list(files))
        if turns is not None and name in ranged:
            keep &= (pl.col("turn") >= turns[0]) & (pl.col("turn") < turns[1])
        out[name] = lf.filter(keep)
    return out


def _pieces(tables: Tables, order: pl.DataFrame, part_turns: int
            ) -> list[tuple[list[str], tuple[int, int] | None]] | None:
    """The parts of a batch, in session order: (files, None) for short sessions computed
    together, ([file], (first, last + 1) turns) for a session of more than
    ``part_turns`` turns; None when the whole batch is one part."""
    snap = next((tables[n] for n in _SNAPSHOTS if n in tables), None)
    if snap is None:
        return None
    spans = _spans(snap).join(order, on="file", how="inner").sort("_rank")
    widths = [hi - lo + 1 for hi, lo in zip(spans["hi"], spans["lo"], strict=True)]
    if sum(widths) <= part_turns:
        return None
    out: list[tuple[list[str], tuple[int, int] | None]] = []
    group: list[str] = []
    size = 0
    for (file, lo, hi), width in zip(spans.select("file", "lo", "hi").iter_rows(), widths,
                                     strict=True):
        if group and (size + width > part_turns or width > part_turns):
            out.append((group, None))
            group, size = [], 0
        if width > part_turns:
            out.append(([file], (lo, hi + 1)))
        else:
            group.append(file)
            size += width
    if group:
        out.append((group, None))
    return out


def _spans(table: pl.LazyFrame | pl.DataFrame) -> pl.DataFrame:
    """(file, lo, hi): the first and last turn of each session's rows of ``table``."""
    return collect(table.lazy().group_by("file").agg(
        pl.col("turn").min().alias("lo"), pl.col("turn").max().alias("hi"))
                   .drop_nulls(["lo", "hi"]))


#: Rows of one group given back at a time (ranges put together up to this many).
_GIVE_ROWS: Final = 1 << 16


def _ranges(fn: Callable[[Tables], pl.DataFrame], tables: Tables, file: str,
            turns: tuple[int, int], then: Sequence[str], part_turns: int
            ) -> Iterator[pl.DataFrame]:
    """``fn`` of one long session a turn range at a time: each range's rows written to a
    scratch file per group of ``then`` (without the columns the same on all its rows),
    then given back by group (in ``then`` order), each group range after range."""
    import tempfile

    from dalog.analysis._base import SESSION_KEYS

    with tempfile.TemporaryDirectory(prefix="dalog-parts-") as tmp:
        spill = Path(tmp)
        keys: dict[tuple[object, ...], tuple[int, dict[str, object]]] = {}
        files: dict[int, list[Path]] = {}
        schema: pl.Schema | None = None
        fixed: list[str] = []
        for r, lo in enumerate(range(turns[0], turns[1], part_turns)):
            df = fn(_only(tables, [file], (lo, min(lo + part_turns, turns[1]))))
            if schema is None:
                schema = df.schema
                fixed = [c for c in (*SESSION_KEYS, *then) if c in df.columns]
            for key, rows in df.partition_by(list(then), as_dict=True,
                                             maintain_order=True).items():
                if key not in keys:
                    keys[key] = (len(keys), rows.row(0, named=True))
                k = keys[key][0]
                path = spill / f"{k}-{r}.arrow"
                rows.drop(fixed).write_ipc(path)
                files.setdefault(k, []).append(path)
        if schema is None or not keys:
            if schema is not None:
                yield pl.DataFrame(schema=schema)
            return
        names = pl.DataFrame([dict(zip(then, key, strict=True)) for key in keys],
                             schema={c: schema[c] for c in then}, orient="row")
        ranked = names.with_row_index("_k").sort(*then, maintain_order=True)["_k"]
        firsts = [row for _, row in keys.values()]
        for k in ranked:
            first = firsts[k]
            held: list[pl.DataFrame] = []
            size = 0
            for path in files[k]:
                part = pl.read_ipc(path)
                path.unlink()
                held.append(part)
                size += part.height
                if size >= _GIVE_ROWS or path == files[k][-1]:
                    out = pl.concat(held).with_columns(
                        [pl.lit(first[c], dtype=schema[c]).alias(c) for c in fixed])
                    yield out.select(list(schema))
                    held, size = [], 0
