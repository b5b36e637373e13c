"""How close the model comes to the paper: every participant persona over many seeds.

:func:`replicate` simulates each built-in participant (P1-P14 with the switching
learner, S1-S12 with the stepwise learner) over ``seeds`` seeds with the batch closed loop
(:mod:`dalog.teachers.batch`) and sets the paper's numbers beside the simulated ones:

* **Experiment 1**, every Table II cell: the paper's value, the simulated median over
  seeds and its 5-95 % interval; the cell is *inside* when the paper's value lies in that
  interval (:func:`table2`).
* **Experiment 2**, every claim of Sec. III-D as a check with its numbers
  (:data:`dalog.replication.claims.CLAIMS`).

The **score** is the number of Table II cells inside and of claims that hold. Each is
also given per **half** of the participants, the split used by ``dalog fit`` (fixed
before any result was seen, docs/MODEL.md): the *fit* half is the odd-numbered
participants (P1, P3, ..., S1, S3, ...), the *held-out* half the even-numbered. A claim
about a group is evaluated on the group's members within a half; a claim comparing
participants of both halves counts only in the total.

Seeds ``first_seed .. first_seed + seeds - 1``; the same arguments give the same report
byte for byte, whatever ``--jobs``. :meth:`Replication.markdown` writes that report
(:func:`replication_markdown`, at the end of this module: it was a module of its own that
imported this one back).
"""

from __future__ import annotations

import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Final, Literal

import numpy as np
import numpy.typing as npt
import polars as pl

from dalog.errors import ParameterError
from dalog.events import ParamValue
from dalog.learners import get as get_learner
from dalog.learners import params_from_mapping
from dalog.replication import claims as cl
from dalog.run.parallel import Executor, make_executor
from dalog.run.progress import progress
from dalog.teachers.batch import EXPERIMENT_LEARNER, ParamSets, simulate_batch
from dalog.teachers.persona import TABLE2_CELLS, builtin_personas, participant_names

F64 = npt.NDArray[np.float64]
Half = Literal["fit", "held-out"]
HALVES: Final[tuple[Half, ...]] = ("fit", "held-out")
DEFAULT_SEEDS: Final = 100
MAX_SEEDS: Final = 100_000
LEVEL: Final = 0.9
TABLE2_COLUMNS: Final = {"participant": pl.String(), "cell": pl.String(),
                         "paper": pl.Float64(), "median": pl.Float64(),
                         "lo": pl.Float64(), "hi": pl.Float64()}


def half_of(name: str) -> Half:
    """The half of a participant: odd number -> fit, even -> held-out (decided before
    any simulation, docs/MODEL.md)."""
    m = re.search(r"(\d+)$", name)
    if m is None:
        raise ParameterError(f"participant '{name}' has no number to assign it to a half")
    return "fit" if int(m.group(1)) % 2 else "held-out"


def members(names: Sequence[str], half: Half | None) -> tuple[str, ...]:
    return tuple(n for n in names if half is None or half_of(n) == half)


def check_seeds(seeds: int, first_seed: int) -> None:
    """Bounds of a seed range, before any work."""
    if not 1 <= seeds <= MAX_SEEDS:
        raise ParameterError(f"--seeds must be in [1, {MAX_SEEDS:,}], got {seeds}")
    if first_seed < 0 or first_seed + seeds > 2**53:
        raise ParameterError(f"--first-seed must keep every seed in [0, 2**53), got "
                             f"{first_seed}")


def learner_params(overrides: Mapping[str, object], experiments: Sequence[int] = (1, 2)
                   ) -> dict[str, dict[str, ParamValue]]:
    """``--set`` overrides split by the learners of ``experiments``: each name goes to
    every one that has it (alpha, tau, q_init to both); a name none has is an error."""
    out: dict[str, dict[str, ParamValue]] = {}
    names: set[str] = set()
    for lrn in (EXPERIMENT_LEARNER[e] for e in experiments):
        fields = set(get_learner(lrn).params_type.__struct_fields__)
        names |= fields
        mine = {k: v for k, v in overrides.items() if k in fields}
        out[lrn] = params_from_mapping(lrn, mine).to_dict()
    unknown = sorted(set(overrides) - names)
    if unknown:
        raise ParameterError(f"unknown parameter '{unknown[0]}': valid names are "
                             f"{', '.join(sorted(names))}")
    return out


# --------------------------------------------------------------------------- running


@dataclass(frozen=True)
class Task:
    """One persona's sessions: every parameter set of ``params`` x the seeds."""

    persona: str
    params: ParamSets
    first_seed: int
    seeds: int


def run_task(task: Task) -> dict[str, F64]:
    """The measures (:func:`dalog.replication.claims.measures`) of one persona's sessions."""
    persona = builtin_personas()[task.persona]
    res = simulate_batch(persona, task.params.learner, task.params,
                         np.arange(task.first_seed, task.first_seed + task.seeds),
                         checkpoints=cl.CHECKPOINTS)
    return cl.measures(res)


def run(names: Sequence[str], params: Mapping[str, ParamSets], first_seed: int,
        seeds: int, executor: Executor, *, quiet: bool = True, label: str = "simulating"
        ) -> dict[str, dict[str, F64]]:
    """Measures of every persona in ``names`` (results in the order of ``names``)."""
    per = builtin_personas()
    tasks = [Task(n, params[EXPERIMENT_LEARNER[per[n].experiment or 1]], first_seed, seeds)
             for n in names]
    out: dict[str, dict[str, F64]] = {}
    with progress(len(tasks), label, quiet=quiet) as advance:
        for task, result in zip(tasks, executor.map(run_task, tasks), strict=True):
            out[task.persona] = result
            advance(1)
    return out


# --------------------------------------------------------------------------- scoring


@dataclass(frozen=True)
class Table2:
    """Per (participant, cell): the paper's value and, per parameter set, the median and
    the 5-95 % interval over seeds (arrays (P, cells))."""

    participants: tuple[str, ...]
    cells: tuple[str, ...]
    paper: F64
    median: F64
    lo: F64
    hi: F64

    @property
    def inside(self) -> npt.NDArray[np.bool_]:
        return (self.lo <= self.paper) & (self.paper <= self.hi)

    def score(self, half: Half | None = None) -> npt.NDArray[np.int64]:
        """Cells inside, per parameter set (all participants, or one half's)."""
        mask = np.asarray([half is None or half_of(p) == half for p in self.participants])
        out: npt.NDArray[np.int64] = self.inside[:, mask].sum(axis=1)
        return out

    def size(self, half: Half | None = None) -> int:
        return sum(half is None or half_of(p) == half for p in self.participants)

    def error(self, half: Half | None = None) -> F64:
        """Mean |median - paper| over the half's cells, per parameter set."""
        mask = np.asarray([half is None or half_of(p) == half for p in self.participants])
        out: F64 = np.abs(self.median - self.paper)[:, mask].mean(axis=1)
        return out

    def frame(self, j: int = 0) -> pl.DataFrame:
        """Parameter set ``j``'s rows: participant, cell, paper, median, lo, hi."""
        return pl.DataFrame({"participant": list(self.participants), "cell": list(self.cells),
                             "paper": self.paper, "median": self.median[j], "lo": self.lo[j],
                             "hi": self.hi[j]}, schema=TABLE2_COLUMNS)


def table2(runs: Mapping[str, Mapping[str, F64]], names: Sequence[str]) -> Table2:
    """Table II's cells of the Experiment 1 personas in ``names``."""
    per = builtin_personas()
    rows = [(n, c) for n in names for c in TABLE2_CELLS if c in per[n].paper]
    tail = (1 - LEVEL) / 2
    q = {(n, c): np.quantile(runs[n][c], [tail, 0.5, 1 - tail], axis=1) for n, c in rows}
    return Table2(
        participants=tuple(n for n, _ in rows), cells=tuple(c for _, c in rows),
        paper=np.asarray([per[n].paper[c] for n, c in rows]),
        median=np.stack([q[r][1] for r in rows], axis=1),
        lo=np.stack([q[r][0] for r in rows], axis=1),
        hi=np.stack([q[r][2] for r in rows], axis=1))


@dataclass(frozen=True)
class ClaimCheck:
    """A claim evaluated on some participants: per parameter set, its statistic, whether
    it holds and its margin."""

    claim: cl.Claim
    half: Half | None
    names: tuple[str, ...]
    value: F64
    holds: npt.NDArray[np.bool_]
    margin: F64


def check_claims(runs: Mapping[str, Mapping[str, F64]], half: Half | None = None
                 ) -> list[ClaimCheck]:
    """Every claim evaluable within ``half`` (None: all participants)."""
    out = []
    for claim in cl.CLAIMS:
        names = claim.names_in(None if half is None else members(claim.participants, half))
        if not names or any(n not in runs for n in names):
            continue
        value, holds, margin = claim.evaluate(runs, names)
        out.append(ClaimCheck(claim, half, names, value, holds, margin))
    return out


def claim_score(checks: Sequence[ClaimCheck]) -> npt.NDArray[np.int64]:
    if not checks:
        return np.zeros(1, dtype=np.int64)
    out: npt.NDArray[np.int64] = np.sum([c.holds for c in checks], axis=0)
    return out


# --------------------------------------------------------------------------- report


@dataclass(frozen=True)
class Replication:
    """One parameter set's replication (see the module doc)."""

    seeds: int
    first_seed: int
    params: Mapping[str, Mapping[str, ParamValue]]
    table: Table2 | None
    claims: Mapping[Half | None, list[ClaimCheck]] = field(default_factory=dict)
    label: str = "default parameters"

    def table2_frame(self) -> pl.DataFrame:
        """Table II rows (participant, cell, paper, median, lo, hi); empty without Exp. 1."""
        return self.table.frame() if self.table is not None else pl.DataFrame(
            schema=TABLE2_COLUMNS)

    def scores(self) -> dict[str, tuple[int, int]]:
        """(score, out of) for ``table2`` and ``claims``, overall and per half."""
        out: dict[str, tuple[int, int]] = {}
        for half in (None, *HALVES):
            tag = "" if half is None else f" ({half})"
            if self.table is not None:
                out[f"table2{tag}"] = (int(self.table.score(half)[0]), self.table.size(half))
            checks = self.claims.get(half, [])
            if checks:
                out[f"claims{tag}"] = (int(claim_score(checks)[0]), len(checks))
        return out

    def score_line(self) -> str:
        s = self.scores()
        parts = []
        if "table2" in s:
            parts.append(f"Table II cells inside the simulated 5-95 % interval: "
                         f"{s['table2'][0]}/{s['table2'][1]}")
        if "claims" in s:
            parts.append(f"Experiment 2 claims that hold: {s['claims'][0]}/{s['claims'][1]}")
        return "; ".join(parts)

    def summary(self) -> str:
        """The score, per half, and which claims hold (a few lines)."""
        s = self.scores()
        lines = [f"Replication under {self.label}, {self.seeds} seeds: {self.score_line()}"]
        halves = [f"{k}: {v[0]}/{v[1]}" for k, v in s.items() if "(" in k]
        if halves:
            lines.append("  by half: " + "; ".join(halves))
        checks = self.claims.get(None, [])
        if checks:
            lines.append("  claims reproduced: " + (", ".join(
                c.claim.key for c in checks if c.holds[0]) or "none"))
            lines.append("  not reproduced: " + (", ".join(
                c.claim.key for c in checks if not c.holds[0]) or "none"))
        return "\n".join(lines)

    def markdown(self, heading: str = "##") -> str:
        return replication_markdown(self, heading)


def replicate(*, seeds: int = DEFAULT_SEEDS, first_seed: int = 0,
              overrides: Mapping[str, object] | None = None,
              experiments: Sequence[int] = (1, 2), jobs: int | None = None,
              cluster: str | None = None, quiet: bool = True,
              executor: Executor | None = None, label: str = "default parameters"
              ) -> Replication:
    """Every participant persona of ``experiments`` over ``seeds`` seeds, scored."""
    check_seeds(seeds, first_seed)
    for e in experiments:
        if e not in EXPERIMENT_LEARNER:
            raise ParameterError(f"unknown experiment {e} (experiments: 1, 2)")
    params = learner_params(overrides or {}, experiments)
    arrays = {lrn: ParamSets.from_dicts(lrn, [p]) for lrn, p in params.items()}
    names = [n for e in experiments for n in participant_names(e)]
    own = executor is None
    ex = make_executor(jobs, cluster) if executor is None else executor
    try:
        runs = run(names, arrays, first_seed, seeds, ex, quiet=quiet, label="replicating")
    finally:
        if own:
            ex.close()
    table = table2(runs, participant_names(1)) if 1 in experiments else None
    checks: dict[Half | None, list[ClaimCheck]] = {}
    if 2 in experiments:
        for half in (None, *HALVES):
            checks[half] = check_claims(runs, half)
    return Replication(seeds=seeds, first_seed=first_seed, params=params, table=table,
                       claims=checks, label=label)


def describe_params(params: Mapping[str, Any]) -> str:
    return ", ".join(f"{k}={v:g}" if isinstance(v, float) else f"{k}={v}"
                     for k, v in params.items())


# ------------------------------------------------------------------ the report as markdown


def _cell(text: str) -> str:
    """Text safe inside a markdown table cell."""
    return text.replace("|", "\\|")


def _num(x: float) -> str:
    return "n/a" if not np.isfinite(x) else f"{x:.3g}"


def _table2(table: Table2) -> str:
    by: dict[str, dict[str, str]] = {}
    inside = table.inside[0]
    for i, (p, c) in enumerate(zip(table.participants, table.cells, strict=True)):
        mark = "**in**" if inside[i] else "out"
        by.setdefault(p, {})[c] = (f"{table.paper[i]:.3f} / {table.median[0, i]:.3f} "
                                   f"[{table.lo[0, i]:.3f}, {table.hi[0, i]:.3f}] {mark}")
    cells = [c for c in TABLE2_CELLS if c in table.cells]
    lines = ["| participant | half | " + " | ".join(cells) + " |",
             "|---|---|" + "---|" * len(cells)]
    for p, row in by.items():
        lines.append(f"| {p} | {half_of(p)} | " + " | ".join(row.get(c, "") for c in cells)
                     + " |")
    per_cell = ["| cell | inside |", "|---|---:|"]
    for c in cells:
        idx = [i for i, x in enumerate(table.cells) if x == c]
        per_cell.append(f"| {c} | {int(inside[idx].sum())}/{len(idx)} |")
    return "\n".join(lines) + "\n\nCells inside, per column:\n\n" + "\n".join(per_cell) + "\n"


def _claims(checks: list[ClaimCheck]) -> str:
    lines = ["| claim | paper | source | participants | measure | simulated | rule | holds |",
             "|---|---|---|---|---|---:|---|---|"]
    for c in checks:
        lines.append(f"| {c.claim.key} | {_cell(c.claim.text)} | {c.claim.source} | "
                     f"{', '.join(c.names)} | {_cell(c.claim.measure)} | "
                     f"{_num(float(c.value[0]))} | {c.claim.rule} | "
                     f"{'**yes**' if c.holds[0] else 'no'} |")
    return "\n".join(lines) + "\n"


def replication_markdown(rep: Replication, heading: str = "##") -> str:
    """The whole report of one parameter set."""
    s = rep.scores()
    h2, h3 = heading, heading + "#"
    out = [f"{h2} Replication under {rep.label}\n",
           f"{rep.seeds} seeds per participant persona (seeds {rep.first_seed}.."
           f"{rep.first_seed + rep.seeds - 1}); "
           + "; ".join(f"{lrn}: {describe_params(p)}" for lrn, p in rep.params.items()) + ".\n",
           f"**Score**: {rep.score_line()}.\n"]
    halves = [f"{k}: {v[0]}/{v[1]}" for k, v in s.items() if "(" in k]
    if halves:
        out.append("By half (fit = odd-numbered participants, held-out = even-numbered): "
                   + "; ".join(halves) + ".\n")
    if rep.table is not None:
        out.append(f"{h3} Experiment 1: Table II (switching learner)\n")
        out.append("Each cell: the paper's probability / the simulated median [5 %, 95 %] "
                   "over seeds at the end of the session; **in** when the paper's value "
                   "lies in the interval.\n")
        out.append(_table2(rep.table))
    checks = rep.claims.get(None, [])
    if checks:
        out.append(f"{h3} Experiment 2: the claims of Sec. III-D (stepwise learner)\n")
        out.append("ka_score = min(P(nod | state of a Yes-question), P(shake | state of a "
                   "No-question)); learned >= 0.9, almost learned >= 0.8 "
                   "(dalog.replication.claims).\n")
        out.append(_claims(checks))
        held = [c.claim.key for c in checks if c.holds[0]]
        failed = [c.claim.key for c in checks if not c.holds[0]]
        out.append(f"Reproduced ({len(held)}): {', '.join(held) or 'none'}.  \n"
                   f"Not reproduced ({len(failed)}): {', '.join(failed) or 'none'}.\n")
    if rep.table is not None:
        t = rep.table
        inside = t.inside[0]
        gap = np.maximum(np.maximum(t.lo[0] - t.paper, t.paper - t.hi[0]), 0.0)
        near = int(((gap > 0) & (gap <= 0.01)).sum())
        far = [f"{p} {c} (paper {t.paper[i]:.3f}, simulated {t.median[0, i]:.3f} "
               f"[{t.lo[0, i]:.3f}, {t.hi[0, i]:.3f}])"
               for i, (p, c) in enumerate(zip(t.participants, t.cells, strict=True))
               if gap[i] > 0.1]
        out.append(f"Table II: {int(inside.sum())} of {inside.size} cells reproduced "
                   f"(inside the 90 % interval), {inside.size - int(inside.sum())} not; of "
                   f"those, {near} miss the interval by at most 0.01 and {len(far)} by more "
                   f"than 0.1: {'; '.join(far) or 'none'}.\n")
    return "\n".join(out)
