"""Event streams as polars tables with one fixed schema per event kind (pure), and writers.

Decisions (written down here and in ``docs/DATA.md``, relied on by ``dalog.analysis``,
``dalog.tables.dataset`` and ``dalog.load``):

* One table per event kind (``session_start``, ``perception``, ``utterance``, ``reward``,
  ``correction``, ``undo``, ``session_end``, ``decision``, ``q_snapshot``,
  ``state_split``, ``policy_change``), named by the event tag, plus ``sessions`` (one row
  per recording: who, learner, parameters, file, hash, answered turns) and the tidy
  ``q_values`` (one row per snapshot, state and action), derived from ``q_snapshot``.
* Every table has **the same columns whatever the learner, the world or the splits**
  (:data:`SCHEMAS`): typed, never of dtype Null, so tables of any sessions concatenate
  vertically. Every event table starts with ``file`` (the recording's name: the session's
  key), ``participant``, ``learner``, ``seq``, ``turn`` and ``log_time`` (the MCAP log
  time, a UTC timestamp in ns).
* Fields with fixed names are columns (nested structs joined by ``.``: ``world.objects``);
  maps keyed by names that vary are lists of structs with the key as a field:
  ``decision.blocks`` is ``[{block, state, action, draw, probabilities: [{action, p}]}]``,
  ``q_snapshot.states`` is ``[{state, action, q, p}]`` (one element per state and
  action). The free-form ``params`` and ``metadata`` of a session start are JSON strings
  (``pl.col("params").str.json_decode()``).
* csv, which has no lists, gets lists of names joined with ``|`` and lists of structs as
  JSON; parquet and ndjson keep them as they are.
"""

from __future__ import annotations

from array import array
from collections import defaultdict
from collections.abc import Callable, Iterable, Mapping
from typing import Any, Final, NamedTuple

import msgspec
import numpy as np
import polars as pl
import pyarrow as pa

from dalog import events as ev

STR: Final = pl.String()
INT: Final = pl.Int64()
FLOAT: Final = pl.Float64()
BOOL: Final = pl.Boolean()
TIME: Final = pl.Datetime("ns", "UTC")
NAMES: Final = pl.List(pl.String())

#: The first columns of every event table.
COMMON: Final[dict[str, pl.DataType]] = {
    "file": STR, "participant": STR, "learner": STR, "seq": INT, "turn": INT, "log_time": TIME}

_PROBABILITIES: Final = pl.List(pl.Struct({"action": STR, "p": FLOAT}))
_BLOCKS: Final = pl.List(pl.Struct({"block": STR, "state": STR, "action": STR, "draw": FLOAT,
                                    "probabilities": _PROBABILITIES}))
_STATES: Final = pl.List(pl.Struct({"state": STR, "action": STR, "q": FLOAT, "p": FLOAT}))

#: The columns after :data:`COMMON` of each event kind, in the event's field order.
_EVENT_COLUMNS: Final[dict[str, dict[str, pl.DataType]]] = {
    "session_start": {
        "seed": INT, "rng": STR, "experiment": STR, "operator": STR, "lexicon": STR,
        "dalog_version": STR, "schema_version": INT, "world.name": STR, "world.objects": NAMES,
        "world.words": NAMES, "world.particles": NAMES,
        "world.true_pairs": pl.List(pl.Struct({"object": STR, "word": STR})),
        "params": STR, "metadata": STR},
    "perception": {"object": STR, "source": STR, "confidence": FLOAT},
    "utterance": {"text": STR, "word": STR, "particle": STR, "label": STR},
    "reward": {"value": INT, "judged_turn": INT, "latency_s": FLOAT},
    "correction": {"target": STR, "object": STR, "text": STR, "word": STR, "particle": STR,
                   "label": STR, "reason": STR},
    "undo": {"undone_seq": INT, "target": STR, "reason": STR},
    "session_end": {"reason": STR, "turns": INT},
    "decision": {"object": STR, "word": STR, "particle": STR, "blocks": _BLOCKS, "motion": STR,
                 "speech": STR, "belief": STR, "recall_probability": FLOAT, "verified": BOOL,
                 "attempt": INT},
    "q_snapshot": {"block": STR, "states": _STATES},
    "state_split": {"block": STR, "parent": STR, "children": NAMES, "action": STR,
                    "probability": FLOAT},
    "policy_change": {"policy": STR, "old": STR, "new": STR, "reason": STR},
}

#: One row per recording (the dataset's sessions index).
SESSIONS: Final[dict[str, pl.DataType]] = {
    "file": STR, "participant": STR, "learner": STR, "path": STR, "sha256": STR, "bytes": INT,
    "finished": BOOL, "seed": INT, "rng": STR, "experiment": STR, "operator": STR, "world": STR,
    "dalog_version": STR, "schema_version": INT, "params": STR, "simulated": BOOL, "teacher": STR,
    "start_time": TIME, "end_time": TIME, "end_reason": STR, "turns": INT, "events": INT}

#: The tidy Q table: one row per snapshot, state and action.
Q_VALUES: Final[dict[str, pl.DataType]] = {
    **COMMON, "block": STR, "state": STR, "action": STR, "q": FLOAT, "p": FLOAT}

EVENT_KINDS: Final[tuple[str, ...]] = tuple(ev.kind_of(t) for t in ev.EVENT_TYPES)

#: The fixed schema of every table: event kinds, ``sessions`` and ``q_values``.
SCHEMAS: Final[dict[str, pl.Schema]] = {
    **{k: pl.Schema({**COMMON, **_EVENT_COLUMNS[k]}) for k in EVENT_KINDS},
    "sessions": pl.Schema(SESSIONS), "q_values": pl.Schema(Q_VALUES)}

TABLE_NAMES: Final[tuple[str, ...]] = (*EVENT_KINDS, "sessions", "q_values")


class FileInfo(NamedTuple):
    """Where a recording's events came from (the sessions index columns of a file)."""

    path: str
    sha256: str
    bytes: int
    finished: bool


# --------------------------------------------------------------------------- building

_json = msgspec.json.Encoder(order="sorted")


def _start_row(e: ev.SessionStart) -> tuple[Any, ...]:
    w = e.world
    return (e.seed, e.rng, e.experiment, e.operator, e.lexicon, e.dalog_version,
            e.schema_version, w.name, list(w.objects), list(w.words), list(w.particles),
            [{"object": p.object, "word": p.word} for p in w.true_pairs],
            _json.encode(e.params).decode(), _json.encode(e.metadata).decode())


class _Lists:
    """A column of lists of structs, built flat: the fields' values and the offsets."""

    def __init__(self, *fields: str) -> None:
        self.fields = fields
        self.values: tuple[list[Any], ...] = tuple([] for _ in fields)
        self.offsets = [0]

    def close(self) -> None:
        """End the current list."""
        self.offsets.append(len(self.values[0]))

    def array(self, dtype: pl.DataType, inner: pa.Array | None = None) -> pa.Array:
        """The column as arrow (``inner``: the last field as an arrow array, nested)."""
        struct = dtype.inner  # type: ignore[attr-defined]
        arrays = [pa.array(v, type=pa.string() if dt == STR else pa.float64())
                  for v, dt in zip(self.values, (f.dtype for f in struct.fields),
                                   strict=False)]
        if inner is not None:
            arrays.append(inner)
        items = pa.StructArray.from_arrays(arrays, names=[f.name for f in struct.fields])
        return pa.ListArray.from_arrays(pa.array(self.offsets, type=pa.int32()), items)


_KIND: Final = {t: ev.kind_of(t) for t in ev.EVENT_TYPES}
#: Events held at most by a :class:`TableBuilder` with a sink before they are spilled.
SPILL_EVENTS: Final = 4096


class TableBuilder:
    """The tables of many recordings, built together: every event's fields are appended
    to plain lists (scalar fields as row tuples, the maps of decisions and snapshots flat,
    see :class:`_Lists`), and each table's columns are made once, in :meth:`frames`."""

    def __init__(self, sink: Callable[[dict[str, pl.DataFrame]], None] | None = None, *,
                 every: int = SPILL_EVENTS) -> None:
        #: ``sink``: given the event tables built so far (then forgotten) after every
        #: ``every`` events, so that one long recording is held ``every`` events at a time
        self.sink, self.every = sink, every
        self.sessions: list[dict[str, Any]] = []
        #: session starts added (they are spilled like the other rows)
        self.starts = 0
        self._reset()

    def _reset(self) -> None:
        self.rows: dict[str, list[tuple[Any, ...]]] = {k: [] for k in EVENT_KINDS}
        self.blocks = _Lists("block", "state", "action", "draw")
        self.probabilities = _Lists("action", "p")
        self.states = _Lists("state", "action", "q", "p")
        #: (file, participant, learner) of each recording, and where its rows end
        self.files: list[tuple[str, str, str]] = []
        self.ends: dict[str, list[int]] = {k: [] for k in EVENT_KINDS}

    def add(self, messages: Iterable[tuple[ev.Event, int]], *, file: str,
            source: FileInfo | None = None) -> None:
        """The events (with their log times) of one recording, keyed ``file``."""
        before = {k: len(r) for k, r in self.rows.items()}
        tally = _Tally()
        start: ev.SessionStart | None = None
        start_time: int | None = None
        rows = self.rows
        left = self.every if self.sink is not None else -1
        for e, log_time in messages:
            if left == 0:
                tally.take(rows, before)
                self._spill((file, start.participant if start else "",
                             start.learner if start else ""))
                rows, before, left = self.rows, dict.fromkeys(self.rows, 0), self.every
            left -= 1
            cls = type(e)
            head = (e.seq, e.turn, log_time)
            if cls is ev.QSnapshot:
                self._snapshot(e, head)  # type: ignore[arg-type]
            elif cls is ev.Decision:
                self._decision(e, head)  # type: ignore[arg-type]
            elif cls is ev.SessionStart:
                if start is None:
                    start, start_time = e, log_time  # type: ignore[assignment]
                self.starts += 1
                rows["session_start"].append((*head, *_start_row(e)))  # type: ignore[arg-type]
            else:
                # Scalar kinds: the struct's own fields in order (seq and turn, the last
                # two, are common columns); tuples (children) become lists.
                rows[_KIND[cls]].append(
                    (*head, *(list(v) if type(v) is tuple else v
                              for v in msgspec.structs.astuple(e)[:-2])))
        tally.take(rows, before)
        self.sessions.append(_session_row(
            file, start, start_time, tally.end, source, events=tally.events,
            turns=tally.turns()))
        self.files.append((file, start.participant if start else "",
                           start.learner if start else ""))
        for k, r in rows.items():
            self.ends[k].append(len(r))

    def _spill(self, current: tuple[str, str, str]) -> None:
        """Give the sink the event tables of the rows so far (the current recording's
        keyed ``current``) and forget them."""
        assert self.sink is not None
        self.files.append(current)
        for k, r in self.rows.items():
            self.ends[k].append(len(r))
        self.sink({k: self.frame(k) for k in EVENT_KINDS})
        self._reset()

    def _snapshot(self, e: ev.QSnapshot, head: tuple[int, int, int]) -> None:
        state, action, q, p = self.states.values
        for s, acts in e.states.items():
            for a, av in acts.items():
                state.append(s)
                action.append(a)
                q.append(av.q)
                p.append(av.p)
        self.states.close()
        self.rows["q_snapshot"].append((*head, e.block))

    def _decision(self, e: ev.Decision, head: tuple[int, int, int]) -> None:
        bl, pr = self.blocks.values, self.probabilities.values
        for b, c in e.blocks.items():
            bl[0].append(b)
            bl[1].append(c.state)
            bl[2].append(c.action)
            bl[3].append(c.draw)
            pr[0].extend(c.probabilities)
            pr[1].extend(c.probabilities.values())
            self.probabilities.close()
        self.blocks.close()
        t = msgspec.structs.astuple(e)  # blocks (4th) is nested
        self.rows["decision"].append((*head, *t[:3], *t[4:-2]))

    def frame(self, kind: str) -> pl.DataFrame:
        """One event table of every recording added, with its fixed schema."""
        rows = self.rows[kind]
        own = _EVENT_COLUMNS[kind]
        nested: dict[str, pa.Array] = {}
        if kind == "q_snapshot":
            nested["states"] = self.states.array(_STATES)
        elif kind == "decision":
            nested["blocks"] = self.blocks.array(
                _BLOCKS, self.probabilities.array(_PROBABILITIES))
        names = ["seq", "turn", "log_time", *(c for c in own if c not in nested)]
        values: list[Any] = list(zip(*rows, strict=True)) if rows else [[]] * len(names)
        cols = {c: pl.Series(c, v, dtype=own.get(c, INT)) for c, v in
                zip(names, values, strict=True)}
        cols["log_time"] = cols["log_time"].cast(TIME)
        cols |= {c: pl.Series(c, pl.from_arrow(a)).cast(own[c]) for c, a in nested.items()}
        counts = np.diff(np.asarray([0, *self.ends[kind]], dtype=np.int64)).astype(np.int64)
        which = pl.Series(np.repeat(np.arange(len(self.files)), counts), dtype=pl.UInt32)
        keys = {name: pl.Series(name, [f[i] for f in self.files], dtype=STR).gather(which)
                for i, name in enumerate(("file", "participant", "learner"))}
        return pl.DataFrame({**keys, **{c: cols[c] for c in SCHEMAS[kind] if c in cols}})

    def frames(self, names: Iterable[str] = TABLE_NAMES) -> dict[str, pl.DataFrame]:
        """The tables ``names`` of every recording added (``q_values`` derived)."""
        out = {k: self.frame(k) for k in EVENT_KINDS if k in names or
               (k == "q_snapshot" and "q_values" in names)}
        if "sessions" in names:
            out["sessions"] = _sessions_frame(self.sessions)
        if "q_values" in names:
            out["q_values"] = q_values(out["q_snapshot"].lazy()).collect()
        return {k: out[k] for k in TABLE_NAMES if k in names}


class _Tally:
    """What the sessions row of a recording needs of its rows, taken as they are spilled:
    the events, the rewarded seqs (8 bytes each, not a Python int: a million-turn
    session), the undone ones and the last session end."""

    def __init__(self) -> None:
        self.events = 0
        self.rewarded = array("q")
        self.undone: set[int] = set()
        self.end: tuple[Any, ...] | None = None

    def take(self, rows: Mapping[str, list[tuple[Any, ...]]], before: Mapping[str, int]
             ) -> None:
        self.events += sum(len(r) - before[k] for k, r in rows.items())
        self.rewarded.extend(r[0] for r in rows["reward"][before["reward"]:])
        self.undone.update(r[3] for r in rows["undo"][before["undo"]:])
        if len(rows["session_end"]) > before["session_end"]:
            self.end = rows["session_end"][-1]

    def turns(self) -> int:
        """Answered turns: rewards not undone."""
        if not self.undone:
            return len(self.rewarded)
        rewarded = np.frombuffer(self.rewarded, dtype=np.int64)
        undone = np.fromiter(self.undone, dtype=np.int64, count=len(self.undone))
        return len(rewarded) - int(np.isin(undone, rewarded).sum())


def tables(messages: Iterable[tuple[ev.Event, int]], *, file: str,
           source: FileInfo | None = None) -> dict[str, pl.DataFrame]:
    """Every table of one recording (events with their log times), keyed by name.

    All of :data:`TABLE_NAMES` are present, with their fixed schema (kinds without
    events have no rows). ``participant`` and ``learner`` come from the session start
    (empty strings when the stream has none); ``source`` fills the file columns of
    ``sessions`` (null without it).
    """
    build = TableBuilder()
    build.add(messages, file=file, source=source)
    return build.frames()


def _session_row(file: str, start: ev.SessionStart | None, start_time: int | None,
                 end: tuple[Any, ...] | None, source: FileInfo | None, *,
                 turns: int, events: int) -> dict[str, Any]:
    """The sessions index row of one recording (``end``: its SessionEnd's row)."""
    meta = start.metadata if start else {}
    row: dict[str, Any] = dict.fromkeys(SESSIONS)
    row |= {
        "file": file, "participant": start.participant if start else "",
        "learner": start.learner if start else "", "turns": turns, "events": events,
        "start_time": start_time, "end_time": end[2] if end else None,
        "end_reason": end[3] if end else None,
        "simulated": bool(meta.get("simulated", False)),
        "teacher": str(meta["teacher"]) if "teacher" in meta else None}
    if start is not None:
        row |= {"seed": start.seed, "rng": start.rng, "experiment": start.experiment,
                "operator": start.operator, "world": start.world.name,
                "dalog_version": start.dalog_version, "schema_version": start.schema_version,
                "params": _json.encode(start.params).decode()}
    if source is not None:
        row |= source._asdict()
    return row


def _sessions_frame(rows: list[dict[str, Any]]) -> pl.DataFrame:
    schema = {**SESSIONS, "start_time": INT, "end_time": INT}
    cols = {c: pl.Series(c, [r[c] for r in rows], dtype=dt) for c, dt in schema.items()}
    for c in ("start_time", "end_time"):
        cols[c] = cols[c].cast(TIME)
    return pl.DataFrame(cols)


def q_values(q_snapshot: pl.LazyFrame) -> pl.LazyFrame:
    """The tidy Q table of ``q_snapshot`` rows: one per snapshot, state and action."""
    return (q_snapshot.select(*COMMON, "block", "states").explode("states")
            .drop_nulls("states").unnest("states"))


def concat_tables(per_file: Iterable[Mapping[str, pl.DataFrame]]) -> dict[str, pl.DataFrame]:
    """Concatenate the tables of many recordings name by name (same schemas)."""
    grouped: dict[str, list[pl.DataFrame]] = defaultdict(list)
    for t in per_file:
        for kind, df in t.items():
            grouped[kind].append(df)
    return {kind: pl.concat(dfs, how="vertical") for kind, dfs in grouped.items()}


# --------------------------------------------------------------------------- docs


def dtype_name(dt: Any) -> str:
    """A short name of a dtype for the docs: ``str``, ``i64``, ``list[struct{...}]``."""
    if isinstance(dt, pl.List):
        return f"list[{dtype_name(dt.inner)}]"
    if isinstance(dt, pl.Struct):
        return "struct{" + ", ".join(f"{f.name}: {dtype_name(f.dtype)}"
                                     for f in dt.fields) + "}"
    if isinstance(dt, pl.Datetime):
        return f"timestamp[{dt.time_unit}, {dt.time_zone}]"
    names: dict[Any, str] = {pl.String: "str", pl.Int64: "i64", pl.Float64: "f64",
                             pl.Boolean: "bool"}
    return names[type(dt)]


def schema_markdown() -> str:
    """The fixed schema of every table as markdown (the reference part of docs/DATA.md)."""
    lines = ["Every event table starts with "
             + ", ".join(f"`{c}` ({dtype_name(t)})" for c, t in COMMON.items()) + "."]
    for name in TABLE_NAMES:
        own = [(c, t) for c, t in SCHEMAS[name].items()
               if name == "sessions" or c not in COMMON]
        lines += ["", f"`{name}`:", "", "| column | type |", "|---|---|"]
        lines += [f"| `{c}` | {dtype_name(t)} |" for c, t in own]
    return "\n".join(lines) + "\n"
