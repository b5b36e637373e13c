"""Event streams as polars tables, one per event kind (pure transforms, then writers).

Decisions (written down here, relied on by ``dalog.analysis``):

* One table per event kind (``session_start``, ``perception``, ``utterance``,
  ``decision``, ``reward``, ``q_snapshot``, ``state_split``, ``policy_change``,
  ``correction``, ``session_end``), named by the event tag.
* Nested fields are flattened to columns joined by ``.``:
  ``blocks.motion.probabilities.nod``, ``states.ka.nod.p``, ``world.objects``. Columns
  that only some rows have (a split state, another learner's block) are null elsewhere,
  so tables of many sessions concatenate (``how="diagonal"``).
* Every row carries ``file`` (the recording's file name), ``participant``, ``learner``,
  ``seq``, ``turn`` and ``log_time_ns``.
* Besides the wide ``q_snapshot`` table there is a tidy ``q_values`` table: one row per
  (snapshot, block, state, action) with ``q`` and ``p``, the form analysis wants.
* Lists (``world.objects``, ``children``) stay list columns in parquet and ndjson and are
  joined with ``|`` in csv, which has no lists.
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any, Literal

import msgspec
import polars as pl

from dalog import events as ev
from dalog import fsio
from dalog.errors import DalogError, OutputExistsError

Format = Literal["parquet", "csv", "ndjson"]
FORMATS: tuple[Format, ...] = ("parquet", "csv", "ndjson")

TABLE_NAMES: tuple[str, ...] = (*(ev.kind_of(t) for t in ev.EVENT_TYPES), "q_values")


def _flatten(prefix: str, value: Any, out: dict[str, Any]) -> None:
    if isinstance(value, dict):
        for k, v in value.items():
            _flatten(f"{prefix}.{k}" if prefix else str(k), v, out)
    else:
        out[prefix] = value


def flatten_event(event: ev.Event) -> dict[str, Any]:
    """One event as a flat row: nested maps become dotted column names."""
    row: dict[str, Any] = {}
    _flatten("", msgspec.to_builtins(event), row)
    row.pop("kind", None)
    return row


def tables(
    messages: Iterable[tuple[ev.Event, int]], *, file: str
) -> dict[str, pl.DataFrame]:
    """Tables of one recording (events with their log times), keyed by event kind.

    Kinds with no events are absent. ``participant`` and ``learner`` come from the
    session start (empty strings when the stream has none).
    """
    participant, learner = "", ""
    rows: dict[str, list[dict[str, Any]]] = defaultdict(list)
    q_rows: list[dict[str, Any]] = []
    for event, log_time_ns in messages:
        if isinstance(event, ev.SessionStart):
            participant, learner = event.participant, event.learner
        base = {"file": file, "participant": participant, "learner": learner,
                "log_time_ns": log_time_ns}
        row = base | flatten_event(event)
        rows[ev.kind_of(type(event))].append(row)
        if isinstance(event, ev.QSnapshot):
            for state, actions in event.states.items():
                for action, av in actions.items():
                    q_rows.append(base | {"seq": event.seq, "turn": event.turn,
                                          "block": event.block, "state": state,
                                          "action": action, "q": av.q, "p": av.p})
    out = {kind: pl.DataFrame(r, infer_schema_length=None) for kind, r in rows.items()}
    if q_rows:
        out["q_values"] = pl.DataFrame(q_rows)
    return out


def concat_tables(per_file: Iterable[Mapping[str, pl.DataFrame]]) -> dict[str, pl.DataFrame]:
    """Concatenate the tables of many recordings kind by kind (columns unioned)."""
    grouped: dict[str, list[pl.DataFrame]] = defaultdict(list)
    for t in per_file:
        for kind, df in t.items():
            grouped[kind].append(df)
    return {kind: pl.concat(dfs, how="diagonal_relaxed") for kind, dfs in grouped.items()}


def _for_csv(df: pl.DataFrame) -> pl.DataFrame:
    list_cols = [c for c, t in df.schema.items() if isinstance(t, pl.List)]
    if not list_cols:
        return df
    return df.with_columns(
        pl.col(c).cast(pl.List(pl.String)).list.join("|") for c in list_cols
    )


def write_tables(
    tabs: Mapping[str, pl.DataFrame], out_dir: str | Path, fmt: Format, *, overwrite: bool = False
) -> list[Path]:
    """Write each table to ``out_dir/<kind>.<fmt>``; refuses to overwrite unless asked.

    Every target is checked before anything is written, so a refusal writes nothing.
    """
    if fmt not in FORMATS:
        raise DalogError(f"unknown export format '{fmt}' (choose from {', '.join(FORMATS)})")
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise OutputExistsError(f"{out}: exists and is not a directory")
    targets = {kind: out / f"{kind}.{fmt}" for kind in tabs}
    if not overwrite:
        existing = [str(p) for p in targets.values() if p.exists()]
        if existing:
            raise OutputExistsError(
                f"{existing[0]}: already exists (use --force to overwrite)")
    out.mkdir(parents=True, exist_ok=True)
    written = []
    for kind, df in tabs.items():
        path = targets[kind]
        # each file whole or not at all (a signal, a full disk: the old one stays)
        with fsio.atomic_output(path, overwrite=overwrite) as stream:
            if fmt == "parquet":
                df.write_parquet(stream)
            elif fmt == "csv":
                _for_csv(df).write_csv(stream)
            else:
                df.write_ndjson(stream)
        written.append(path)
    return written
