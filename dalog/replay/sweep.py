"""Parameter sweeps: every combination of a grid on every recording.

``dalog sweep FILE... --grid alpha=0.05:0.3:6 --grid tau=0.08,0.16,0.32 -o results.parquet``
re-reduces each recording teacher-forced (docs/MODEL.md, "Re-reduction") with every combination
of the grid, with the batch reducer (:mod:`dalog.learners.batch`: a block of parameter
sets of a file in one compiled pass), and writes the rows as they are made.

Grid syntax (one ``--grid`` per parameter, each parameter once):

* ``NAME=A:B:N``: ``N`` (an integer >= 1) evenly spaced numbers from ``A`` to ``B``
  inclusive (``numpy.linspace``); numeric parameters only.
* ``NAME=V1,V2,...``: a comma list (numbers, or the names of an option parameter such as
  ``split_init=copy,zero``); ``NAME=V`` is a list of one.
* At most :data:`MAX_SETS` combinations (10,000,000) per file, checked before any work.

Parameters not in the grid keep each file's recorded values; the seed is the recording's.
Combinations are in the order of the ``--grid`` options, the last varying fastest; ``set``
numbers them from 0. Each file uses its own learner, so files of both learners mix; a
grid parameter the learner of a file lacks is an error naming the file and the
parameter. Everything is validated before any reduction: the grid's syntax and size,
every name (an unknown one lists the valid names) and every value (its range or options,
for each learner among the files), that every file opens with a session start, and that
the output does not exist (``--force``) and is none of the inputs (same file, also
through a link: refused even with ``--force``).

Work and memory. The work is split into tasks of one file and one block of at most
:func:`task_block` parameter sets (at most :data:`TASK_ROWS` rows, the memory budget
of a task); ``--jobs N`` runs them on N processes
(default: the available cores), ``--cluster ADDRESS`` on a Dask cluster
(:func:`dalog.run.parallel.make_executor`). Results come back in task order and each task's
rows are one row group of the output, so the file is the same byte for byte whatever
the executor. Memory is bounded by the tasks in flight (a block's tables and rows), not
by the number of parameter sets or the length of the sessions (the kernel keeps no
per-turn or per-decision arrays). The output is written into a temporary file in its
folder (unpredictable name, never through a symlink) and renamed into place when
complete; on an error nothing is written.

Layout ``tidy`` (the default): one row per (file, parameter set, block, state, action),
the same typed columns whatever the learner (:func:`dalog.replay._sweep_output.tidy_columns`):

* ``file`` (the path as given), ``participant``, ``learner``, ``seed``, ``turns``
  (rewarded turns), ``decisions``, ``set`` (the combination's number);
* every parameter of every learner, in registry order (``alpha``, ``tau``, ``q_init``,
  ``recall_threshold``, ``memory_update``, ``split_threshold``, ``split_init``,
  ``consistency``): the value used (null where the file's learner lacks it);
* the parameter set's outcomes: ``divergences`` (decisions where the set's own draw would
  have chosen otherwise, ``dalog.reduce.fold.DivergenceReport.count``),
  ``first_divergence_turn``, ``policy_change_turn`` (stepwise memorization policy; null:
  none), ``memory_right`` (the fraction of the world's (object, word) pairs the final
  memory judges right: stepwise P(consistent) > 0.5, switching recall would verify, each
  iff the pair is true in the world);
* the row's ``block``, ``state``, ``action`` (stepwise blocks memory, motion, speech;
  switching process, speech, memory with the objects as states and the words as
  actions); ``q`` and ``p``: the final Q value and probability (null for a state that
  does not exist at the end, an unsplit particle's ``_yes``/``_no``; a split parent keeps
  the value it was frozen at, as in the learner's last QSnapshot); ``split_turn``: the
  turn the state split (stepwise motion/speech particle states; else null);
  ``criterion_turn`` (on the particle states of stepwise motion/speech and switching
  process/speech): turns to criterion, the first rewarded turn from which the particle's
  correct response has probability above ``--criterion`` (0.9) at every later rewarded
  turn (the correct responses are :data:`dalog.analysis.CORRECT_RESPONSES`; a split
  particle needs both of its states right; stepwise motion ``ka`` needs ``ka_yes`` ->
  nod and ``ka_no`` -> shake, so it meets the criterion only once split), null if never.

Layout ``wide`` (``--wide``): one row per (file, parameter set), the columns of
:func:`dalog.replay._sweep_output.columns` (the order is fixed; a column another file's learner
lacks is null): the session and parameter columns and outcomes above, then
``split_<block>_<particle>``, ``criterion_<block>_<particle>`` and the final
probabilities ``p_<block>_<state>_<action>`` (stepwise motion every action, speech
``nee``, memory ``consistent``; switching process ``recall``, speech ``nee``, memory
P(word | object)).

The output is Parquet (``pl.read_parquet``), or CSV when its name ends in ``.csv``.
"""

from __future__ import annotations

import functools
import gc
import math
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Final, Literal, get_args, get_origin

import msgspec
import numpy as np
import numpy.typing as npt
import pyarrow as pa

from dalog.errors import OutputExistsError, ParameterError
from dalog.events import ParamValue, World
from dalog.learners import get as get_learner
from dalog.learners.batch import BLOCK, LEARNERS, ParamSets, Program, blocks, compile_recording, run
from dalog.learners.batch.lanes import LANES
from dalog.learners.params import params_of
from dalog.replay._sweep_output import (
    Layout,
    RowWriter,
    arrow_schema,
    columns,
    conform,
    tidy_columns,
    tidy_frame,
    wide_frame,
)

#: Most parameter sets of one file's grid (a larger grid is refused before any work).
MAX_SETS: Final = 10_000_000
#: Most rows of one task's table (the memory budget of a task): a task's rows are made
#: and handed over as one table, whose making takes about 1.5 kB a tidy row at its peak,
#: so a task stays near 100 MB whatever the number of parameter sets; the block of sets
#: of a file is sized from it (:func:`task_block`).
TASK_ROWS: Final = 65_536
DEFAULT_CRITERION: Final = 0.9


# --------------------------------------------------------------------------- grid


@dataclass(frozen=True)
class GridAxis:
    """One ``--grid`` item: a name and its values as given, a list, or a range ``A:B:N``
    (``range``; its values are made only for a block of combinations at a time)."""

    name: str
    values: tuple[ParamValue, ...]
    is_range: bool
    range: tuple[float, float, int] | None = None

    @property
    def size(self) -> int:
        """The number of values."""
        return self.range[2] if self.range is not None else len(self.values)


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
            if n > MAX_SETS:
                raise ParameterError(f"grid {item!r}: {n:,} values; at most {MAX_SETS:,} "
                                     "combinations per file")
            # the values are made per block; these are the ones shown and checked here
            shown = tuple(float(x) for x in np.linspace(a, b, n)) if n <= 1000 else (a, b)
            axes.append(GridAxis(name, shown, True, (a, b, n)))
        else:
            vals = [v.strip() for v in spec.split(",")]
            if any(not v for v in vals):
                raise _grid_error(item, "an empty value in the list")
            axes.append(GridAxis(name, tuple(vals), False))
    return axes


@functools.cache
def _param_fields(learner: str) -> dict[str, Any]:
    """The parameters of ``learner`` and their types (cached: msgspec resolves the
    annotations on every call, some 25 ms a task)."""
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
    return math.prod(a.size for a in axes)


# --------------------------------------------------------------------------- blocks


def grid_block(learner: str, base: Mapping[str, object], grid: Mapping[str, Sequence[ParamValue]],
               ranges: Mapping[str, tuple[float, float, int]], start: int, stop: int
               ) -> ParamSets:
    """Combinations ``start`` to ``stop`` of ``grid`` (the last name fastest) on ``base``,
    without materialising the others: ``ranges`` gives the ``A:B:N`` axes, whose values
    are computed as ``numpy.linspace`` does."""
    ptype = get_learner(learner).params_type
    names = list(grid)
    sizes = [ranges[k][2] if k in ranges else len(grid[k]) for k in names]
    idx = np.arange(start, stop, dtype=np.int64)
    digits: dict[str, npt.NDArray[np.int64]] = {}
    for name, size in zip(reversed(names), reversed(sizes), strict=True):
        digits[name] = idx % size
        idx = idx // size
    b = params_of(ptype, {k: v for k, v in base.items() if k not in grid}).to_dict()
    values: dict[str, npt.NDArray[Any]] = {}
    count = stop - start
    for name in _param_fields(learner):
        if name in ranges:
            a, z, n = ranges[name]
            values[name] = _linspace_at(a, z, n, digits[name])
        elif name in grid:
            values[name] = np.array(grid[name])[digits[name]]
        else:
            values[name] = np.array([b[name]] * count)
    return ParamSets.trusted(learner, values)


def _linspace_at(a: float, b: float, n: int, k: npt.NDArray[np.int64]) -> npt.NDArray[np.float64]:
    """``numpy.linspace(a, b, n)[k]`` without the other values."""
    if n == 1:
        return np.full(k.shape, a, dtype=np.float64)
    step = (b - a) / (n - 1)
    out = k.astype(np.float64) * step + a if step != 0 else (k / (n - 1)) * (b - a) + a
    out[k == n - 1] = b
    return np.asarray(out, dtype=np.float64)


# --------------------------------------------------------------------------- tasks


def rows_per_set(learner: str, world: World, layout: Layout) -> int:
    """Rows one parameter set of a file of ``learner`` in ``world`` writes: wide 1; tidy
    one per (block, state, action) of the batch result (stepwise: memory (object, word)
    x 2, motion 3 states a particle x 3, speech 3 x 2; switching: process and speech a
    particle x 2, memory object x word)."""
    if layout == "wide":
        return 1
    o, w, n = len(world.objects), len(world.words), len(world.particles)
    if learner == "stepwise":
        return 2 * o * w + 3 * n * 3 + 3 * n * 2
    return 2 * n + 2 * n + o * w


def task_block(learner: str, world: World, layout: Layout, block: int = BLOCK) -> int:
    """Parameter sets of one task of such a file: at most ``block``, and at most
    :data:`TASK_ROWS` rows (but at least a lane of sets, :data:`~.lanes.LANES`)."""
    return max(1, min(block, max(LANES, TASK_ROWS // rows_per_set(learner, world, layout))))


@dataclass(frozen=True)
class SweepTask:
    """One file and one block of its grid's combinations (picklable)."""

    path: str
    label: str
    grid: Mapping[str, Sequence[ParamValue]]
    ranges: Mapping[str, tuple[float, float, int]]
    start: int
    stop: int
    criterion: float
    layout: Layout
    columns: Mapping[str, Any]


_PROGRAMS: dict[tuple[str, int, int], Program] = {}


def _program(path: str) -> Program:
    """The file's compiled program (the last one is kept: a file's blocks follow each other)."""
    from dalog.mcap import read_events

    st = Path(path).stat()
    key = (path, st.st_mtime_ns, st.st_size)
    got = _PROGRAMS.get(key)
    if got is None:
        enabled = gc.isenabled()
        gc.disable()  # the events stream through; nothing built here forms cycles
        try:
            got = compile_recording(read_events(path))
        finally:
            if enabled:
                gc.enable()
        _PROGRAMS.clear()
        _PROGRAMS[key] = got
    return got


def run_task(task: SweepTask) -> pa.Table:
    """The rows of one task (pure but for reading the file)."""
    program = _program(task.path)
    params = grid_block(program.learner, program.params, task.grid, task.ranges, task.start,
                        task.stop)
    res = run(program, params, threshold=task.criterion, decisions=False)
    if task.layout == "tidy":
        df = tidy_frame(task.label, program, params, res, first_set=task.start)
    else:
        df = wide_frame(task.label, program, params, res)
    return conform(df, task.columns).to_arrow()


@dataclass(frozen=True)
class SweepSummary:
    """What :func:`sweep_files` wrote."""

    out: str
    files: int
    combinations: int
    rows: int


def sweep_files(files: Sequence[str | Path], grid_items: Sequence[str], out: str | Path, *,
                overwrite: bool = False, criterion: float = DEFAULT_CRITERION,
                progress: bool = True, layout: Layout = "tidy", jobs: int | None = 1,
                cluster: str | None = None, block: int = BLOCK) -> SweepSummary:
    """``dalog sweep``: validate everything, reduce every file with every combination,
    stream the rows into ``out`` (Parquet, or CSV for ``*.csv``). Nothing is written on
    an error."""
    from dalog.mcap import session_start
    from dalog.run.parallel import make_executor
    from dalog.run.progress import progress as bar

    axes = parse_grid(grid_items)
    check_axes(axes)
    combos = combinations(axes)
    if combos > MAX_SETS:
        raise ParameterError(f"the grid has {combos:,} combinations; at most {MAX_SETS:,} "
                             "per file")
    if not 0.0 < criterion < 1.0:
        raise ParameterError(f"criterion {criterion!r} is out of range: allowed (0, 1)")
    if not files:
        raise ParameterError("no recordings to sweep")
    out_p = Path(out)
    paths = [Path(f) for f in files]
    if out_p.exists():
        for p in paths:
            if p.exists() and out_p.samefile(p):
                raise OutputExistsError(f"{out}: is an input recording; choose another output")
        if not overwrite:
            raise OutputExistsError(f"{out}: already exists (use --force to overwrite)")
    if not out_p.parent.is_dir():
        raise OutputExistsError(f"{out}: the folder {out_p.parent} does not exist")
    starts = [session_start(p) for p in paths]
    grids: list[dict[str, list[ParamValue]]] = []
    for p, s in zip(paths, starts, strict=True):
        if s.learner not in LEARNERS:
            raise ParameterError(f"{p}: learner '{s.learner}' cannot be swept (known: "
                                 f"{', '.join(LEARNERS)})")
        grids.append(typed_grid(axes, s.learner, str(p)))
    cols = (tidy_columns() if layout == "tidy"
            else columns((s.learner, s.world) for s in starts))
    ranges = {a.name: a.range for a in axes if a.range is not None}

    def tasks() -> Iterator[SweepTask]:
        for p, s, grid in zip(paths, starts, grids, strict=True):
            size = task_block(s.learner, s.world, layout, block)
            for start, stop in blocks(combos, size):
                yield SweepTask(str(p), str(p), grid, ranges, start, stop, criterion, layout,
                                cols)

    executor = make_executor(jobs, cluster)
    try:
        with RowWriter(out_p, arrow_schema(cols)) as writer, \
                bar(len(paths) * combos, "sweep", quiet=not progress) as advance:
            for task, table in zip(tasks(), executor.map(run_task, tasks()), strict=True):
                writer.write(table)
                advance(task.stop - task.start)
            writer.commit()
    finally:
        executor.close()
    return SweepSummary(out=str(out_p), files=len(paths), combinations=combos,
                        rows=writer.rows)
