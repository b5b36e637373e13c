"""Parameter sweeps: every combination of a grid on every recording, one row each.

``dalog sweep FILE... --grid alpha=0.05:0.3:6 --grid tau=0.08,0.16,0.32 -o results.parquet``
re-reduces each recording teacher-forced (MODEL.md, last section) with every combination
of the grid, with the batch reducer (:mod:`dalog.learners.batch`: all combinations of a file in
one vectorized pass), and writes one row per (file, parameter set).

Grid syntax (one ``--grid`` per parameter, each parameter once):

* ``NAME=A:B:N``: ``N`` (an integer >= 1) evenly spaced numbers from ``A`` to ``B``
  inclusive (``numpy.linspace``); numeric parameters only.
* ``NAME=V1,V2,...``: a comma list (numbers, or the names of an option parameter such as
  ``split_init=copy,zero``); ``NAME=V`` is a list of one.

Parameters not in the grid keep each file's recorded values; the seed is the recording's.
Combinations are in the order of the ``--grid`` options, the last varying fastest. Each
file uses its own learner, so files of both learners mix; a grid parameter the learner of
a file lacks is an error naming the file and the parameter. Everything is validated
before any reduction: the grid's syntax, every name (an unknown one lists the valid
names) and every value (its range or options, for each learner among the files), that
every file opens with a session start, and that the output does not exist (``--force``).
Nothing is written on an error; the output appears whole (written aside, then renamed).

Columns (:func:`columns`; the order is fixed; a column another file's learner lacks is
null in this file's rows):

* ``file`` (the path as given), ``participant``, ``learner``, ``seed``, ``turns``
  (rewarded turns), ``decisions``.
* every parameter of every learner, in registry order (``alpha``, ``tau``, ``q_init``,
  ``recall_threshold``, ``memory_update``, ``split_threshold``, ``split_init``,
  ``consistency``): the value used (null where the file's learner lacks it).
* ``divergences``: decisions where the new policy's own draw would have chosen otherwise
  (``dalog.reduce.DivergenceReport.count``); ``first_divergence_turn``.
* ``policy_change_turn``: turn of the memorization policy change (stepwise; null: none).
* ``memory_right``: the fraction of the world's (object, word) pairs the final memory
  judges right: stepwise P(consistent) > 0.5, switching recall would verify
  (P(word | object) > recall_threshold), each iff the pair is true in the world.
* ``split_<block>_<particle>`` (stepwise, blocks ``motion``, ``speech``): turn of the
  split of that particle's state, null if none.
* ``criterion_<block>_<particle>`` (stepwise ``motion``/``speech``, switching
  ``process``/``speech``): turns to criterion, the first rewarded turn from which the
  particle's correct response has probability above ``--criterion`` (0.9) at every later
  rewarded turn; the correct responses are :data:`dalog.analysis.CORRECT_RESPONSES`; a
  split particle needs both of its states right; stepwise motion ``ka`` needs
  ``ka_yes`` -> nod and ``ka_no`` -> shake, so it meets the criterion only once split.
  Null if never met (see :mod:`dalog.learners.batch`).
* final probabilities, ``p_<block>_<state>_<action>``: stepwise ``p_motion_<state>_nod``,
  ``_shake``, ``_none`` and ``p_speech_<state>_nee`` for every state (``yo``,
  ``yo_yes``, ``yo_no``, ``ne``, ...), ``p_memory_<object>_<word>_consistent``;
  switching ``p_process_<particle>_recall``, ``p_speech_<particle>_nee`` and
  ``p_memory_<object>_<word>`` (P(word | object)). A state that does not exist at the end
  (an unsplit particle's ``_yes``/``_no``) is null; a split parent keeps the value it
  was frozen at, as in the learner's last QSnapshot.

The output is Parquet (``pl.read_parquet``), or CSV when its name ends in ``.csv``.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Final, Literal, get_args, get_origin

import msgspec
import numpy as np
import numpy.typing as npt
import polars as pl

from dalog.errors import OutputExistsError, ParameterError
from dalog.events import ParamValue, World
from dalog.learners import get as get_learner
from dalog.learners.batch import (
    CRITERION_BLOCKS,
    LEARNERS,
    BatchResult,
    ParamSets,
    Program,
    compile_recording,
    run,
)
from dalog.learners.params import params_of
from dalog.learners.stepwise import MOTION, pair_keys

#: Parameter sets reduced together (bounds memory: about 1 kB per set and table row).
CHUNK: Final = 16_384
DEFAULT_CRITERION: Final = 0.9

SESSION_COLUMNS: Final[dict[str, pl.DataType]] = {
    "file": pl.String(), "participant": pl.String(), "learner": pl.String(),
    "seed": pl.Int64(), "turns": pl.Int64(), "decisions": pl.Int64(),
}
COMMON_OUTCOMES: Final[dict[str, pl.DataType]] = {
    "divergences": pl.Int64(), "first_divergence_turn": pl.Int64(),
    "policy_change_turn": pl.Int64(), "memory_right": pl.Float64(),
}


# --------------------------------------------------------------------------- grid


@dataclass(frozen=True)
class GridAxis:
    """One ``--grid`` item: a name and its values as given (a range or a list)."""

    name: str
    values: tuple[ParamValue, ...]
    is_range: bool


def _grid_error(item: str, why: str) -> ParameterError:
    return ParameterError(
        f"grid {item!r} does not parse: {why}; expected NAME=A:B:N (N evenly spaced values "
        "from A to B) or NAME=V1,V2,...")


def parse_grid(items: Sequence[str]) -> list[GridAxis]:
    """The axes of ``--grid`` items (syntax only; names and values are checked later)."""
    axes: list[GridAxis] = []
    for item in items:
        name, sep, spec = item.partition("=")
        name, spec = name.strip(), spec.strip()
        if not sep or not name:
            raise _grid_error(item, "no NAME=")
        if not spec:
            raise _grid_error(item, "no values")
        if any(a.name == name for a in axes):
            raise ParameterError(f"grid parameter '{name}' is given twice")
        if ":" in spec:
            parts = [p.strip() for p in spec.split(":")]
            if len(parts) != 3:
                raise _grid_error(item, "a range has three parts A:B:N")
            try:
                a, b = float(parts[0]), float(parts[1])
            except ValueError:
                raise _grid_error(item, "A and B of a range must be numbers") from None
            try:
                n = int(parts[2])
            except ValueError:
                raise _grid_error(item, "N of a range must be an integer") from None
            if n < 1:
                raise _grid_error(item, "N of a range must be at least 1")
            if not (math.isfinite(a) and math.isfinite(b)):
                raise _grid_error(item, "A and B of a range must be finite")
            axes.append(GridAxis(name, tuple(float(x) for x in np.linspace(a, b, n)), True))
        else:
            vals = [v.strip() for v in spec.split(",")]
            if any(not v for v in vals):
                raise _grid_error(item, "an empty value in the list")
            axes.append(GridAxis(name, tuple(vals), False))
    return axes


def _param_fields(learner: str) -> dict[str, Any]:
    return {f.name: f.type for f in msgspec.structs.fields(get_learner(learner).params_type)}


def all_parameters() -> list[str]:
    """Every parameter of every learner the batch reducer knows, in registry order."""
    out: list[str] = []
    for lrn in LEARNERS:
        out += [k for k in _param_fields(lrn) if k not in out]
    return out


def check_axes(axes: Sequence[GridAxis]) -> None:
    """Names and values that no learner accepts, before any file is read: an unknown
    name (the message lists the valid ones), a value out of range or not an option."""
    known = all_parameters()
    for ax in axes:
        if ax.name not in known:
            raise ParameterError(
                f"unknown parameter '{ax.name}': valid names are {', '.join(known)}")
        first: ParameterError | None = None
        for lrn in LEARNERS:
            if ax.name not in _param_fields(lrn):
                continue
            try:
                typed_grid([ax], lrn)
                break
            except ParameterError as exc:
                first = first or exc
        else:
            assert first is not None
            raise first


def typed_grid(axes: Sequence[GridAxis], learner: str, where: str = ""
               ) -> dict[str, list[ParamValue]]:
    """The axes' values converted and validated for ``learner`` (errors name ``where``)."""
    fields = _param_fields(learner)
    ptype = get_learner(learner).params_type
    prefix = f"{where}: " if where else ""
    out: dict[str, list[ParamValue]] = {}
    for ax in axes:
        if ax.name not in fields:
            raise ParameterError(
                f"{prefix}learner '{learner}' has no parameter '{ax.name}' (its parameters: "
                f"{', '.join(fields)})")
        typ = fields[ax.name]
        if ax.is_range and get_origin(typ) is Literal:
            raise ParameterError(
                f"parameter '{ax.name}' takes names, not a range: give a comma list of "
                f"{', '.join(str(a) for a in get_args(typ))}")
        try:
            out[ax.name] = [params_of(ptype, {ax.name: v}).to_dict()[ax.name]
                            for v in ax.values]
        except ParameterError as exc:
            raise ParameterError(f"{prefix}{exc}") from None
    return out


def combinations(axes: Sequence[GridAxis]) -> int:
    """Number of parameter sets of the grid."""
    return math.prod(len(a.values) for a in axes)


# --------------------------------------------------------------------------- columns


def _stepwise_states(world: World) -> list[str]:
    out: list[str] = []
    for p in world.particles:
        out += [p, f"{p}_yes", f"{p}_no"]
    return out


def outcome_columns(learner: str, world: World) -> dict[str, pl.DataType]:
    """The learner-specific outcome columns of a file of ``learner`` in ``world``."""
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


def parameter_columns() -> dict[str, pl.DataType]:
    """Every parameter's column: Float64 for numbers, String for options."""
    out: dict[str, pl.DataType] = {}
    for lrn in LEARNERS:
        for k, typ in _param_fields(lrn).items():
            if k not in out:
                out[k] = pl.String() if get_origin(typ) is Literal else pl.Float64()
    return out


def columns(kinds: Iterable[tuple[str, World]]) -> dict[str, pl.DataType]:
    """The columns of a sweep over files of these (learner, world) kinds, in order."""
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


def _true_pairs(world: World) -> set[tuple[str, str]]:
    return {(p.object, p.word) for p in world.true_pairs}


def outcome_frame(file: str, program: Program, params: ParamSets, result: BatchResult
                  ) -> pl.DataFrame:
    """One row per parameter set of ``result`` (the columns of :func:`columns`)."""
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
    true = _true_pairs(world)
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


def _conform(df: pl.DataFrame, cols: Mapping[str, pl.DataType]) -> pl.DataFrame:
    return df.select([pl.col(c).cast(t) if c in df.columns else pl.lit(None, dtype=t).alias(c)
                      for c, t in cols.items()])


# --------------------------------------------------------------------------- running


def sweep_program(file: str, program: Program, grid: Mapping[str, Sequence[ParamValue]], *,
                  criterion: float = DEFAULT_CRITERION, chunk: int = CHUNK,
                  on_chunk: Callable[[int], None] | None = None) -> pl.DataFrame:
    """Every combination of ``grid`` on one compiled recording (pure; no I/O)."""
    params = ParamSets.from_grid(program.learner, program.params, grid)
    frames = []
    for start in range(0, params.size, chunk):
        part = params.slice(start, min(start + chunk, params.size))
        res = run(program, part, threshold=criterion)
        frames.append(outcome_frame(file, program, part, res))
        if on_chunk is not None:
            on_chunk(part.size)
    return pl.concat(frames)


@dataclass(frozen=True)
class SweepSummary:
    """What :func:`sweep_files` wrote."""

    out: str
    files: int
    combinations: int
    rows: int


def sweep_files(files: Sequence[str | Path], grid_items: Sequence[str], out: str | Path, *,
                overwrite: bool = False, criterion: float = DEFAULT_CRITERION,
                progress: bool = True) -> SweepSummary:
    """``dalog sweep``: validate everything, reduce every file with every combination,
    write the rows to ``out`` (Parquet, or CSV for ``*.csv``). Nothing is written on an
    error."""
    from dalog.mcap_io import read_events, session_start

    axes = parse_grid(grid_items)
    check_axes(axes)
    if not 0.0 < criterion < 1.0:
        raise ParameterError(f"criterion {criterion!r} is out of range: allowed (0, 1)")
    if not files:
        raise ParameterError("no recordings to sweep")
    out_p = Path(out)
    if out_p.exists() and not overwrite:
        raise OutputExistsError(f"{out}: already exists (use --force to overwrite)")
    paths = [Path(f) for f in files]
    for p in paths:
        if out_p.exists() and p.exists() and out_p.samefile(p):
            raise OutputExistsError(f"{out}: is an input recording; choose another output")
    starts = [session_start(p) for p in paths]
    grids: list[dict[str, list[ParamValue]]] = []
    for p, s in zip(paths, starts, strict=True):
        if s.learner not in LEARNERS:
            raise ParameterError(f"{p}: learner '{s.learner}' cannot be swept (known: "
                                 f"{', '.join(LEARNERS)})")
        grids.append(typed_grid(axes, s.learner, str(p)))
    combos = combinations(axes)
    cols = columns((s.learner, s.world) for s in starts)
    frames: list[pl.DataFrame] = []

    from rich.console import Console
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TextColumn,
        TimeRemainingColumn,
    )

    console = Console(stderr=True)
    with Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
                  TimeRemainingColumn(), console=console,
                  disable=not (progress and console.is_terminal)) as bar:
        task = bar.add_task("sweep", total=len(paths) * combos)
        for p, grid in zip(paths, grids, strict=True):
            bar.update(task, description=f"sweep {p.name}")
            program = compile_recording(read_events(p))
            frames.append(_conform(sweep_program(
                str(p), program, grid, criterion=criterion,
                on_chunk=lambda k: bar.advance(task, k)), cols))
    df = pl.concat(frames) if frames else pl.DataFrame(schema=cols)
    _write(df, out_p)
    return SweepSummary(out=str(out_p), files=len(paths), combinations=combos,
                        rows=df.height)


def _write(df: pl.DataFrame, out: Path) -> None:
    tmp = out.with_name(f".{out.name}.{os.getpid()}.tmp")
    try:
        if out.suffix.lower() == ".csv":
            df.write_csv(tmp)
        else:
            df.write_parquet(tmp)
        os.replace(tmp, out)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
