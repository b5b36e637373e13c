"""How close the model comes to the paper: every participant persona over many seeds.

:func:`replicate` simulates each built-in participant (P1-P14 with the switching
learner, S1-S12 with the stepwise learner) over ``seeds`` seeds with the batch closed loop
(:mod:`dalog.teachers.batch`), optionally under declared unknowns set to values (a fit's,
:mod:`dalog.teachers.unknowns`), and sets the paper's numbers beside the simulated ones:

* **Experiment 1**, every Table II cell: the paper's value, the simulated median and its
  5-95 % interval, and the proper scores (:mod:`dalog.replication.scores`). The headline
  is the CRPS skill against the mismatched-participant null with its bootstrap interval
  over seeds; *inside* (the paper's value in the interval) is a secondary count, always
  with its sharp and wide hits (:func:`table2`).
* **Experiment 2**, every claim (:data:`dalog.replication.claims.CLAIMS`), each quoting
  the sentence it tests; and, apart and not scored, the persona checks
  (:mod:`dalog.replication.persona_checks`).

**Halves** (fixed before any fit, docs/MODEL.md): Table II's *fit* half is the
odd-numbered participants, the *held-out* half the even-numbered; the claims' halves
alternate in the order of the paper (:attr:`Claim.half`).

Seeds ``first_seed .. first_seed + seeds - 1``; the same arguments give the same report
byte for byte, whatever ``--jobs`` (:func:`dalog.replication.report.markdown`).
"""

from __future__ import annotations

import re
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any, Final, Literal

import numpy as np
import numpy.typing as npt
import polars as pl

from dalog.errors import ParameterError
from dalog.events import ParamValue
from dalog.learners import get as get_learner
from dalog.learners import params_from_mapping
from dalog.replication import claims as cl
from dalog.replication import measures as ms
from dalog.replication import scores as sc
from dalog.replication.persona_checks import PERSONA_CHECKS
from dalog.run.parallel import Executor, make_executor
from dalog.run.progress import progress
from dalog.teachers.batch import EXPERIMENT_LEARNER, ParamSets, simulate_batch
from dalog.teachers.persona import TABLE2_CELLS, Persona, builtin_personas, participant_names
from dalog.teachers.unknowns import Unknown, Value, apply, learner_values

F64 = npt.NDArray[np.float64]
Half = Literal["fit", "held-out"]
HALVES: Final[tuple[Half, ...]] = ("fit", "held-out")
DEFAULT_SEEDS: Final = 100
MAX_SEEDS: Final = 100_000
LEVEL: Final = 0.9
TABLE2_COLUMNS: Final = {"participant": pl.String(), "cell": pl.String(),
                         "paper": pl.Float64(), "median": pl.Float64(),
                         "lo": pl.Float64(), "hi": pl.Float64(), "crps": pl.Float64(),
                         "null_crps": pl.Float64(), "interval_score": pl.Float64(),
                         "percentile": pl.Float64()}


def half_of(name: str) -> Half:
    """The Table II half of a participant: odd number -> fit, even -> held-out (decided
    before any simulation, docs/MODEL.md)."""
    m = re.search(r"(\d+)$", name)
    if m is None:
        raise ParameterError(f"participant '{name}' has no number to assign it to a half")
    return "fit" if int(m.group(1)) % 2 else "held-out"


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

    persona: Persona
    params: ParamSets
    first_seed: int
    seeds: int


def run_task(task: Task) -> dict[str, F64]:
    """The measures (:func:`dalog.replication.measures.measures`) of one persona's
    sessions."""
    res = simulate_batch(task.persona, task.params.learner, task.params,
                         np.arange(task.first_seed, task.first_seed + task.seeds),
                         checkpoints=ms.CHECKPOINTS, trace=task.params.learner == "stepwise")
    return ms.measures(res)


def run(names: Sequence[str], params: Mapping[str, ParamSets], first_seed: int,
        seeds: int, executor: Executor, *, quiet: bool = True, label: str = "simulating",
        personas: Mapping[str, Persona] | None = None) -> dict[str, dict[str, F64]]:
    """Measures of every persona in ``names`` (results in the order of ``names``);
    ``personas`` replaces built-in ones by name (the personas under fitted unknowns)."""
    per = {**builtin_personas(), **(personas or {})}
    tasks = [Task(per[n], params[EXPERIMENT_LEARNER[per[n].experiment or 1]], first_seed,
                  seeds) for n in names]
    out: dict[str, dict[str, F64]] = {}
    with progress(len(tasks), label, quiet=quiet) as advance:
        for name, result in zip(names, executor.map(run_task, tasks), strict=True):
            out[name] = result
            advance(1)
    return out


# --------------------------------------------------------------------------- scoring


@dataclass(frozen=True)
class Table2:
    """Per (participant, cell): the paper's value and, per parameter set, the median and
    the 5-95 % interval over seeds (arrays (P, cells)), and the seeds' values themselves
    (``samples``, (P, cells, seeds); NaN pads a participant with fewer recorded sessions)
    for the proper scores (:mod:`dalog.replication.scores`)."""

    participants: tuple[str, ...]
    cells: tuple[str, ...]
    paper: F64
    median: F64
    lo: F64
    hi: F64
    samples: F64

    @property
    def inside(self) -> npt.NDArray[np.bool_]:
        return sc.inside(self.paper, self.lo, self.hi)

    def mask(self, half: Half | None = None) -> npt.NDArray[np.bool_]:
        return np.asarray([half is None or half_of(p) == half for p in self.participants],
                          dtype=np.bool_)

    def score(self, half: Half | None = None) -> npt.NDArray[np.int64]:
        """Cells inside, per parameter set (all participants, or one half's)."""
        out: npt.NDArray[np.int64] = self.inside[:, self.mask(half)].sum(axis=1)
        return out

    def size(self, half: Half | None = None) -> int:
        return int(self.mask(half).sum())

    def cell_scores(self, j: int = 0) -> sc.CellScores:
        """Parameter set ``j``'s proper scores of every cell."""
        return sc.cell_scores(self.samples[j], self.paper, self.participants, self.cells)

    def skills(self, j: int = 0) -> dict[str, sc.Skill]:
        """Parameter set ``j``'s skill with its bootstrap interval: ``all``, per half
        (``fit``, ``held-out``) and per Table II column."""
        model, null = sc.resampled(self.samples[j], self.paper, self.participants,
                                   self.cells)
        out = {"all": sc.skill_of(model, null)}
        for half in HALVES:
            if self.mask(half).any():
                out[half] = sc.skill_of(model, null, self.mask(half))
        cells = np.asarray(self.cells)
        for c in dict.fromkeys(self.cells):
            out[c] = sc.skill_of(model, null, cells == c)
        return out

    def frame(self, j: int = 0) -> pl.DataFrame:
        """Parameter set ``j``'s rows: participant, cell, paper, median, lo, hi, and the
        proper scores (crps, null_crps, interval_score, percentile)."""
        cs = self.cell_scores(j)
        return pl.DataFrame({"participant": list(self.participants), "cell": list(self.cells),
                             "paper": self.paper, "median": self.median[j], "lo": self.lo[j],
                             "hi": self.hi[j], "crps": cs.crps, "null_crps": cs.null,
                             "interval_score": cs.interval, "percentile": cs.percentile},
                            schema=TABLE2_COLUMNS)


def table2(runs: Mapping[str, Mapping[str, F64]], names: Sequence[str]) -> Table2:
    """Table II's cells of the Experiment 1 personas in ``names``."""
    per = builtin_personas()
    rows = [(n, c) for n in names for c in TABLE2_CELLS if c in per[n].paper]
    width = max(runs[n][c].shape[1] for n, c in rows)
    sets = max(runs[n][c].shape[0] for n, c in rows)
    samples = np.full((sets, len(rows), width), np.nan)
    for i, (n, c) in enumerate(rows):
        x = runs[n][c]
        samples[:, i, :x.shape[1]] = x
    with warnings.catch_warnings():  # a cell no session has: NaN
        warnings.simplefilter("ignore", RuntimeWarning)
        q = np.nanquantile(samples, [(1 - LEVEL) / 2, 0.5, 1 - (1 - LEVEL) / 2], axis=2)
    return Table2(
        participants=tuple(n for n, _ in rows), cells=tuple(c for _, c in rows),
        paper=np.asarray([per[n].paper[c] for n, c in rows]),
        median=q[1], lo=q[0], hi=q[2], samples=samples)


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


def check_claims(runs: Mapping[str, Mapping[str, F64]], half: Half | None = None,
                 claims: Sequence[cl.Claim] = cl.CLAIMS) -> list[ClaimCheck]:
    """Every claim of ``half`` (None: all) whose participants were simulated."""
    out = []
    for claim in claims:
        if (half is not None and claim.half != half) or any(
                n not in runs for n in claim.participants):
            continue
        value, holds, margin = claim.evaluate(runs)
        out.append(ClaimCheck(claim, claim.half, claim.participants, value, holds, margin))
    return out


def check_personas(runs: Mapping[str, Mapping[str, F64]]) -> list[ClaimCheck]:
    """The persona checks (:mod:`dalog.replication.persona_checks`) whose participants
    were simulated; not part of any score."""
    return check_claims(runs, None, PERSONA_CHECKS)


def claim_score(checks: Sequence[ClaimCheck]) -> npt.NDArray[np.int64]:
    if not checks:
        return np.zeros(1, dtype=np.int64)
    out: npt.NDArray[np.int64] = np.sum([c.holds for c in checks], axis=0)
    return out


# --------------------------------------------------------------------------- result


@dataclass(frozen=True)
class Replication:
    """One parameter set's replication (see the module doc); the report is
    :func:`dalog.replication.report.markdown`."""

    seeds: int
    first_seed: int
    params: Mapping[str, Mapping[str, ParamValue]]
    table: Table2 | None
    claims: Mapping[Half | None, list[ClaimCheck]] = field(default_factory=dict)
    persona_checks: list[ClaimCheck] = field(default_factory=list)
    label: str = "default parameters"

    @cached_property
    def skills(self) -> dict[str, sc.Skill]:
        """Table II's CRPS skill with its bootstrap interval (:meth:`Table2.skills`)."""
        return self.table.skills() if self.table is not None else {}

    def table2_frame(self) -> pl.DataFrame:
        """Table II rows (participant, cell, paper, median, lo, hi, proper scores); empty
        without Exp. 1."""
        return self.table.frame() if self.table is not None else pl.DataFrame(
            schema=TABLE2_COLUMNS)

    def counts(self, half: Half | None = None) -> dict[str, int]:
        """Table II hits: inside, sharp, wide, cells (of a half of the participants)."""
        if self.table is None:
            return {}
        return self.table.cell_scores().counts(self.table.mask(half))

    def scores(self) -> dict[str, tuple[int, int]]:
        """(score, out of) for ``table2`` (cells inside) and ``claims``, overall and per
        half."""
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
        if self.table is not None:
            k, c = self.skills["all"], self.counts()
            parts.append(f"Table II CRPS skill against the mismatched-participant null: {k} "
                         f"(90 % bootstrap over seeds); inside the 5-95 % interval "
                         f"{c['inside']}/{c['cells']} ({c['sharp']} sharp: narrower than "
                         f"{sc.SHARP:g}; {c['wide']} wide: wider than {sc.WIDE:g})")
        if "claims" in s:
            fit_, held = s.get("claims (fit)", (0, 0)), s.get("claims (held-out)", (0, 0))
            parts.append(f"Experiment 2 claims that hold: {s['claims'][0]}/{s['claims'][1]} "
                         f"(fit half {fit_[0]}/{fit_[1]}, held-out half {held[0]}/{held[1]})")
        return "; ".join(parts)

    def summary(self) -> str:
        """The score, per half, and which claims hold (a few lines)."""
        lines = [f"Replication under {self.label}, {self.seeds} seeds: {self.score_line()}"]
        if self.table is not None:
            lines.append("  Table II skill by half: " + "; ".join(
                f"{h} {self.skills[h]}" for h in HALVES if h in self.skills))
        checks = self.claims.get(None, [])
        if checks:
            lines.append("  claims reproduced: " + (", ".join(
                c.claim.key for c in checks if c.holds[0]) or "none"))
            lines.append("  not reproduced: " + (", ".join(
                c.claim.key for c in checks if not c.holds[0]) or "none"))
        if self.persona_checks:
            bad = [c.claim.key for c in self.persona_checks if not c.holds[0]]
            lines.append(f"  persona checks (not scored): "
                         f"{len(self.persona_checks) - len(bad)}/{len(self.persona_checks)} "
                         f"hold" + (f"; failing: {', '.join(bad)}" if bad else ""))
        return "\n".join(lines)


def replicate(*, seeds: int = DEFAULT_SEEDS, first_seed: int = 0,
              overrides: Mapping[str, object] | None = None,
              experiments: Sequence[int] = (1, 2), jobs: int | None = None,
              cluster: str | None = None, quiet: bool = True,
              executor: Executor | None = None, label: str | None = None,
              values: Mapping[Unknown, Value | None] | None = None) -> Replication:
    """Every participant persona of ``experiments`` over ``seeds`` seeds, scored.
    ``values``: declared unknowns set (:mod:`dalog.teachers.unknowns`: the personas and
    learner parameters of a fit; ``overrides`` win over its learner values). ``label``
    names the parameters in the report (default: "default parameters", or the overrides
    given)."""
    check_seeds(seeds, first_seed)
    for e in experiments:
        if e not in EXPERIMENT_LEARNER:
            raise ParameterError(f"unknown experiment {e} (experiments: 1, 2)")
    vals = dict(values or {})
    params = learner_params(overrides or {}, experiments)
    for e in experiments:
        lrn = EXPERIMENT_LEARNER[e]
        given = {k: v for k, v in (overrides or {}).items() if k in params[lrn]}
        params[lrn] = params_from_mapping(lrn, {**learner_values(vals, e), **given}).to_dict()
    arrays = {lrn: ParamSets.from_dicts(lrn, [p]) for lrn, p in params.items()}
    names = [n for e in experiments for n in participant_names(e)]
    personas = {n: apply(builtin_personas()[n], vals) for n in names} if vals else None
    own = executor is None
    ex = make_executor(jobs, cluster) if executor is None else executor
    try:
        runs = run(names, arrays, first_seed, seeds, ex, quiet=quiet, label="replicating",
                   personas=personas)
    finally:
        if own:
            ex.close()
    return score_runs(runs, experiments, seeds=seeds, first_seed=first_seed, params=params,
                      label=label or ("the parameters " + describe_params(overrides)
                                      if overrides else "default parameters"))


def score_runs(runs: Mapping[str, Mapping[str, F64]], experiments: Sequence[int], *,
               seeds: int, first_seed: int, params: Mapping[str, Mapping[str, ParamValue]],
               label: str) -> Replication:
    """A :class:`Replication` of simulated measures (parameter set 0)."""
    table = table2(runs, participant_names(1)) if 1 in experiments else None
    checks: dict[Half | None, list[ClaimCheck]] = {}
    if 2 in experiments:
        for half in (None, *HALVES):
            checks[half] = check_claims(runs, half)
    return Replication(seeds=seeds, first_seed=first_seed, params=params, table=table,
                       claims=checks, persona_checks=check_personas(runs), label=label)


def describe_params(params: Mapping[str, Any]) -> str:
    return ", ".join(f"{k}={v:g}" if isinstance(v, float) else f"{k}={v}"
                     for k, v in params.items())
