"""Simulated sessions written out: recordings, or one table row per session.

* One session (no ``--runs``): ``out`` is the recording.
* ``--runs N`` into a directory: ``<persona>-<learner>-s<seed>.mcap`` for seeds
  ``seed .. seed+N-1``, each a full recording (the scalar
  :func:`dalog.replication.simulate.simulate`),
  written by ``--jobs`` worker processes.
* ``--runs N`` into a ``.parquet`` (or ``.csv``) file: the batch closed loop
  (:mod:`dalog.teachers.batch`), one row per session (:func:`session_table`): the
  parameters, the final probabilities, splits, the policy change, turns to criterion and
  tightenings. Tens of thousands of sessions per second.

Everything is validated before the first file is written (learner parameters, persona
fields, bounds on turns and runs, outputs), so bad input writes nothing. Whatever
``--jobs``, the files and the table are the same byte for byte (tasks of a fixed size,
results in task order).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any, Final

import msgspec
import numpy as np
import polars as pl

from dalog.errors import OutputExistsError, ParameterError
from dalog.events import MAX_SAFE_INT
from dalog.learners import params_from_mapping, parse_set
from dalog.replication.simulate import simulate
from dalog.run import fsio
from dalog.run.folders import output_folder
from dalog.run.parallel import make_executor
from dalog.run.progress import progress
from dalog.teachers import MAX_TURNS, Persona, load_persona
from dalog.teachers.batch import ClosedLoopResult, ParamSets, learner_of, simulate_batch

#: Bounds checked before any work: runs per call, and session-turns per call.
MAX_RUNS: Final = 10_000_000
MAX_WORK: Final = 10**10
#: Seeds per table task (fixed, so the table does not depend on --jobs).
TABLE_TASK: Final = 4096
TABLE_SUFFIXES: Final = (".parquet", ".csv")


def parse_persona_overrides(items: Sequence[str]) -> dict[str, Any]:
    """``NAME=VALUE`` items; a VALUE that is JSON (``150``, ``0.1``, ``[4, 6]``) is decoded."""
    out: dict[str, Any] = {}
    for name, raw in parse_set(items).items():
        try:
            out[name] = msgspec.json.decode(raw)
        except msgspec.DecodeError:
            out[name] = raw
    return out


def run_file_name(persona: str, learner: str, seed: int) -> str:
    return f"{Path(persona).stem}-{learner}-s{seed}.mcap"


def check_bounds(turns: int | None, seed: int, runs: int | None, persona_turns: int) -> None:
    """One-line errors for unbounded requests, before any work."""
    if turns is not None and not 1 <= turns <= MAX_TURNS:
        raise ParameterError(f"--turns must be in [1, {MAX_TURNS:,}], got {turns}")
    n = 1 if runs is None else runs
    if not 1 <= n <= MAX_RUNS:
        raise ParameterError(f"--runs must be in [1, {MAX_RUNS:,}], got {n}")
    if not seed >= 0 or seed + n - 1 > MAX_SAFE_INT:
        raise ParameterError(f"--seed {seed} with {n} runs leaves [0, 2**53)")
    work = n * (turns or persona_turns)
    if work > MAX_WORK:
        raise ParameterError(f"{n:,} runs x {turns or persona_turns:,} turns exceed the limit "
                             f"of {MAX_WORK:,} session-turns")


@dataclass(frozen=True)
class _FileTask:
    persona: Persona
    learner: str
    params: dict[str, Any]
    seed: int
    path: Path
    overwrite: bool


def _write_one(task: _FileTask) -> Path:
    from dalog.mcap import write_recording

    stream = simulate(task.persona, task.learner, params=task.params, seed=task.seed)
    write_recording(task.path, stream, mode="bulk", overwrite=task.overwrite)
    return task.path


def simulate_files(
    out: str | Path, *, persona: str, learner: str, turns: int | None, seed: int,
    runs: int | None, params: Sequence[str], persona_overrides: Sequence[str],
    overwrite: bool = False, progress_bar: bool = False, jobs: int | None = 1,
    cluster: str | None = None,
) -> list[Path]:
    """Simulate one session into ``out``, or ``runs`` sessions into the directory ``out``
    or the table ``out`` (``.parquet``/``.csv``)."""
    overrides = parse_persona_overrides(persona_overrides)
    base = load_persona(persona)
    check_bounds(turns, seed, runs, base.turns)
    if turns is not None:
        overrides["turns"] = turns
    per = load_persona(persona, overrides or None)  # validates the persona and overrides
    learner_params = params_from_mapping(learner, parse_set(params))
    out_p = Path(out)
    if runs is not None and out_p.suffix in TABLE_SUFFIXES:
        return [simulate_table(out_p, per, learner, learner_params.to_dict(), seed, runs,
                               overwrite=overwrite, quiet=not progress_bar, jobs=jobs,
                               cluster=cluster)]
    if runs is None:
        targets = [(seed, out_p)]
    else:
        if out_p.exists() and not out_p.is_dir():
            raise OutputExistsError(f"{out_p}: exists and is not a directory (--runs writes "
                                    "a directory, or a table: .parquet, .csv)")
        targets = [(s, out_p / run_file_name(persona, learner, s))
                   for s in range(seed, seed + runs)]
    if not overwrite:
        taken = next((p for _, p in targets if p.exists()), None)
        if taken is not None:
            raise OutputExistsError(f"{taken}: already exists (use --force to overwrite)")
    if runs is not None:
        output_folder(out_p)
    tasks = [_FileTask(per, learner, dict(learner_params.to_dict()), s, p, overwrite)
             for s, p in targets]
    executor = make_executor(jobs, cluster) if len(tasks) > 1 else make_executor(1)
    written: list[Path] = []
    try:
        with progress(len(tasks), "simulating", quiet=not progress_bar) as advance:
            for path in executor.map(_write_one, tasks):
                written.append(path)
                advance(1)
    finally:
        executor.close()
    return written


# --------------------------------------------------------------------------- tables


def session_table(res: ClosedLoopResult) -> pl.DataFrame:
    """One row per session of a batch result (parameter sets outer, seeds inner)."""
    p, s = len(res.params.values[next(iter(res.params.values))]), len(res.seeds)
    cols: dict[str, Any] = {"persona": [res.persona.name] * (p * s),
                            "learner": [res.learner] * (p * s),
                            "seed": np.tile(res.seeds.astype(np.int64), p),
                            "turns": np.full(p * s, res.persona.turns, dtype=np.int64)}
    for k, v in res.params.values.items():
        cols[k] = np.repeat(v, s)
    world = res.world
    blocks = ("process", "speech", "memory") if res.learner == "switching" else (
        "memory", "motion", "speech")
    for block in blocks:
        probs = res.probabilities(block).reshape(p * s, -1, len(res.actions(block)))
        for i, key in enumerate(res.rows(block)):
            for a, action in enumerate(res.actions(block)):
                cols[f"p_{block}_{key}_{action}"] = probs[:, i, a]
    if res.learner == "stepwise":
        split = res.arrays["split_turn"].reshape(p * s, 2, -1)
        for b, block in enumerate(("motion", "speech")):
            for i, particle in enumerate(world.particles):
                cols[f"split_{block}_{particle}"] = _nullable(split[:, b, i])
        cols["policy_change_turn"] = _nullable(res.arrays["policy_turn"].reshape(-1))
    crit = res.arrays["criterion"].reshape(p * s, 2, -1)
    crit_blocks = ("process", "speech") if res.learner == "switching" else ("motion", "speech")
    for b, block in enumerate(crit_blocks):
        for i, particle in enumerate(world.particles):
            cols[f"criterion_{block}_{particle}"] = _nullable(crit[:, b, i])
    cols["tightenings"] = (res.arrays["tightened"] >= 0).sum(axis=-1).reshape(-1).astype(
        np.int64)
    return pl.DataFrame(cols)


def _nullable(x: np.ndarray) -> pl.Series:
    s = pl.Series(values=x.astype(np.int64))
    return pl.select(pl.when(s >= 0).then(s)).to_series()


@dataclass(frozen=True)
class _TableTask:
    persona: Persona
    learner: str
    params: dict[str, Any]
    seeds: tuple[int, int]


def _table_part(task: _TableTask) -> pl.DataFrame:
    res = simulate_batch(task.persona, task.learner,
                         ParamSets.from_dicts(task.learner, [task.params]),
                         np.arange(*task.seeds), criteria=True)
    return session_table(res)


def simulate_table(out: Path, persona: Persona, learner: str | None, params: dict[str, Any],
                   seed: int, runs: int, *, overwrite: bool = False, quiet: bool = True,
                   jobs: int | None = 1, cluster: str | None = None) -> Path:
    """``runs`` sessions (seeds ``seed ..``) by the batch closed loop, one row each."""
    lrn = learner_of(persona, learner)
    check_target(out, overwrite)
    tasks = [_TableTask(persona, lrn, params, (lo, min(seed + runs, lo + TABLE_TASK)))
             for lo in range(seed, seed + runs, TABLE_TASK)]
    executor = make_executor(jobs, cluster) if len(tasks) > 1 else make_executor(1)
    parts = []
    try:
        with progress(len(tasks), "simulating", quiet=quiet) as advance:
            for part in executor.map(_table_part, tasks):
                parts.append(part)
                advance(1)
    finally:
        executor.close()
    write_frame(pl.concat(parts), out)
    return out


def check_target(out: Path, overwrite: bool) -> None:
    """One-line errors for an output that exists (without --force) or has no folder."""
    if out.exists() and not overwrite:
        raise OutputExistsError(f"{out}: already exists (use --force to overwrite)")
    if not out.parent.is_dir():
        raise OutputExistsError(f"{out}: its folder {out.parent} does not exist")


def _atomic(out: Path, write: Callable[[IO[bytes]], None]) -> None:
    """``write`` into an unpredictable temporary file in ``out``'s folder, renamed into
    place only when complete."""

    if not out.parent.is_dir():
        raise OutputExistsError(f"{out}: its folder {out.parent} does not exist")
    with fsio.atomic_output(out, overwrite=True) as stream:  # (refused before: check)
        write(stream)


def write_frame(df: pl.DataFrame, out: Path) -> None:
    """``df`` as Parquet (CSV for ``.csv``), written whole or not at all."""
    _atomic(out, df.write_csv if out.suffix == ".csv" else df.write_parquet)


def write_text(text: str, out: Path) -> None:
    """``text`` (UTF-8), written whole or not at all."""
    data = text.encode("utf-8")

    def write(stream: IO[bytes]) -> None:
        stream.write(data)

    _atomic(out, write)
