"""The tables ``dalog table`` computes, by name (no heavy import: the command line loads
this to parse its arguments; :mod:`dalog.tables_of` computes them)."""

from __future__ import annotations

from enum import StrEnum


class What(StrEnum):
    utterances = "utterances"
    outcomes = "outcomes"
    curves = "curves"
    tightening = "tightening"
    stages = "stages"
