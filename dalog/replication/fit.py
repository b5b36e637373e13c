"""Fit what the paper does not report: a grid search for the best replication score.

``dalog fit`` searches the learner parameters the paper leaves open (switching:
``recall_threshold``, ``memory_update``, ``q_init``; stepwise: ``split_threshold``,
``split_init``, ``memory_update``, ``consistency``, ``q_init``; ``alpha`` and ``tau``
only within :data:`BANDS` around the paper's 0.1 and 0.16, and only when asked) for the
parameter set whose simulated participants come closest to the paper:

* Experiment 1 (switching): the number of Table II cells inside the simulated 5-95 %
  interval (:mod:`dalog.replication.replicate`);
* Experiment 2 (stepwise): the number of Sec. III-D claims that hold
  (:mod:`dalog.replication.claims`).

**Held-out participants.** The score that chooses is the *fit* half's (odd-numbered
participants); the *held-out* half (even-numbered) is only reported. The split was fixed
before any simulation (docs/MODEL.md); nothing in a persona or a default was chosen by
looking at the held-out half. Ties on the fit score go to the smaller mean |median -
paper| over the fit half's cells (Experiment 1) or the larger mean claim margin
(Experiment 2), then to the first set in grid order.

The fit runs on seeds ``first_seed ..`` (default 1000 .. 1049), apart from the seeds of
``dalog replicate`` (0 ..), so the report's replication under the fitted parameters is
on fresh seeds. The **sensitivity** table gives the score as each grid parameter moves
alone, the others at the best set.

Grid syntax as ``dalog sweep``: ``NAME=A:B:N`` or ``NAME=V1,V2,...``. Bad grids (unknown
name, a value out of range, an empty list, too many sets or too much work) are one-line
errors before any simulation.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Final

import numpy as np
import numpy.typing as npt

from dalog.errors import ParameterError
from dalog.events import ParamValue
from dalog.learners import get as get_learner
from dalog.replay.sweep import GridAxis, combinations, parse_grid, typed_grid
from dalog.replication.replicate import (
    HALVES,
    Half,
    check_claims,
    check_seeds,
    claim_score,
    describe_params,
    run,
    table2,
)
from dalog.run.parallel import Executor, make_executor
from dalog.teachers.batch import EXPERIMENT_LEARNER, ParamSets, grid
from dalog.teachers.persona import builtin_personas, participant_names

F64 = npt.NDArray[np.float64]
I64 = npt.NDArray[np.int64]

#: Where alpha and tau may go: within 20 % of the paper's values (0.1 and 0.16).
BANDS: Final[Mapping[str, tuple[float, float]]] = {"alpha": (0.08, 0.12),
                                                   "tau": (0.128, 0.192)}
DEFAULT_GRIDS: Final[Mapping[int, tuple[str, ...]]] = {
    1: ("recall_threshold=0.1:0.7:13", "memory_update=always,memorize_only",
        "q_init=-0.4:0.4:9"),
    2: ("split_threshold=0.5:0.95:10", "split_init=copy,zero", "memory_update=target,both",
        "consistency=sample,greedy", "q_init=-0.4:0.4:5"),
}
DEFAULT_SEEDS: Final = 50
DEFAULT_FIRST_SEED: Final = 1000
MAX_SETS: Final = 100_000
#: The most session-turns one fit may simulate (about an hour on two cores).
MAX_WORK: Final = 5 * 10**9


@dataclass(frozen=True)
class Score:
    """One parameter set's score, per half and in total (and out of how many)."""

    fit: int
    held_out: int
    total: int
    of: tuple[int, int, int]

    def __str__(self) -> str:
        return (f"fit {self.fit}/{self.of[0]}, held-out {self.held_out}/{self.of[1]}, "
                f"total {self.total}/{self.of[2]}")


@dataclass(frozen=True)
class ExperimentFit:
    """The grid search of one experiment."""

    experiment: int
    learner: str
    axes: tuple[GridAxis, ...]
    grid: ParamSets  # P sets, the last is the defaults
    fit: I64
    held_out: I64
    total: I64
    tiebreak: F64  # larger is better
    of: tuple[int, int, int]
    best: int

    @property
    def sets(self) -> int:
        return self.grid.size - 1

    def score(self, j: int) -> Score:
        return Score(int(self.fit[j]), int(self.held_out[j]), int(self.total[j]), self.of)

    def best_params(self) -> dict[str, ParamValue]:
        return self.grid.row(self.best)

    def default_score(self) -> Score:
        return self.score(self.grid.size - 1)

    def sensitivity(self) -> list[tuple[str, ParamValue, Score, bool]]:
        """(parameter, value, score, is the best's value) as each axis moves alone."""
        sizes = [len(a.values) for a in self.axes]
        strides = [math.prod(sizes[i + 1:]) for i in range(len(sizes))]
        digits = [(self.best // st) % n for st, n in zip(strides, sizes, strict=True)]
        out = []
        for i, ax in enumerate(self.axes):
            for k in range(sizes[i]):
                j = self.best + (k - digits[i]) * strides[i]
                out.append((ax.name, self.grid.row(j)[ax.name], self.score(j), k == digits[i]))
        return out


def _bounded_items(items: Sequence[str]) -> None:
    """A range's N is checked before numpy allocates it."""
    for item in items:
        _, _, spec = item.partition("=")
        parts = spec.split(":")
        if len(parts) == 3:
            try:
                n = int(parts[2].strip())
            except ValueError:
                continue  # parse_grid names the error
            if n > MAX_SETS:
                raise ParameterError(f"grid {item!r}: {n:,} values exceed the limit of "
                                     f"{MAX_SETS:,} parameter sets")


def _axes_for(experiment: int, items: Sequence[str]) -> tuple[GridAxis, ...]:
    learner = EXPERIMENT_LEARNER[experiment]
    fields = set(get_learner(learner).params_type.__struct_fields__)
    axes = [a for a in parse_grid(items) if a.name in fields]
    if not axes:
        raise ParameterError(f"the grid names no parameter of the {learner} learner "
                             f"(experiment {experiment}); its parameters: "
                             f"{', '.join(sorted(fields))}")
    typed = typed_grid(axes, learner)
    for ax in axes:
        band = BANDS.get(ax.name)
        if band is not None:
            bad = [v for v in typed[ax.name] if not band[0] <= float(v) <= band[1]]
            if bad:
                raise ParameterError(
                    f"grid '{ax.name}': {bad[0]} is outside the band [{band[0]:g}, "
                    f"{band[1]:g}] around the paper's value that fit may search")
    return tuple(GridAxis(a.name, tuple(typed[a.name]), a.is_range) for a in axes)


def plan(experiments: Sequence[int], grid: Sequence[str], seeds: int, first_seed: int
         ) -> dict[int, tuple[GridAxis, ...]]:
    """The axes of every experiment, validated with all bounds, before any work."""
    check_seeds(seeds, first_seed)
    if not experiments:
        raise ParameterError("no experiment to fit")
    _bounded_items(grid)
    every = set().union(*(get_learner(lrn).params_type.__struct_fields__
                          for lrn in EXPERIMENT_LEARNER.values()))
    for ax in parse_grid(grid):
        if ax.name not in every:
            raise ParameterError(f"unknown parameter '{ax.name}': valid names are "
                                 f"{', '.join(sorted(every))}")
    out: dict[int, tuple[GridAxis, ...]] = {}
    for e in experiments:
        if e not in EXPERIMENT_LEARNER:
            raise ParameterError(f"unknown experiment {e} (experiments: 1, 2)")
        out[e] = _axes_for(e, grid or DEFAULT_GRIDS[e])
        sets = combinations(out[e])
        if sets > MAX_SETS:
            raise ParameterError(f"the grid of experiment {e} has {sets:,} parameter sets; "
                                 f"the limit is {MAX_SETS:,}")
        turns = sum(p.turns for p in builtin_personas().values() if p.experiment == e)
        if sets * seeds * turns > MAX_WORK:
            raise ParameterError(
                f"experiment {e}: {sets:,} sets x {seeds:,} seeds x {turns:,} turns is "
                f"{sets * seeds * turns:,} session-turns, above the limit of {MAX_WORK:,}")
    return out


def _grid(learner: str, axes: Sequence[GridAxis]) -> ParamSets:
    """Every combination (the last axis fastest), then the defaults as the last set."""
    sets = grid(learner, {a.name: list(a.values) for a in axes})
    default = ParamSets.from_dicts(learner, [{}])
    return ParamSets(learner, {k: np.concatenate([v, default.values[k]])
                                 for k, v in sets.values.items()})


def fit_experiment(experiment: int, axes: Sequence[GridAxis], seeds: int, first_seed: int,
                   executor: Executor, quiet: bool = True) -> ExperimentFit:
    learner = EXPERIMENT_LEARNER[experiment]
    params = _grid(learner, axes)
    names = participant_names(experiment)
    runs = run(names, {learner: params}, first_seed, seeds, executor, quiet=quiet,
               label=f"fitting experiment {experiment}")
    scores: dict[Half | None, I64] = {}
    if experiment == 1:
        t2 = table2(runs, names)
        for half in (None, *HALVES):
            scores[half] = t2.score(half)
        tiebreak = -t2.error("fit")
        of = (t2.size("fit"), t2.size("held-out"), t2.size())
    else:
        sizes = []
        for half in (None, *HALVES):
            checks = check_claims(runs, half)
            scores[half] = claim_score(checks)
            sizes.append(len(checks))
            if half == "fit":
                tiebreak = np.mean([c.margin for c in checks], axis=0)
        of = (sizes[1], sizes[2], sizes[0])
    sets = params.size - 1
    key = np.lexsort((np.arange(sets), -tiebreak[:sets], -scores["fit"][:sets]))
    return ExperimentFit(experiment=experiment, learner=learner, axes=tuple(axes), grid=params,
                         fit=scores["fit"], held_out=scores["held-out"], total=scores[None],
                         tiebreak=tiebreak, of=of, best=int(key[0]))


@dataclass(frozen=True)
class FitResult:
    seeds: int
    first_seed: int
    experiments: tuple[ExperimentFit, ...]

    def best_overrides(self) -> dict[str, ParamValue]:
        """The fitted parameters as ``--set`` overrides (per learner, no clash: alpha,
        tau and q_init of a learner only come from its own experiment)."""
        out: dict[str, ParamValue] = {}
        for e in self.experiments:
            out.update({k: v for k, v in e.best_params().items()
                        if k not in ("alpha", "tau", "q_init")})
        return out

    def learner_params(self) -> dict[str, dict[str, ParamValue]]:
        return {e.learner: e.best_params() for e in self.experiments}

    def markdown(self, heading: str = "##") -> str:
        h3 = heading + "#"
        out = [f"{heading} Fit of the parameters the paper does not report\n",
               f"Seeds {self.first_seed}..{self.first_seed + self.seeds - 1} per participant "
               "and parameter set. The fit half is the odd-numbered participants (it chooses "
               "the set); the held-out half, the even-numbered, is only reported (split "
               "fixed before any simulation).\n"]
        for e in self.experiments:
            what = ("Table II cells inside the 5-95 % interval" if e.experiment == 1
                    else "Sec. III-D claims that hold")
            out.append(f"{h3} Experiment {e.experiment} ({e.learner} learner): {what}\n")
            out.append(f"Grid: {', '.join(f'{a.name} ({len(a.values)})' for a in e.axes)} = "
                       f"{e.sets:,} parameter sets.\n")
            out.append(f"- best: {describe_params(e.best_params())}\n"
                       f"- best's score: {e.score(e.best)}\n"
                       f"- defaults' score: {e.default_score()}\n"
                       f"- the best fit-half score in the grid: {int(e.fit[:-1].max())}; "
                       f"the best held-out score in the grid (not used to choose): "
                       f"{int(e.held_out[:-1].max())}\n")
            out.append("Sensitivity (each parameter alone, the others at the best set):\n")
            rows = ["| parameter | value | fit | held-out | total |", "|---|---|---:|---:|---:|"]
            for name, value, sc, mark in e.sensitivity():
                v = f"{value:g}" if isinstance(value, float) else str(value)
                rows.append(f"| {name} | {'**' + v + '**' if mark else v} | {sc.fit} | "
                            f"{sc.held_out} | {sc.total} |")
            out.append("\n".join(rows) + "\n")
        return "\n".join(out)


def fit(*, experiments: Sequence[int] = (1, 2), grid: Sequence[str] = (),
        seeds: int = DEFAULT_SEEDS, first_seed: int = DEFAULT_FIRST_SEED,
        jobs: int | None = None, cluster: str | None = None, quiet: bool = True,
        executor: Executor | None = None) -> FitResult:
    """Grid-search every experiment in ``experiments`` (see the module doc)."""
    axes = plan(experiments, grid, seeds, first_seed)
    own = executor is None
    ex = make_executor(jobs, cluster) if executor is None else executor
    try:
        results = tuple(fit_experiment(e, axes[e], seeds, first_seed, ex, quiet)
                        for e in experiments)
    finally:
        if own:
            ex.close()
    return FitResult(seeds=seeds, first_seed=first_seed, experiments=results)
