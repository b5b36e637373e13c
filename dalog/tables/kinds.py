"""The tables of ``dalog table`` over a dataset, a batch of sessions at a time.

Over a dataset (``--from DIR``) or over recordings (read first, on every core and only
the messages the table needs, into a scratch dataset in a temporary folder), each table
is computed batch by batch (:meth:`dalog.tables.dataset.Dataset.batches`,
:mod:`dalog.analysis.batches`): memory is bounded by a batch, not by the number of
sessions. Rows are sorted by participant, then file, except ``curves``: millions of rows,
written part by part in the order of the sessions (as given, or as stored), then by
block, state and action, each curve in turn order. A session of more than
:data:`CURVE_PART_TURNS` turns is computed a turn range at a time (its rows put aside on
disk by curve, then written curve by curve): the same rows in the same order, in memory
bounded by a range (peak RSS ~270 MB at 10^4, 10^5 and 10^6 turns). Likewise a session
of more than :data:`TURN_PART_TURNS` answered turns is given to utterances, tightening
and stages a turn range at a time (:func:`dalog.analysis.batches.across_ranges`).
"""

from __future__ import annotations

import tempfile
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from functools import partial
from pathlib import Path
from typing import Final

import polars as pl

from dalog import analysis as an
from dalog.analysis import batches as by
from dalog.errors import ParameterError
from dalog.tables import What
from dalog.tables import dataset as ds

#: The tables each analysis reads (the rest of a recording is not decoded).
_TURN_TABLES: Final = ("sessions", "session_start", "perception", "utterance", "correction",
                       "decision", "reward", "undo")
NEEDS: Final[dict[What, tuple[str, ...]]] = {
    What.utterances: _TURN_TABLES,
    What.outcomes: (*_TURN_TABLES, "q_snapshot", "state_split"),
    What.curves: ("sessions", "session_start", "utterance", "reward", "undo", "q_snapshot",
                  "state_split"),
    What.tightening: _TURN_TABLES,
    What.stages: _TURN_TABLES,
}
#: Sessions per batch: curves have ~5,000 rows a session, the others a few.
BATCH: Final = {What.curves: 128}
DEFAULT_BATCH: Final = 1024
#: Turns of snapshots whose curves are computed at once (~40 rows a turn: ~40,000 rows;
#: a longer session a range at a time, :func:`dalog.analysis.batches.in_order`).
CURVE_PART_TURNS: Final = 1024
#: Answered turns of a session whose utterances, tightening or stages are computed at
#: once (a longer one a range at a time, :func:`dalog.analysis.batches.across_ranges`:
#: its per-turn table, 13 columns, held a range at a time).
TURN_PART_TURNS: Final = 1 << 16
#: Recordings of at least this many bytes together are read in a worker process
#: (:func:`dalog.tables.tasks.executor_for`, ``isolate``), not only from
#: :data:`dalog.tables.tasks.ISOLATE_BYTES` on: what reading leaves here (~60 MB at 10^4 turns,
#: 4 MB) and the query would add up to 270-330 MB (the worker's start: ~0.3 s).
TABLE_ISOLATE_BYTES: Final = 1 << 20


@contextmanager
def dataset_of(what: What, files: Sequence[Path], source: Path | None, *,
               jobs: int | None = None, quiet: bool = False, isolate: bool | None = None
               ) -> Iterator[ds.Dataset]:
    """The dataset ``source``, or a scratch one of ``files`` (only the tables ``what``
    needs, read on ``jobs`` workers with a progress bar) that lives as long as the
    context. ``isolate``: read in a worker process even for one small file (default:
    from :data:`TABLE_ISOLATE_BYTES`)."""
    from dalog.run.progress import describe_files, progress
    from dalog.tables.tasks import executor_for, isolate_reading

    if source is not None:
        if files:
            raise ParameterError("give recordings or --from DATASET, not both")
        yield ds.open_dataset(source)
        return
    if not files:
        raise ParameterError("no recordings: give .mcap files or --from DATASET")
    ds.keys_of(files)  # a file given twice is refused before any work
    with tempfile.TemporaryDirectory(prefix="dalog-table-") as tmp:
        tasks = -(-len(files) // ds.CHUNK_FILES)
        if isolate is None:
            isolate = isolate_reading(files, TABLE_ISOLATE_BYTES)
        with executor_for(tasks, jobs, preload=["dalog.tables.dataset"],
                          isolate=isolate) as ex, progress(
                len(files), f"reading {describe_files(files)}", quiet=quiet) as advance:
            data = ds.read(files, Path(tmp), NEEDS[what], executor=ex, advance=advance)
        yield data


def experiment_bounds(full: an.Tables) -> dict[str, tuple[int, int]]:
    """file -> the duration bounds of its teacher's experiment, for the sessions whose
    ``teacher`` is a participant persona (or an alias of one) of the paper."""
    from dalog.teachers.persona import aliases, builtin_personas

    sessions = full.get("sessions")
    if sessions is None:
        return {}
    frame = sessions.lazy().collect() if isinstance(sessions, pl.LazyFrame) else sessions
    if "teacher" not in frame.columns:
        return {}
    personas, names = builtin_personas(), aliases()
    out = {}
    for file, teacher in frame.select("file", "teacher").iter_rows():
        p = personas.get(names.get(teacher, teacher)) if teacher else None
        if p is not None and p.experiment is not None:
            out[file] = an.EXPERIMENT_BOUNDS[p.experiment]
    return out


class Context:
    """What every batch needs of the whole dataset: its sessions and their particles."""

    def __init__(self, data: ds.Dataset, what: What) -> None:
        full = data.tables()
        self.data, self.what = data, what
        self.particles = an.particles_of(full)
        durations = an.durations(full, bounds=experiment_bounds(full))
        self.base = an.sessions(full).join(durations.select("file", "turns"), on="file",
                                           how="left")
        self.groups = durations.select("file", "group")

    def batches(self) -> Iterator[dict[str, pl.LazyFrame | pl.DataFrame]]:
        shared = pl.DataFrame({"particle": self.particles}, schema={"particle": pl.String})
        for b in self.data.batches(BATCH.get(self.what, DEFAULT_BATCH)):
            batch: dict[str, pl.LazyFrame | pl.DataFrame] = dict(b)
            batch["_particles"] = shared
            yield batch

    def outcomes(self, at_turn: int | None, learner: str | None = None,
                 by_state: bool = False) -> pl.DataFrame:
        """Table II (of one learner's sessions)."""
        batches = self.batches() if learner is None else (
            an.of_learner(b, learner) for b in self.batches())
        base = self.base if learner is None else self.base.filter(
            pl.col("learner") == learner)
        return by.outcome_table(batches, base, self.particles, at_turn=at_turn,
                                by_state=by_state)


def compute(what: What, ctx: Context, at_turn: int | None = None, *,
            max_utterances: int | None = an.MAX_STAGE_UTTERANCES
            ) -> pl.DataFrame | Iterator[pl.DataFrame]:
    """The table ``what`` (``curves``: its parts, in session order). ``max_utterances``:
    of ``stages`` (:func:`dalog.analysis.stages`)."""
    check_at_turn(what, at_turn)
    if what is What.utterances:
        counts = by.across_ranges(an.utterance_table, an.utterance_table_of_ranges,
                                  ctx.batches(), TURN_PART_TURNS)
        return counts.join(ctx.groups, on="file", how="left", maintain_order="left")
    if what is What.outcomes:
        return ctx.outcomes(at_turn)
    if what is What.curves:
        return by.in_order(an.curves, ctx.batches(), then=("block", "state", "action"),
                           part_turns=CURVE_PART_TURNS)
    if what is What.tightening:
        return by.across_ranges(an.tightening, an.tightening_of_ranges, ctx.batches(),
                                TURN_PART_TURNS)
    return by.across_ranges(partial(an.stages, max_utterances=max_utterances),
                            partial(an.stages_of_ranges, max_utterances=max_utterances),
                            ctx.batches(), TURN_PART_TURNS)


def check_at_turn(what: What, at_turn: int | None) -> None:
    if at_turn is not None and what is not What.outcomes:
        raise ParameterError(f"--at-turn applies to 'outcomes' only, not to '{what.value}'")
    if at_turn is not None and at_turn < 0:
        raise ParameterError(f"--at-turn = {at_turn} is out of range: allowed turns >= 0")


def stage_limit(what: What, max_utterances: int | None) -> int | None:
    """The limit of :func:`dalog.analysis.stages` for ``--max-utterances`` (None: the
    default; 0: none)."""
    if max_utterances is None:
        return an.MAX_STAGE_UTTERANCES
    if what is not What.stages:
        raise ParameterError(f"--max-utterances applies to 'stages' only, not to "
                             f"'{what.value}'")
    if max_utterances < 0:
        raise ParameterError(f"--max-utterances = {max_utterances} is out of range: "
                             "allowed 0 (no limit) or more")
    return max_utterances or None
