"""Tables of many sessions: fixed schemas, datasets, ``dalog table``, ``dalog.load``.

Holds: :mod:`.export` (every event kind as a table of one fixed, documented schema,
docs/DATA.md), :mod:`.dataset` and :mod:`.dataset_chunks` (a Parquet dataset of many
sessions, written a chunk of files at a time), :mod:`.load` (``dalog.load``: the tables of
recordings or of a dataset as polars LazyFrames), :mod:`.kinds` (the tables of
``dalog table``: utterances, outcomes, curves, tightening, stages), :mod:`.files` (writing a
table to ``-o``), :mod:`.tasks` (reading many files in worker processes).

:class:`What`, the names of ``dalog table``'s tables, is defined here and nothing heavy is
imported: the command line loads it to parse its arguments (importing :mod:`.kinds`, with
polars and pyarrow, would make every command start about 50 MB heavier).

May import: :mod:`dalog.mcap`, :mod:`dalog.reduce` (the stream check), :mod:`dalog.analysis`,
:mod:`dalog.events`, :mod:`dalog.run`.
"""

from __future__ import annotations

from enum import StrEnum


class What(StrEnum):
    utterances = "utterances"
    outcomes = "outcomes"
    curves = "curves"
    tightening = "tightening"
    stages = "stages"


__all__ = ["What"]
