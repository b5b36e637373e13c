"""Table II of the paper: the selection probability of each learner's key actions.

Reproduces Table II ("Results of DA learning by each participant"): per session, the
probability of the key actions at the end of the session (switching: memorize and no
speech for yo, recall and nee for ne, recall and no speech for ka; stepwise: nod, shake,
none and nee for every motion/speech state, split states included), or after turn
``--at-turn N`` (e.g. 68, where the paper compares S12, S1 and S9). One table per learner.

Run: ``.venv/bin/python analysis/table2.py [FOLDER] [-o OUT.md] [--at-turn N]``
(FOLDER: recordings, default ``recordings/``).
"""

from __future__ import annotations

import polars as pl
from _common import emit, load, parser, run

from dalog import analysis as an


def build(tables: dict[str, pl.DataFrame], *, at_turn: int | None = None) -> str:
    t = an.with_turns(tables)
    when = "at the end of each session" if at_turn is None else f"after turn {at_turn}"
    parts = [f"## Table II: key action probabilities {when}\n"]
    for learner in an.sessions(t)["learner"].unique(maintain_order=True).sort().to_list():
        sub = an.of_learner(t, learner)
        wide = an.outcome_table(sub, at_turn=at_turn)
        layout = "one row per session"
        if wide.width > 12:  # the stepwise learner's split states: one row per state
            wide = an.outcome_table(sub, at_turn=at_turn, by_state=True)
            layout = "one row per session and state"
        parts.append(f"\n### {learner} ({layout})\n\n" + an.to_markdown(wide))
    return "".join(parts)


def main() -> None:
    ap = parser(__doc__)
    ap.add_argument("--at-turn", type=int, default=None)
    args = ap.parse_args()
    emit(build(load(args.folder), at_turn=args.at_turn), args.out)


if __name__ == "__main__":
    run(main)
