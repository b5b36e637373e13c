"""Table I of the paper: utterances per participant (Yes/No-utterances per particle).

Reproduces Table I ("Number of utterances by each participant"): per session, the answered
turns and the Yes- and No-utterances with each particle (labels after operator
corrections), with the session's duration group (short < 30 turns, long >= 90; the
paper's Experiment 1 split, short < 55 and long > 99, with ``--short 55 --long 99``).

Run: ``.venv/bin/python analysis/table1.py [FOLDER] [-o OUT.md] [--short N] [--long N]``
(FOLDER: recordings, default ``recordings/``).
"""

from __future__ import annotations

import polars as pl
from _common import emit, load, parser, run

from dalog import analysis as an


def build(tables: dict[str, pl.DataFrame], *, short: int = an.DEFAULT_SHORT_BELOW,
          long: int = an.DEFAULT_LONG_FROM) -> str:
    t = an.with_turns(tables)
    table = an.utterance_table(t).join(
        an.durations(t, short_below=short, long_from=long).select("file", "group"),
        on="file")
    groups = table.group_by("group").agg(pl.len().alias("sessions"),
                                         pl.col("turns").mean().alias("mean turns"))
    return ("## Table I: utterances per session\n\n" + an.to_markdown(table, digits=1)
            + f"\nDuration groups (short < {short} <= middle < {long} <= long):\n\n"
            + an.to_markdown(groups.sort("group"), digits=1))


def main() -> None:
    ap = parser(__doc__)
    ap.add_argument("--short", type=int, default=an.DEFAULT_SHORT_BELOW)
    ap.add_argument("--long", type=int, default=an.DEFAULT_LONG_FROM)
    args = ap.parse_args()
    emit(build(load(args.folder), short=args.short, long=args.long), args.out)


if __name__ == "__main__":
    run(main)
