"""Fig. 3 of the paper: stepwise change of the No-utterance frequency (scaffolding).

Reproduces the data of Fig. 3: per session and particle, the cumulative difference of
Yes- and No-utterances (+1 per Yes-, -1 per No-utterance, at the turn of each utterance
with that particle, with its reward), the stages of the No-ratio found by exact penalised
change-point segmentation (``dalog.analysis.stages``; ``--min-segment``, ``--penalty``),
and, for the switching learner, the probability of 'recall & comparison' for that particle
at the end of each stage (the green line of Fig. 3). The full series are written as csv
with ``--data DIR`` (``fig3_walk.csv``, ``fig3_recall.csv``).

Run: ``.venv/bin/python analysis/fig3.py [FOLDER] [-o OUT.md] [--data DIR]
[--min-segment N] [--penalty X]`` (FOLDER: recordings, default ``recordings/``).
"""

from __future__ import annotations

from pathlib import Path

import polars as pl
from _common import emit, load, parser, run

from dalog import analysis as an


def build(tables: dict[str, pl.DataFrame], *, data: Path | None = None,
          min_segment: int = an.DEFAULT_MIN_SEGMENT, penalty: float | None = None) -> str:
    t = an.with_turns(tables)
    walk = an.yes_no_walk(t)
    st = an.stages(t, min_segment=min_segment, penalty=penalty)
    recall = (an.curves(t, blocks=["process"])
              .filter(pl.col("action") == "recall")
              .select("file", pl.col("state").alias("particle"), "turn",
                      pl.col("p").alias("p_recall"))
              .sort("file", "particle", "turn"))
    # A snapshot of every block follows every answered turn, so the stage's last turn
    # has one.
    with_recall = st.join(recall.rename({"turn": "end_turn"}),
                          on=["file", "particle", "end_turn"], how="left")
    if data is not None:
        data.mkdir(parents=True, exist_ok=True)
        walk.write_csv(data / "fig3_walk.csv")
        recall.write_csv(data / "fig3_recall.csv")
    changed = with_recall.group_by("file", "particle").agg(pl.len().alias("stages")).filter(
        pl.col("stages") > 1).height
    return ("## Fig. 3: stages of the No-ratio per particle\n\n"
            f"{changed} (session, particle) series change their No-ratio in stages "
            f"(min segment {min_segment}, penalty "
            f"{'1.5 ln n' if penalty is None else penalty}). `p_recall`: switching "
            "learner's P(recall & comparison | particle) at the end of the stage.\n\n"
            + an.to_markdown(with_recall))


def main() -> None:
    ap = parser(__doc__)
    ap.add_argument("--data", type=Path, default=None, help="write the series as csv here")
    ap.add_argument("--min-segment", type=int, default=an.DEFAULT_MIN_SEGMENT)
    ap.add_argument("--penalty", type=float, default=None)
    args = ap.parse_args()
    emit(build(load(args.folder), data=args.data, min_segment=args.min_segment,
               penalty=args.penalty), args.out)


if __name__ == "__main__":
    run(main)
