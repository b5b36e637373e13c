"""The rows of ``dalog sweep``: tidy (one row per file, parameter set, block, state and
action; the default) or wide (one row per file and parameter set, ``--wide``), and the
writer that streams them into a temporary file renamed into place when complete.

See :mod:`dalog.replay.sweep` for the columns. Pure functions of the batch results, except
:class:`RowWriter`.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterable, Mapping
from pathlib import Path
from types import TracebackType
from typing import Any, Final, Literal, get_origin

import msgspec
import numpy as np
import numpy.typing as npt
import polars as pl
import pyarrow as pa

from dalog.events import World
from dalog.learners import get as get_learner
from dalog.learners.batch import CRITERION_BLOCKS, LEARNERS, BatchResult, ParamSets, Program
from dalog.learners.stepwise import MOTION, pair_keys
from dalog.run import fsio
from dalog.run.signals import deferred

Layout = Literal["tidy", "wide"]

SESSION_COLUMNS: Final[dict[str, pl.DataType]] = {
    "file": pl.String(), "participant": pl.String(), "learner": pl.String(),
    "seed": pl.Int64(), "turns": pl.Int64(), "decisions": pl.Int64(),
}
COMMON_OUTCOMES: Final[dict[str, pl.DataType]] = {
    "divergences": pl.Int64(), "first_divergence_turn": pl.Int64(),
    "policy_change_turn": pl.Int64(), "memory_right": pl.Float64(),
}
#: The per-(block, state, action) columns of the tidy layout.
TIDY_ROW_COLUMNS: Final[dict[str, pl.DataType]] = {
    "block": pl.String(), "state": pl.String(), "action": pl.String(), "q": pl.Float64(),
    "p": pl.Float64(), "split_turn": pl.Int64(), "criterion_turn": pl.Int64(),
}


def _param_fields(learner: str) -> dict[str, Any]:
    return {f.name: f.type for f in msgspec.structs.fields(get_learner(learner).params_type)}


def parameter_columns() -> dict[str, pl.DataType]:
    """Every parameter's column: Float64 for numbers, String for options."""
    out: dict[str, pl.DataType] = {}
    for lrn in LEARNERS:
        for k, typ in _param_fields(lrn).items():
            if k not in out:
                out[k] = pl.String() if get_origin(typ) is Literal else pl.Float64()
    return out


def tidy_columns() -> dict[str, pl.DataType]:
    """The tidy layout's columns, the same whatever the files' learners."""
    return {**SESSION_COLUMNS, "set": pl.Int64(), **parameter_columns(), **COMMON_OUTCOMES,
            **TIDY_ROW_COLUMNS}


# --------------------------------------------------------------------------- wide


def _stepwise_states(world: World) -> list[str]:
    out: list[str] = []
    for p in world.particles:
        out += [p, f"{p}_yes", f"{p}_no"]
    return out


def outcome_columns(learner: str, world: World) -> dict[str, pl.DataType]:
    """The learner-specific outcome columns of a file of ``learner`` in ``world`` (wide)."""
    f, i = pl.Float64(), pl.Int64()
    cols: dict[str, pl.DataType] = {}
    particles = world.particles
    if learner == "stepwise":
        for block in ("motion", "speech"):
            cols |= {f"split_{block}_{p}": i for p in particles}
    for block in CRITERION_BLOCKS[learner]:
        cols |= {f"criterion_{block}_{p}": i for p in particles}
    if learner == "stepwise":
        states = _stepwise_states(world)
        cols |= {f"p_motion_{s}_{a}": f for s in states for a in MOTION}
        cols |= {f"p_speech_{s}_nee": f for s in states}
        cols |= {f"p_memory_{k}_consistent": f for k in pair_keys(world)}
    else:
        cols |= {f"p_process_{p}_recall": f for p in particles}
        cols |= {f"p_speech_{p}_nee": f for p in particles}
        cols |= {f"p_memory_{o}_{w}": f for o in world.objects for w in world.words}
    return cols


def columns(kinds: Iterable[tuple[str, World]]) -> dict[str, pl.DataType]:
    """The wide columns of a sweep over files of these (learner, world) kinds, in order."""
    cols = {**SESSION_COLUMNS, **parameter_columns(), **COMMON_OUTCOMES}
    kinds = list(kinds)
    for lrn in LEARNERS:  # learner-specific groups in registry order
        for learner, world in kinds:
            if learner == lrn:
                cols |= {k: v for k, v in outcome_columns(learner, world).items()
                         if k not in cols}
    return cols


def _int_or_null(x: npt.NDArray[np.int64]) -> pl.Series:
    return pl.Series(values=x, dtype=pl.Int64()).set(pl.Series(x < 0), None)


def _float(x: npt.NDArray[Any]) -> pl.Series:
    return pl.Series(values=np.asarray(x, dtype=np.float64), dtype=pl.Float64(),
                     nan_to_null=True)


def _set_columns(file: str, program: Program, params: ParamSets, result: BatchResult
                 ) -> dict[str, pl.Series]:
    """What every row of a parameter set shares: the file, the parameters, the outcomes."""
    size = result.size
    world = program.world
    data: dict[str, pl.Series] = {
        "file": pl.Series(values=[file] * size, dtype=pl.String()),
        "participant": pl.Series(values=[program.participant] * size, dtype=pl.String()),
        "learner": pl.Series(values=[program.learner] * size, dtype=pl.String()),
        "seed": pl.Series(values=[program.seed] * size, dtype=pl.Int64()),
        "turns": pl.Series(values=[program.rewards] * size, dtype=pl.Int64()),
        "decisions": pl.Series(values=[program.decisions] * size, dtype=pl.Int64()),
    }
    for k, v in params.values.items():
        data[k] = (pl.Series(values=v.tolist(), dtype=pl.String()) if v.dtype.kind == "U"
                   else _float(v))
    data["divergences"] = pl.Series(values=result.divergence_count(), dtype=pl.Int64())
    data["first_divergence_turn"] = _int_or_null(result.first_divergence_turn())
    data["policy_change_turn"] = _int_or_null(result.policy_turn)
    true = {(p.object, p.word) for p in world.true_pairs}
    mem_p = result.p["memory"]
    right = np.zeros(size)
    pairs = [(o, w) for o in world.objects for w in world.words]
    if program.learner == "stepwise":
        for r, pair in enumerate(pairs):
            right += (mem_p[:, r, 0] > 0.5) == (pair in true)
    else:
        thr = params.floats("recall_threshold")
        for o, w in pairs:
            judged = mem_p[:, world.objects.index(o), world.words.index(w)] > thr
            right += judged == ((o, w) in true)
    data["memory_right"] = _float(right / max(len(pairs), 1))
    return data


def wide_frame(file: str, program: Program, params: ParamSets, result: BatchResult
               ) -> pl.DataFrame:
    """One row per parameter set of ``result`` (the columns of :func:`columns`)."""
    world = program.world
    data = _set_columns(file, program, params, result)
    particles = world.particles
    for b, block in enumerate(result.split_blocks):
        for i, p in enumerate(particles):
            data[f"split_{block}_{p}"] = _int_or_null(result.split_turn[:, b, i])
    for b, block in enumerate(result.criterion_blocks):
        for i, p in enumerate(particles):
            if result.criterion_defined[b, i]:
                data[f"criterion_{block}_{p}"] = _int_or_null(result.criterion_turn[:, b, i])

    def prob(block: str, state: str, action: str) -> pl.Series:
        keys, acts = result.states[block], result.actions[block]
        r, a = keys.index(state), acts.index(action)
        vals = np.where(result.visible[block][:, r], result.p[block][:, r, a], np.nan)
        return _float(vals)

    if program.learner == "stepwise":
        for s in _stepwise_states(world):
            for a in MOTION:
                data[f"p_motion_{s}_{a}"] = prob("motion", s, a)
            data[f"p_speech_{s}_nee"] = prob("speech", s, "nee")
        for k in pair_keys(world):
            data[f"p_memory_{k}_consistent"] = prob("memory", k, "consistent")
    else:
        for p in particles:
            data[f"p_process_{p}_recall"] = prob("process", p, "recall")
            data[f"p_speech_{p}_nee"] = prob("speech", p, "nee")
        for o in world.objects:
            for w in world.words:
                data[f"p_memory_{o}_{w}"] = prob("memory", o, w)
    return pl.DataFrame(data)


# --------------------------------------------------------------------------- tidy


def tidy_frame(file: str, program: Program, params: ParamSets, result: BatchResult,
               first_set: int = 0) -> pl.DataFrame:
    """One row per (parameter set, block, state, action) of ``result``, sets numbered
    from ``first_set`` (the columns of :func:`tidy_columns`, in the learner's block order,
    states and actions in the learner's orders)."""
    size = result.size
    sets = pl.DataFrame(_set_columns(file, program, params, result)).with_columns(
        pl.Series("set", np.arange(first_set, first_set + size), dtype=pl.Int64()))
    blocks, states, actions, qs, ps, splits, crits = [], [], [], [], [], [], []
    for block in result.q:
        keys, acts = result.states[block], result.actions[block]
        vis = result.visible[block][:, :, None]
        shape = (size, len(keys) * len(acts))
        qs.append(np.where(vis, result.q[block], np.nan).reshape(shape))
        ps.append(np.where(vis, result.p[block], np.nan).reshape(shape))
        split = np.full((size, len(keys)), -1, dtype=np.int64)
        crit = np.full((size, len(keys)), -1, dtype=np.int64)
        for i, particle in enumerate(result.particles):
            if particle not in keys:
                continue
            r = keys.index(particle)
            if block in result.split_blocks:
                split[:, r] = result.split_turn[:, result.split_blocks.index(block), i]
            if block in result.criterion_blocks:
                b = result.criterion_blocks.index(block)
                if result.criterion_defined[b, i]:
                    crit[:, r] = result.criterion_turn[:, b, i]
        splits.append(np.repeat(split, len(acts), axis=1))
        crits.append(np.repeat(crit, len(acts), axis=1))
        blocks += [block] * shape[1]
        states += [k for k in keys for _ in acts]
        actions += list(acts) * len(keys)
    pattern = pl.DataFrame({"block": blocks, "state": states, "action": actions},
                           schema={"block": pl.String(), "state": pl.String(),
                                   "action": pl.String()})
    split_all = np.concatenate(splits, axis=1).ravel()
    crit_all = np.concatenate(crits, axis=1).ravel()
    return sets.join(pattern, how="cross").with_columns(
        _float(np.concatenate(qs, axis=1).ravel()).alias("q"),
        _float(np.concatenate(ps, axis=1).ravel()).alias("p"),
        _int_or_null(split_all).alias("split_turn"),
        _int_or_null(crit_all).alias("criterion_turn"))


def conform(df: pl.DataFrame, cols: Mapping[str, pl.DataType]) -> pl.DataFrame:
    """``df`` with exactly ``cols`` in order (absent ones null of their type)."""
    return df.select([pl.col(c).cast(t) if c in df.columns else pl.lit(None, dtype=t).alias(c)
                      for c, t in cols.items()])


# --------------------------------------------------------------------------- writing


def arrow_schema(cols: Mapping[str, pl.DataType]) -> pa.Schema:
    """The Arrow schema of ``cols`` (as polars converts them)."""
    return pl.DataFrame(schema=dict(cols)).to_arrow().schema


class RowWriter:
    """Streams tables of one schema into ``out`` (Parquet, or CSV for ``*.csv``): written
    into a temporary file in the output's folder (:class:`dalog.run.fsio.AtomicFile`: a
    name nobody can predict, created exclusively, so never through a symlink), renamed
    over ``out`` by :meth:`commit`; on an error (or without a commit) the temporary file is
    removed and ``out`` is untouched."""

    def __init__(self, out: Path, schema: pa.Schema) -> None:
        self.out = out
        self.schema = schema
        # The temporary file and what removes it come into being in one critical section:
        # a signal that landed between the two (a SIGTERM sent as the file appeared) left
        # the file behind; held, it lands below, where the file is removed.
        try:
            with deferred():
                self._atomic = fsio.AtomicFile(out, overwrite=True)  # (--force checked)
                self._file = self._atomic.stream
        except BaseException:
            if hasattr(self, "_atomic"):
                self._atomic.abort()
            raise
        self.rows = 0
        self._writer: Any = None
        try:
            if out.suffix.lower() == ".csv":
                import pyarrow.csv as pacsv

                self._writer = pacsv.CSVWriter(self._file, schema)
            else:
                import pyarrow.parquet as pq

                self._writer = pq.ParquetWriter(self._file, schema)
        except BaseException:
            self._abort()
            raise

    def write(self, table: pa.Table) -> None:
        """Append ``table`` (one row group); a failed write is one line (OutputError)."""
        try:
            self._writer.write_table(table.cast(self.schema))
        except OSError as exc:
            raise fsio.output_error(self.out, exc) from None
        self.rows += table.num_rows

    def commit(self) -> None:
        """Finish the file and rename it into place."""
        try:
            self._writer.close()
        except OSError as exc:
            raise fsio.output_error(self.out, exc) from None
        self._atomic.commit()

    def _abort(self) -> None:
        try:
            # the format writer first (its footer may fail: the file is discarded anyway),
            # so that it has nothing left to write when it is collected
            with contextlib.suppress(Exception):
                self._writer.close()
        finally:
            self._atomic.abort()

    def __enter__(self) -> RowWriter:
        return self

    def __exit__(self, kind: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        if kind is not None or not self._file.closed:
            self._abort()
