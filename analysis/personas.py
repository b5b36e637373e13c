"""The tightening ablation: does tightening of evaluation speed up ka learning?

The paper (Sec. III-D-3, Figs. 9-10) suggests that S1 learned ka sooner than S9 and S12
because S1 tightened the evaluation. The ablation keeps everything of S1's persona but
the tightening, on the same seeds (paired), with a common horizon of ``--turns`` turns
(every persona's counts scaled to it), the stepwise learner at its defaults:

* ``tightening``: S1 (lenient rewards, four situations tightened after three + each);
* ``documented tightening only``: S1 with only the tightening Sec. III-C documents (a
  Yes-question answered with no motion and nee); the other three are guesses, two of them
  punish a nod because of its nee;
* ``never tightened``: S1 with no tightening (lenient throughout);
* ``tightened from the start``: S1 with every tightening at 0 (its final criterion from
  the first turn);
* ``patient``: S9 (strict from the start, never tightened).

Per condition, over ``--seeds`` seeds: the fraction that reached the ka criterion
(ka_score = min(P(nod | Yes-state), P(shake | No-state)) above 0.9 from some turn to the
end) within the horizon, the Kaplan-Meier median turn (sessions that never reach it are
censored at the horizon, not dropped), the restricted mean turn to criterion (censored at
the horizon) and the median ka_score at turns 68 and 94 with its 5-95 % interval. Then
the paired differences of :data:`PAIRS` with 90 % paired-bootstrap intervals (over seeds).

Run: ``.venv/bin/python analysis/personas.py [-o OUT.md] [--seeds N] [--turns T]``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import msgspec
import numpy as np
from _common import emit, run

from dalog.analysis import stats
from dalog.replication.measures import CHECKPOINTS, measures
from dalog.teachers import Persona, load_persona
from dalog.teachers.batch import simulate_batch

F64 = np.ndarray


#: The comparisons printed: each tightening variant against never tightened, and S1
#: against S9 (the paper's contrast).
PAIRS = (("tightening", "never tightened"), ("documented tightening only", "never tightened"),
         ("tightened from the start", "never tightened"), ("tightening", "patient"),
         ("documented tightening only", "patient"))


def conditions(turns: int) -> dict[str, Persona]:
    s1 = load_persona("S1", {"turns": turns})
    return {
        "tightening": s1,
        "documented tightening only": msgspec.structs.replace(
            s1, tightenings=s1.tightenings[:1]),
        "never tightened": msgspec.structs.replace(s1, tightenings=()),
        "tightened from the start": msgspec.structs.replace(s1, tightenings=tuple(
            msgspec.structs.replace(t, after=0) for t in s1.tightenings)),
        "patient": load_persona("S9", {"turns": turns}),
    }


def simulate_all(seeds: int, turns: int) -> dict[str, dict[str, F64]]:
    """Per condition: ka criterion turns and ka_score at 68 / 94 (one value per seed)."""
    out: dict[str, dict[str, F64]] = {}
    for name, persona in conditions(turns).items():
        res = simulate_batch(persona, "stepwise", seeds=np.arange(seeds),
                             checkpoints=CHECKPOINTS, criteria=True)
        m = measures(res)
        out[name] = {"criterion": res.arrays["criterion"][0, :, 0, 2],
                     "ka@68": m["ka@68"][0], "ka@94": m["ka@94"][0]}
    return out


def _km(t: F64, horizon: int) -> str:
    rows = stats.censored_rows(t, horizon)
    median = stats.km_median(rows[:, 0], rows[:, 1] > 0)
    return f">{horizon} (not reached by half)" if median is None else f"{median:.0f}"


def build_from(sims: dict[str, dict[str, F64]], *, turns: int) -> str:
    n = len(next(iter(sims.values()))["criterion"])
    lines = [f"## Tightening ablation: ka learning of the stepwise learner, {n} seeds "
             f"(paired), {turns} turns\n",
             "ka criterion: ka_score above 0.9 from some turn to the end. Sessions that "
             "never reach it are censored at the horizon.\n",
             "| condition | seeds | reached | KM median turn | restricted mean turn | "
             "ka_score@68 median [5 %, 95 %] | ka_score@94 median [5 %, 95 %] |",
             "|---|---:|---:|---:|---:|---:|---:|"]
    for name, s in sims.items():
        rows = stats.censored_rows(s["criterion"], turns)
        lines.append(
            f"| {name} | {n} | {stats.reached_of_rows(rows):.2f} | {_km(s['criterion'], turns)} "
            f"| {stats.rmst_of_rows(turns)(rows):.1f} | {stats.interval(s['ka@68'])} | "
            f"{stats.interval(s['ka@94'])} |")
    lines += ["", "Paired differences (first - second) with 90 % paired-bootstrap "
              "intervals over seeds (an interval that excludes 0 is a difference):\n",
              "| first | second | reached | restricted mean turn | mean ka_score@68 | "
              "mean ka_score@94 |", "|---|---|---:|---:|---:|---:|"]
    for first, second in PAIRS:
        x, y = sims[first], sims[second]
        a, b = (stats.censored_rows(z["criterion"], turns) for z in (x, y))
        cells = [stats.paired_bootstrap(a, b, stats.reached_of_rows),
                 stats.paired_bootstrap(a, b, stats.rmst_of_rows(turns)),
                 stats.paired_bootstrap(x["ka@68"], y["ka@68"]),
                 stats.paired_bootstrap(x["ka@94"], y["ka@94"])]
        lines.append(f"| {first} | {second} | " + " | ".join(str(c) for c in cells) + " |")
    return "\n".join(lines) + "\n"


def main() -> None:
    ap = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    ap.add_argument("-o", "--out", type=Path, default=None)
    ap.add_argument("--seeds", type=int, default=200)
    ap.add_argument("--turns", type=int, default=150)
    args = ap.parse_args()
    emit(build_from(simulate_all(args.seeds, args.turns), turns=args.turns), args.out)


if __name__ == "__main__":
    run(main)
