"""Infer what the paper leaves out: search the declared unknowns for the best fit-half score.

``dalog fit`` searches, per experiment, every unknown of ``dalog/data/unknowns.json`` (or
``--unknowns FILE``) together: the learner parameters the paper does not report and the
teacher behaviours its personas had to guess (reward rule, particle mix, No-utterances,
tightenings; :mod:`dalog.teachers.unknowns`), each shared by a duration group. The space
mixes choices, integers and continuous ranges, so the search is optuna's TPE sampler
(seeded: the same arguments give the same trials), ``trials`` evaluations per experiment.
alpha and tau stay at the paper's 0.1 and 0.16 unless ``free_alpha_tau`` (a second,
labelled fit), and then only within :data:`BANDS`.

What is maximised, on the **fit half** only:

* Experiment 1: the CRPS skill of Table II against the mismatched-participant null
  (:mod:`dalog.replication.scores`) over the odd-numbered participants;
* Experiment 2: the claims of the fit half (:data:`dalog.replication.claims.CLAIMS`, every
  other claim in the paper's order) that hold, plus a quarter of their mean margin (which
  breaks ties and guides the search between counts).

A candidate is **refused** when it moves any binding persona check
(:mod:`dalog.replication.persona_checks`: what the paper reports of the teachers; not the
tightening counts, which the robot moves too) further from the paper than the personas as
written are: a check that holds as written must hold, one that fails must not fail by
more than :data:`TOLERANCE` (:func:`floors`). A refused candidate scores below every
accepted one, the lower the further it moves the checks, so the search is led back. The
fit may fill in what the paper leaves out, never contradict what it says.

The held-out half (even-numbered participants; the other claims) is only reported. The
fit runs on seeds ``first_seed ..`` (default 1000 .. 1049), apart from ``dalog
replicate``'s (0 ..). Every optimum on the edge of its range is flagged. The
**sensitivity** table moves each unknown alone across its range, the others at the best.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Final

import msgspec
import numpy as np
import numpy.typing as npt

from dalog.errors import ParameterError
from dalog.events import ParamValue
from dalog.learners import params_from_mapping
from dalog.replication.replicate import (
    HALVES,
    Half,
    check_claims,
    check_personas,
    check_seeds,
    run,
    table2,
)
from dalog.run.inputs import read_input
from dalog.run.parallel import Executor, make_executor
from dalog.run.progress import progress as progress_bar
from dalog.teachers.batch import EXPERIMENT_LEARNER, ParamSets
from dalog.teachers.persona import builtin_personas, participant_names
from dalog.teachers.unknowns import Unknown, Unknowns, Value, apply, learner_values, load_unknowns

F64 = npt.NDArray[np.float64]

#: Where alpha and tau may go in the labelled second fit: within 20 % of the paper's.
BANDS: Final[Mapping[str, tuple[float, float]]] = {"alpha": (0.08, 0.12),
                                                   "tau": (0.128, 0.192)}
DEFAULT_SEEDS: Final = 50
DEFAULT_FIRST_SEED: Final = 1000
DEFAULT_TRIALS: Final = 300
MAX_TRIALS: Final = 100_000
SAMPLER_SEED: Final = 21
#: The most session-turns one fit may simulate (about an hour on two cores).
MAX_WORK: Final = 5 * 10**9
#: A refused candidate's score: below any real one (less how far it moves the persona
#: checks from the paper).
REFUSED: Final = -100.0
SENSITIVITY_POINTS: Final = 5
#: How much further from the paper a persona check that already fails as written may go
#: (margin units): a new schedule reshuffles the utterances, and a median over seeds
#: moves with it.
TOLERANCE: Final = 0.05


def floors(written: Mapping[str, float]) -> dict[str, float]:
    """The lowest margin a candidate may give each binding persona check: 0 for one the
    personas as written pass, its written margin less :data:`TOLERANCE` for one they
    fail."""
    return {k: 0.0 if m >= 0 else m - TOLERANCE for k, m in written.items()}


@dataclass(frozen=True)
class Score:
    """One candidate's scores: the objective's fit and held-out values and the counts."""

    fit: float
    held_out: float
    detail: str
    refused: str = ""
    #: Experiment 2: every claim's statistic and whether it holds.
    claims: Mapping[str, tuple[float, bool]] = field(default_factory=dict)

    def __str__(self) -> str:
        if self.refused:
            return f"refused ({self.refused})"
        return self.detail


@dataclass(frozen=True)
class Trial:
    values: dict[str, Value]
    score: Score


@dataclass(frozen=True)
class ExperimentFit:
    """The search of one experiment."""

    experiment: int
    learner: str
    space: tuple[Unknown, ...]
    trials: tuple[Trial, ...]
    default: Score
    best: int
    sensitivity: tuple[tuple[str, Value, Score, bool], ...]
    label: str

    def best_values(self) -> dict[str, Value]:
        return self.trials[self.best].values

    def best_score(self) -> Score:
        return self.trials[self.best].score

    def edges(self) -> list[tuple[str, Value, str]]:
        """(unknown, best value, "low"/"high") for every optimum on its range's edge."""
        vals = self.best_values()
        out = []
        for u in self.space:
            side = u.edge(vals[u.name])
            if side is not None:
                out.append((u.name, vals[u.name], side))
        return out


# --------------------------------------------------------------------------- space


def _alpha_tau(experiment: int) -> tuple[Unknown, ...]:
    return tuple(Unknown(name=f"e{experiment}.{k}", experiment=experiment,  # type: ignore[arg-type]
                         kind="learner", param=k, range=band,
                         source="the paper's value, within 20 % (the labelled second fit)")
                 for k, band in BANDS.items())


def space_of(unknowns: Unknowns, experiment: int, free_alpha_tau: bool = False
             ) -> tuple[Unknown, ...]:
    """The unknowns one experiment's fit searches (an empty space is an error)."""
    out = unknowns.of(experiment)
    for u in out:
        if u.kind == "learner" and u.param in BANDS:
            raise ParameterError(f"unknown '{u.name}': field 'param' is '{u.param}', which "
                                 "stays at the paper's value (free it with "
                                 "--free-alpha-tau, within 20 %)")
    if free_alpha_tau:
        out = (*out, *_alpha_tau(experiment))
    if not out:
        raise ParameterError(f"experiment {experiment}: the unknowns declare nothing to "
                             "search (an empty search space)")
    return out


def _resolve(space: Sequence[Unknown], values: Mapping[str, Value]) -> dict[Unknown, Value]:
    return {u: values[u.name] for u in space if u.name in values}


# --------------------------------------------------------------------------- scoring


@dataclass(frozen=True)
class Evaluator:
    """Scores candidates of one experiment on fixed seeds (see the module doc); ``names``
    restricts the simulation to some participants (:mod:`dalog.replication.reach`)."""

    experiment: int
    space: tuple[Unknown, ...]
    seeds: int
    first_seed: int
    executor: Executor
    #: persona check -> the lowest margin a candidate may have (min(written margin, 0))
    anchors: Mapping[str, float]
    names: tuple[str, ...] = ()

    def runs(self, values: Mapping[str, Value]) -> dict[str, dict[str, F64]]:
        lrn = EXPERIMENT_LEARNER[self.experiment]
        vals = _resolve(self.space, values)
        params = params_from_mapping(lrn, learner_values(vals, self.experiment)).to_dict()
        names = self.names or participant_names(self.experiment)
        personas = {n: apply(builtin_personas()[n], vals) for n in names}
        return run(names, {lrn: ParamSets.from_dicts(lrn, [params])}, self.first_seed,
                   self.seeds, self.executor, personas=personas)

    def broken(self, runs: Mapping[str, Mapping[str, F64]]) -> tuple[list[str],
                                                                      dict[str, float]]:
        """The persona checks a candidate moves away from the paper (of those its
        simulated participants allow), and every check's margin."""
        margins = {c.claim.key: float(c.margin[0]) for c in check_personas(runs)
                   if c.claim.binding}
        return sorted(k for k, floor in self.anchors.items()
                      if k in margins and margins[k] < floor - 1e-12), margins

    def score(self, values: Mapping[str, Value]) -> tuple[Score, dict[str, float]]:
        runs = self.runs(values)
        broken, margins = self.broken(runs)
        claims = {}
        if self.experiment == 1:
            t = table2(runs, participant_names(1))
            cs = t.cell_scores()
            fit_, held, total = (cs.skill(t.mask(h)) for h in ("fit", "held-out", None))
            c = cs.counts()
            detail = (f"skill fit {fit_:.3f}, held-out {held:.3f}, all {total:.3f}; inside "
                      f"{c['inside']}/{c['cells']} ({c['sharp']} sharp, {c['wide']} wide)")
        else:
            got: dict[Half | None, tuple[int, int, float]] = {}
            every = check_claims(runs)  # once: the paired claims bootstrap
            claims = {k.claim.key: (float(k.value[0]), bool(k.holds[0])) for k in every}
            for half in (None, *HALVES):
                checks = [k for k in every if half is None or k.claim.half == half]
                got[half] = (sum(int(k.holds[0]) for k in checks), len(checks),
                             float(np.mean([k.margin[0] for k in checks])) if checks else 0.0)
            fit_ = got["fit"][0] + 0.25 * got["fit"][2]
            held = got["held-out"][0] + 0.25 * got["held-out"][2]
            detail = (f"claims fit {got['fit'][0]}/{got['fit'][1]}, held-out "
                      f"{got['held-out'][0]}/{got['held-out'][1]}, all "
                      f"{got[None][0]}/{got[None][1]}")
        if broken:
            # below every accepted candidate, and lower the further from the paper, so
            # that the search is led back towards what the paper says
            short = sum(self.anchors[k] - margins[k] for k in broken)
            return Score(REFUSED - short, held, detail,
                         refused="moves persona checks away from the paper: "
                                 + ", ".join(broken), claims=claims), margins
        return Score(fit_, held, detail, claims=claims), margins


# --------------------------------------------------------------------------- search


def suggest(trial: object, u: Unknown) -> Value:
    import optuna

    assert isinstance(trial, optuna.trial.BaseTrial)
    if u.choices:
        out: Value = trial.suggest_categorical(u.name, list(u.choices))
        return out
    assert u.range is not None
    if u.integer:
        return trial.suggest_int(u.name, int(u.range[0]), int(u.range[1]))
    return trial.suggest_float(u.name, u.range[0], u.range[1])


def _grid_points(u: Unknown) -> list[Value]:
    if u.choices:
        return list(u.choices)
    assert u.range is not None
    lo, hi = u.range
    if u.integer:
        return list(range(int(lo), int(hi) + 1))
    return [float(x) for x in np.round(np.linspace(lo, hi, SENSITIVITY_POINTS), 6)]


def fit_experiment(experiment: int, space: tuple[Unknown, ...], *, trials: int, seeds: int,
                   first_seed: int, executor: Executor, label: str,
                   quiet: bool = True) -> ExperimentFit:
    import optuna

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    ev0 = Evaluator(experiment, space, seeds, first_seed, executor, {})
    default, written = ev0.score({})  # no anchors: never refused
    ev = Evaluator(experiment, space, seeds, first_seed, executor,
                    floors(written))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
        sampler = optuna.samplers.TPESampler(seed=SAMPLER_SEED + experiment,
                                             multivariate=True,
                                             n_startup_trials=max(10, trials // 10))
    study = optuna.create_study(direction="maximize", sampler=sampler)
    done: list[Trial] = []
    points = [(u, v) for u in space for v in _grid_points(u)]
    with progress_bar(trials + len(points), f"fitting experiment {experiment}",
                      quiet=quiet) as advance:
        for _ in range(trials):
            trial = study.ask()
            values = {u.name: suggest(trial, u) for u in space}
            score, _ = ev.score(values)
            study.tell(trial, score.fit)
            done.append(Trial(values, score))
            advance(1)
        best = max(range(len(done)), key=lambda j: (done[j].score.fit, -j))
        sens = []
        for u, v in points:
            vals = {**done[best].values, u.name: v}
            sens.append((u.name, v, ev.score(vals)[0], v == done[best].values[u.name]))
            advance(1)
    return ExperimentFit(experiment=experiment, learner=EXPERIMENT_LEARNER[experiment],
                         space=space, trials=tuple(done), default=default, best=best,
                         sensitivity=tuple(sens), label=label)


# --------------------------------------------------------------------------- result


class FitFile(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """A fit's result as a file (``dalog fit --save``; ``dalog replicate --fit``)."""

    label: str
    seeds: int
    first_seed: int
    trials: int
    values: dict[str, Value]


@dataclass(frozen=True)
class FitResult:
    seeds: int
    first_seed: int
    experiments: tuple[ExperimentFit, ...]
    label: str = "the fit"

    def values(self) -> dict[str, Value]:
        """Every experiment's best values by unknown name."""
        out: dict[str, Value] = {}
        for e in self.experiments:
            out.update(e.best_values())
        return out

    def learner_params(self) -> dict[str, dict[str, ParamValue]]:
        return {e.learner: params_from_mapping(e.learner, {
            u.param: e.best_values()[u.name] for u in e.space if u.kind == "learner"})
            .to_dict() for e in self.experiments}

    def to_file(self) -> FitFile:
        trials = self.experiments[0].trials if self.experiments else ()
        return FitFile(label=self.label, seeds=self.seeds, first_seed=self.first_seed,
                       trials=len(trials), values=self.values())

    def markdown(self, heading: str = "##") -> str:
        h3 = heading + "#"
        out = [f"{heading} Fit of what the paper does not report ({self.label})\n",
               f"Seeds {self.first_seed}..{self.first_seed + self.seeds - 1} per participant "
               "and candidate; optuna TPE (seeded). Fit half: odd-numbered participants "
               "(Table II) and every other claim in the paper's order (Experiment 2); the "
               "held-out half is only reported. A candidate that moves a persona check "
               "further from the paper than the written personas is refused.\n"]
        for e in self.experiments:
            what = ("CRPS skill of Table II, fit half" if e.experiment == 1
                    else "claims of the fit half that hold + mean margin / 4")
            refused = sum(1 for t in e.trials if t.score.refused)
            out.append(f"{h3} Experiment {e.experiment} ({e.learner} learner): {what}\n")
            out.append(f"{len(e.trials)} trials over {len(e.space)} unknowns ({refused} "
                       "refused).\n")
            out.append(f"- personas as written, default learner: {e.default}\n"
                       f"- best (trial {e.best + 1}): {e.best_score()}\n")
            rows = ["| unknown | kind | range | best | edge |", "|---|---|---|---|---|"]
            edges = {n: side for n, _, side in e.edges()}
            for u in e.space:
                rng = (", ".join(u.choices) if u.choices else
                       f"[{u.range[0]:g}, {u.range[1]:g}]" if u.range else "")
                v = e.best_values()[u.name]
                shown = f"{v:.3g}" if isinstance(v, float) else str(v)
                rows.append(f"| {u.name} | {u.kind}{'' if not u.param else ': ' + u.param} | "
                            f"{rng} | {shown} | {edges.get(u.name, '')} |")
            out.append("\n".join(rows) + "\n")
            if edges:
                out.append("On the edge of its range: " + ", ".join(
                    f"{n} ({side})" for n, side in edges.items()) + " (docs/MODEL.md says "
                    "why each range ends where it does).\n")
            out.append("Sensitivity (each unknown alone, the others at the best):\n")
            rows = ["| unknown | value | fit | held-out | scores |", "|---|---|---:|---:|---|"]
            for name, value, sc, mark in e.sensitivity:
                v = f"{value:g}" if isinstance(value, float) else str(value)
                fit_ = "refused" if sc.refused else f"{sc.fit:.3f}"
                rows.append(f"| {name} | {'**' + v + '**' if mark else v} | {fit_} | "
                            f"{sc.held_out:.3f} | {sc} |")
            out.append("\n".join(rows) + "\n")
        return "\n".join(out)


def plan(experiments: Sequence[int], unknowns: Unknowns, trials: int, seeds: int,
         first_seed: int, free_alpha_tau: bool) -> dict[int, tuple[Unknown, ...]]:
    """Every experiment's space, validated with all bounds, before any work."""
    check_seeds(seeds, first_seed)
    if not experiments:
        raise ParameterError("no experiment to fit")
    if not 1 <= trials <= MAX_TRIALS:
        raise ParameterError(f"--trials must be in [1, {MAX_TRIALS:,}], got {trials}")
    out: dict[int, tuple[Unknown, ...]] = {}
    for e in experiments:
        if e not in EXPERIMENT_LEARNER:
            raise ParameterError(f"unknown experiment {e} (experiments: 1, 2)")
        out[e] = space_of(unknowns, e, free_alpha_tau)
        turns = sum(p.turns for p in builtin_personas().values() if p.experiment == e)
        sens = sum(len(_grid_points(u)) for u in out[e])
        work = (trials + sens + 1) * seeds * turns
        if work > MAX_WORK:
            raise ParameterError(f"experiment {e}: {trials + sens + 1:,} candidates x "
                                 f"{seeds:,} seeds x {turns:,} turns is {work:,} "
                                 f"session-turns, above the limit of {MAX_WORK:,}")
    return out


def fit(*, experiments: Sequence[int] = (1, 2), unknowns: str | Path | None = None,
        trials: int = DEFAULT_TRIALS, seeds: int = DEFAULT_SEEDS,
        first_seed: int = DEFAULT_FIRST_SEED, free_alpha_tau: bool = False,
        jobs: int | None = None, cluster: str | None = None, quiet: bool = True,
        executor: Executor | None = None) -> FitResult:
    """Search every experiment in ``experiments`` (see the module doc)."""
    table = load_unknowns(unknowns)
    spaces = plan(experiments, table, trials, seeds, first_seed, free_alpha_tau)
    label = ("alpha and tau free within 20 %" if free_alpha_tau
             else "alpha 0.1 and tau 0.16 as in the paper")
    own = executor is None
    ex = make_executor(jobs, cluster) if executor is None else executor
    try:
        results = tuple(fit_experiment(e, spaces[e], trials=trials, seeds=seeds,
                                       first_seed=first_seed, executor=ex, label=label,
                                       quiet=quiet) for e in experiments)
    finally:
        if own:
            ex.close()
    return FitResult(seeds=seeds, first_seed=first_seed, experiments=results, label=label)


def read_fit(path: str | Path, unknowns: Unknowns | None = None) -> tuple[
        FitFile, dict[Unknown, Value]]:
    """A saved fit and its values resolved against the unknowns (one-line errors)."""
    p = Path(path)
    raw = read_input(p, "fit", ParameterError)
    try:
        ff = msgspec.json.decode(raw, type=FitFile)
    except (msgspec.ValidationError, msgspec.DecodeError) as exc:
        raise ParameterError(f"{p}: not a fit file: {exc}") from None
    return ff, resolve_values(ff.values, unknowns, str(p))


def resolve_values(values: Mapping[str, Value], unknowns: Unknowns | None = None,
                   where: str = "<fit>") -> dict[Unknown, Value]:
    """Values by unknown name -> by declared unknown (alpha and tau of the labelled fit
    included), each checked against its range or choices."""
    table = unknowns or load_unknowns()
    by = {**table.by_name(), **{u.name: u for e in (1, 2) for u in _alpha_tau(e)}}
    out: dict[Unknown, Value] = {}
    for name, v in values.items():
        if name not in by:
            raise ParameterError(f"{where}: field 'values.{name}' names no declared unknown")
        u = by[name]
        if u.choices and v not in u.choices:
            raise ParameterError(f"{where}: field 'values.{name}' is {v!r}, not one of "
                                 f"{', '.join(u.choices)}")
        if u.range is not None and (isinstance(v, str) or not (
                math.isfinite(v) and u.range[0] <= v <= u.range[1])):
            raise ParameterError(f"{where}: field 'values.{name}' is {v!r}, outside "
                                 f"[{u.range[0]:g}, {u.range[1]:g}]")
        out[u] = v
    return out
