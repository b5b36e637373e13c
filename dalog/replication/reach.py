"""How far a claim can be reached at all: a search aimed at one claim alone.

The fit (:mod:`dalog.replication.fit`) chooses one setting for a whole half; a claim it
does not reproduce may still be reachable on its own. :func:`reach` searches, for each
claim (or group of claims searched together, on the smallest of their margins), the
unknowns that touch it (the learner's, and the persona unknowns of the
participants it names) for the largest margin of that claim alone, with the fit's rule
that no candidate may move a binding persona check further from the paper than the
personas as written (it simulates every participant, so that the checks spanning groups
are evaluated; :func:`confirm` simulates only the claim's participants).

This is a report of what the declared ranges allow, not a fit: it uses every claim, the
held-out ones included, and nothing it finds is used to choose a default, a range or the
fit (docs/MODEL.md, "Fitting"). A claim that no candidate reaches is **out of reach within
the declared ranges** (as far as ``trials`` candidates of a seeded TPE search show), with
the best value reached. :func:`confirm` simulates each best setting again on other seeds
(the replication's), since the best of many candidates on one set of seeds is optimistic.
"""

from __future__ import annotations

import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from typing import Final

from dalog.replication.claims import Claim
from dalog.replication.fit import F64, Evaluator, floors, suggest
from dalog.replication.replicate import check_claims
from dalog.run.parallel import Executor
from dalog.teachers.unknowns import Unknown, Value

DEFAULT_TRIALS: Final = 80
SAMPLER_SEED: Final = 37


@dataclass(frozen=True)
class Reach:
    """The best a search aimed at ``claims`` (one claim, or several together: the
    smallest of their margins) found, and the same setting on fresh seeds."""

    claims: tuple[Claim, ...]
    trials: int
    stats: tuple[float, ...]
    holds: bool
    values: dict[str, Value]
    refused: int
    #: The setting re-simulated on other seeds (:func:`confirm`): statistics, all hold.
    fresh: tuple[tuple[float, ...], bool] | None = None
    fresh_seeds: str = ""

    @property
    def confirmed(self) -> bool:
        """Reached, and (when re-simulated) holding again on the other seeds."""
        return self.holds and (self.fresh is None or self.fresh[1])

    @property
    def key(self) -> str:
        return " + ".join(c.key for c in self.claims)

    def line(self) -> str:
        got = ", ".join(f"{v:.3g} ({c.rule})" for v, c in zip(self.stats, self.claims,
                                                              strict=True))
        text = (f"{self.key}: best {got} {'reached' if self.holds else 'not reached'} in "
                f"{self.trials} candidates aimed at it ({self.refused} refused)")
        if self.fresh is not None:
            again = ", ".join(f"{v:.3g}" for v in self.fresh[0])
            text += (f"; the same setting on {self.fresh_seeds}: {again}, "
                     f"{'holds' if self.fresh[1] else 'does not hold'}")
        return text


def space_for(claims: Sequence[Claim], space: Sequence[Unknown]) -> tuple[Unknown, ...]:
    """The unknowns that can move ``claims``: the learner's and their participants'."""
    names = {n for c in claims for n in c.participants}
    return tuple(u for u in space if u.kind == "learner" or set(u.personas) & names)


def _participants(claims: Sequence[Claim]) -> tuple[str, ...]:
    return tuple(dict.fromkeys(n for c in claims for n in c.participants))


def _checks(runs: Mapping[str, Mapping[str, F64]], claims: Sequence[Claim]
            ) -> tuple[float, tuple[float, ...], bool]:
    keys = [c.key for c in claims]
    by = {c.claim.key: c for c in check_claims(runs)}
    got = [by[k] for k in keys]
    return (min(float(c.margin[0]) for c in got), tuple(float(c.value[0]) for c in got),
            all(bool(c.holds[0]) for c in got))


def reach(groups: Sequence[Sequence[Claim]], space: Sequence[Unknown], *,
          trials: int = DEFAULT_TRIALS, seeds: int, first_seed: int,
          executor: Executor) -> list[Reach]:
    """For each group of claims (of Experiment 2), the best smallest margin a seeded TPE
    search over :func:`space_for` reaches."""
    import optuna

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    out = []
    for k, group in enumerate(groups):
        claims = tuple(group)
        sub = space_for(claims, space)
        # every participant: a persona check may span groups (tightening-not-others)
        base = Evaluator(2, sub, seeds, first_seed, executor, {})
        _, written = base.broken(base.runs({}))
        ev = Evaluator(2, sub, seeds, first_seed, executor,
                       floors(written))
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
            sampler = optuna.samplers.TPESampler(seed=SAMPLER_SEED + k, multivariate=True,
                                                 n_startup_trials=max(10, trials // 5))
        study = optuna.create_study(direction="maximize", sampler=sampler)
        best: tuple[float, tuple[float, ...], bool, dict[str, Value]] | None = None
        refused = 0
        for _ in range(trials):
            trial = study.ask()
            values = {u.name: suggest(trial, u) for u in sub}
            runs = ev.runs(values)
            broken, _ = ev.broken(runs)
            if broken:
                refused += 1
                study.tell(trial, -2.0)
                continue
            margin, stats, holds = _checks(runs, claims)
            study.tell(trial, margin)
            if best is None or margin > best[0]:
                best = (margin, stats, holds, values)
        if best is None:
            out.append(Reach(claims, trials, tuple(float("nan") for _ in claims), False, {},
                             refused))
        else:
            out.append(Reach(claims, trials, best[1], best[2], best[3], refused))
    return out


def confirm(found: Sequence[Reach], space: Sequence[Unknown], *, seeds: int,
            first_seed: int, executor: Executor) -> list[Reach]:
    """Each search's best setting simulated again on other seeds: the best of many
    candidates on the search's seeds is an optimistic estimate; this one is not."""
    out = []
    for r in found:
        if not r.values:
            out.append(r)
            continue
        ev = Evaluator(2, space_for(r.claims, space), seeds, first_seed, executor, {},
                       _participants(r.claims))
        _, stats, holds = _checks(ev.runs(r.values), r.claims)
        out.append(replace(r, fresh=(stats, holds),
                           fresh_seeds=f"seeds {first_seed}..{first_seed + seeds - 1}"))
    return out
