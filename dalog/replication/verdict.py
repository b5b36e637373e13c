"""The answer to the question a researcher brings: what the model reproduces, what only
under a teacher behaviour the paper does not report, and what under no setting in the
declared ranges; and what a follow-up experiment would have to record to decide.

Pure: from the replication under the personas as written, the replication under a fit's
values (same seeds), and the fit itself (:mod:`dalog.replication.fit`).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from dalog.replication.fit import ExperimentFit, FitResult
from dalog.replication.reach import Reach
from dalog.replication.replicate import Replication
from dalog.teachers.unknowns import Unknown

#: What a session would have to record to pin each kind of unknown down.
RECORD: Mapping[str, str] = {
    "reward": "every reward with the response it judged, so the rule (and any change of "
              "it) can be read off instead of guessed",
    "ka_share": "the particle of every utterance (the paper gives no particle counts for "
                "Experiment 2)",
    "ka_no_share": "the label (Yes or No) of every utterance with ka",
    "tightening_targets": "each situation rewarded + and later - (the paper describes one "
                          "of S1's four)",
    "tightening_after": "the turn of every tightening, with the + given before it",
    "early_no_weight": "the turn of every No-utterance",
    "early_until": "the turn of every No-utterance",
    "learner": "nothing about the teacher: the robot's own parameters (dalog records them "
               "in every session)",
}


def _claims(rep: Replication) -> dict[str, tuple[float, bool]]:
    return {c.claim.key: (float(c.value[0]), bool(c.holds[0]))
            for c in rep.claims.get(None, [])}


def _fmt(v: object) -> str:
    return f"{v:.3g}" if isinstance(v, float) else str(v)


def _behaviour(e: ExperimentFit, names: tuple[str, ...]) -> str:
    best = e.best_values()
    parts = [f"{u.name} = {_fmt(best[u.name])}" for u in e.space
             if u.kind != "learner" and set(u.personas) & set(names)]
    learner = [f"{u.param} = {_fmt(best[u.name])}" for u in e.space if u.kind == "learner"]
    return "; ".join(parts) + (" (learner: " + ", ".join(learner) + ")" if learner else "")


def _best_reached(e: ExperimentFit, key: str, lo: float, hi: float) -> tuple[float, int]:
    """The statistic closest to the claim's rule over the candidates that were not
    refused (and its trial, 1-based)."""
    best, where, gap = float("nan"), 0, np.inf
    for i, t in enumerate(e.trials):
        if t.score.refused or key not in t.score.claims:
            continue
        v = t.score.claims[key][0]
        d = max(lo - v, v - hi, 0.0) if np.isfinite(v) else np.inf
        if d < gap:
            best, where, gap = v, i + 1, d
    return best, where


def summary_table(written: Replication, fitted: Replication) -> str:
    rows = ["| | personas as written | under the fit |", "|---|---|---|"]
    if written.table is not None and fitted.table is not None:
        for key, name in (("all", "Table II CRPS skill [90 % CI]"), ("fit", "  fit half"),
                          ("held-out", "  held-out half")):
            rows.append(f"| {name} | {written.skills[key]} | {fitted.skills[key]} |")
        a, b = written.counts(), fitted.counts()
        for k in ("sharp", "inside", "wide"):
            rows.append(f"| Table II {k} hits | {a[k]}/{a['cells']} | {b[k]}/{b['cells']} |")
    s, f = written.scores(), fitted.scores()
    for key in ("claims (fit)", "claims (held-out)", "claims"):
        if key in s and key in f:
            label = {"claims": "Experiment 2 claims, all"}.get(key, f"Experiment 2 {key}")
            rows.append(f"| {label} | {s[key][0]}/{s[key][1]} | {f[key][0]}/{f[key][1]} |")
    return "\n".join(rows) + "\n"


def verdict(written: Replication, fitted: Replication, fit: FitResult,
            heading: str = "###", reaches: Sequence[Reach] = ()) -> str:
    """The three lists and the follow-up section (markdown). ``reaches``: searches aimed
    at single claims (:mod:`dalog.replication.reach`) for those neither as written nor the
    fit reproduce."""
    e2 = next((e for e in fit.experiments if e.experiment == 2), None)
    a, b = _claims(written), _claims(fitted)
    claims = {c.claim.key: c.claim for c in written.claims.get(None, [])}
    out = [f"{heading} The answer: what the model reproduces, and under which teacher\n",
           summary_table(written, fitted)]
    as_written = [k for k in a if a[k][1]]
    lost = [k for k in as_written if k in b and not b[k][1]]
    only_fit = [k for k in a if not a[k][1] and k in b and b[k][1]]
    never: list[str] = []
    elsewhere: list[str] = []
    if e2 is not None:
        for k in a:
            if a[k][1] or (k in b and b[k][1]):
                continue
            held_somewhere = any(t.score.claims.get(k, (0.0, False))[1]
                                 for t in e2.trials if not t.score.refused)
            (elsewhere if held_somewhere else never).append(k)
    out.append("**1. Reproduced with the personas as written** (the paper's reported "
               f"teacher behaviour and dalog's documented guesses), {len(as_written)}: "
               + (", ".join(as_written) or "none")
               + (f". Of these, lost under the fit: {', '.join(lost)}." if lost else ".")
               + "\n")
    lines = [f"**2. Reproduced only under a teacher behaviour the paper does not report**, "
             f"{len(only_fit)}:"]
    for k in only_fit:
        c = claims[k]
        lines.append(f"- {k} ({c.source}; {_fmt(a[k][0])} as written, {_fmt(b[k][0])} "
                     f"under the fit): "
                     + (_behaviour(e2, c.participants) if e2 is not None else ""))
    if not only_fit:
        lines.append("- none")
    out.append("\n".join(lines) + "\n")
    aimed = {r.claims[0].key: r for r in reaches if len(r.claims) == 1}
    joint = [r for r in reaches if len(r.claims) > 1]
    alone = [k for k in (*never, *elsewhere) if k in aimed and aimed[k].confirmed]
    out_of_reach = [k for k in (*never, *elsewhere) if k not in alone]
    if alone:
        lines = [f"**2b. Reproducible alone, not together with the fit's other claims**, "
                 f"{len(alone)} (a search aimed at the claim alone found a setting, and it "
                 "holds again on the replication's seeds):"]
        for k in alone:
            r = aimed[k]
            lines.append(f"- {r.line()}; with "
                         + ", ".join(f"{n} = {_fmt(v)}" for n, v in r.values.items()))
        out.append("\n".join(lines) + "\n")
    lines = [f"**3. Not reproduced under any setting tried in the declared ranges** (or "
             f"reached only on the search's own seeds), {len(out_of_reach)}:"]
    for k in out_of_reach:
        c = claims[k]
        if k in aimed:
            r = aimed[k]
            lines.append(f"- {k}: {c.measure}; as written {_fmt(a[k][0])}, under the fit "
                         f"{_fmt(b[k][0])}; a search aimed at it alone: {r.line()}")
        else:
            best, trial = _best_reached(e2, k, c.lo, c.hi) if e2 is not None else (np.nan, 0)
            lines.append(f"- {k}: {c.measure} {c.rule}; as written {_fmt(a[k][0])}, under "
                         f"the fit {_fmt(b[k][0])}, best reached by a fit candidate "
                         f"{_fmt(best)}" + (f" (trial {trial})" if trial else ""))
    if not out_of_reach:
        lines.append("- none")
    out.append("\n".join(lines) + "\n")
    if joint:
        lines = ["**Searched together** (one setting for all of them, on the smallest of "
                 "their margins):"]
        for r in joint:
            lines.append(f"- {r.line()}; with " + ", ".join(
                f"{n} = {_fmt(v)}" for n, v in r.values.items()))
        out.append("\n".join(lines) + "\n")
    out.append(follow_up(fit, heading))
    return "\n".join(out)


def follow_up(fit: FitResult, heading: str = "###") -> str:
    """The persona unknowns ranked by how much the fit score moves across their range
    (the sensitivity table), with what a session would have to record to pin each."""
    rows = []
    for e in fit.experiments:
        spread: dict[str, list[float]] = {}
        for name, _, sc, _ in e.sensitivity:
            if not sc.refused:
                spread.setdefault(name, []).append(sc.fit)
        by = {u.name: u for u in e.space}
        for name, vals in spread.items():
            u: Unknown = by[name]
            if u.kind != "learner" and len(vals) > 1:
                rows.append((max(vals) - min(vals), e.experiment, u))
    rows.sort(key=lambda r: (r[1], -r[0], r[2].name))
    lines = [f"{heading} What a follow-up experiment would have to record\n",
             "The teacher behaviours the fit had to infer, by how far the fit-half score moves "
             "across each one's range with the others at the best (the sensitivity tables): "
             "the larger, the more a recording of it would decide between fitted "
             "behaviours (Experiment 1: skill; Experiment 2: claims held).\n",
             "| unknown | score spread | what to record |", "|---|---:|---|"]
    for size, _, u in rows:
        lines.append(f"| {u.name} | {size:.3f} | {RECORD[u.kind]} |")
    return "\n".join(lines) + "\n"


def missing(written: Replication, fitted: Replication) -> list[str]:
    """The claims that hold neither with the personas as written nor under the fit."""
    a, b = _claims(written), _claims(fitted)
    return [k for k in a if not a[k][1] and not b.get(k, (0.0, False))[1]]
