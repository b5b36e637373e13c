"""How far a claim can be reached at all: a search aimed at one claim alone.

The fit (:mod:`dalog.replication.fit`) chooses one setting for a whole half; a claim it
does not reproduce may still be reachable on its own. :func:`reach` searches, for each
claim, the unknowns that touch it (the learner's, and the persona unknowns of the
participants it names) for the largest margin of that claim alone, with the fit's rule
that no candidate may move a persona check of those participants further from the paper
than the personas as written. It simulates only the claim's participants.

This is a report of what the declared ranges allow, not a fit: it uses every claim, the
held-out ones included, and nothing it finds is used to choose a default, a range or the
fit (docs/MODEL.md, "Fitting"). A claim that no candidate reaches is **out of reach within
the declared ranges** (as far as ``trials`` candidates of a seeded TPE search show), with
the best value reached.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Final

from dalog.replication.claims import Claim
from dalog.replication.fit import Evaluator, suggest
from dalog.replication.replicate import check_claims
from dalog.run.parallel import Executor
from dalog.teachers.unknowns import Unknown, Value

DEFAULT_TRIALS: Final = 80
SAMPLER_SEED: Final = 37


@dataclass(frozen=True)
class Reach:
    """The best a search aimed at ``claim`` found."""

    claim: Claim
    trials: int
    value: float
    holds: bool
    values: dict[str, Value]
    refused: int

    def line(self) -> str:
        return (f"{self.claim.key}: best {self.value:.3g} ({self.claim.rule}) "
                f"{'reached' if self.holds else 'not reached'} in {self.trials} candidates "
                f"aimed at it ({self.refused} refused)")


def space_for(claim: Claim, space: Sequence[Unknown]) -> tuple[Unknown, ...]:
    """The unknowns that can move ``claim``: the learner's and its participants'."""
    return tuple(u for u in space if u.kind == "learner"
                 or set(u.personas) & set(claim.participants))


def reach(claims: Sequence[Claim], space: Sequence[Unknown], *, trials: int = DEFAULT_TRIALS,
          seeds: int, first_seed: int, executor: Executor) -> list[Reach]:
    """For each claim (of Experiment 2), the best margin a seeded TPE search over
    :func:`space_for` reaches."""
    import optuna

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    out = []
    for k, claim in enumerate(claims):
        sub = space_for(claim, space)
        base = Evaluator(2, sub, seeds, first_seed, executor, {}, claim.participants)
        _, written = base.broken(base.runs({}))
        ev = Evaluator(2, sub, seeds, first_seed, executor,
                       {n: min(m, 0.0) for n, m in written.items()}, claim.participants)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
            sampler = optuna.samplers.TPESampler(seed=SAMPLER_SEED + k, multivariate=True,
                                                 n_startup_trials=max(10, trials // 5))
        study = optuna.create_study(direction="maximize", sampler=sampler)
        best: tuple[float, float, bool, dict[str, Value]] | None = None
        refused = 0
        for _ in range(trials):
            trial = study.ask()
            values = {u.name: suggest(trial, u) for u in sub}
            runs = ev.runs(values)
            broken, _ = ev.broken(runs)
            (check,) = [c for c in check_claims(runs) if c.claim.key == claim.key]
            margin = float(check.margin[0])
            if broken:
                refused += 1
                study.tell(trial, -2.0)
                continue
            study.tell(trial, margin)
            if best is None or margin > best[0]:
                best = (margin, float(check.value[0]), bool(check.holds[0]), values)
        if best is None:
            out.append(Reach(claim, trials, float("nan"), False, {}, refused))
        else:
            out.append(Reach(claim, trials, best[1], best[2], best[3], refused))
    return out
