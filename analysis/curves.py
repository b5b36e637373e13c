"""Figs. 8-10 of the paper: learning curves of nod and shake for ka (stepwise learner).

Reproduces the data of Figs. 8-10 ("Transition of the probability of action selection"):
for every stepwise session, P(nod) and P(shake) of the motion block by turn for the state
``ka`` before its split and ``ka_yes``/``ka_no`` after it, written as csv with ``--data
DIR`` (``curves_ka.csv``). The markdown summary gives per session the split turn of ka,
the tightenings of evaluation, the turn from which P(nod | ka_yes) and P(shake | ka_no)
stay above ``--threshold`` (0.9), and both probabilities after turn ``--at-turn`` (68,
where the paper compares S12, S1 and S9) and at the end.

Run: ``.venv/bin/python analysis/curves.py [FOLDER] [-o OUT.md] [--data DIR]
[--at-turn N] [--threshold P]`` (FOLDER: recordings, default ``recordings/``).
"""

from __future__ import annotations

from pathlib import Path

import polars as pl
from _common import emit, load, parser, run

from dalog import analysis as an


def ka_summary(tables: dict[str, pl.DataFrame] | dict[str, pl.DataFrame | pl.LazyFrame], *,
               at_turn: int = 68, threshold: float = an.DEFAULT_THRESHOLD) -> pl.DataFrame:
    """Per stepwise session: ka split turn, tightenings, criterion and probabilities."""
    t = an.with_turns(tables)
    keys = an.sessions(t).filter(pl.col("learner") == "stepwise")
    crit = an.turns_to_criterion(t, threshold=threshold).filter(
        (pl.col("block") == "motion") & pl.col("state").is_in(["ka_yes", "ka_no"]))
    crit_w = crit.pivot(on="state", index="file", values="criterion_turn")
    crit_w = crit_w.rename({c: f"crit_{c}" for c in crit_w.columns if c != "file"})
    splits = t.get("state_split")
    split = (pl.DataFrame(schema={"file": pl.String, "split_ka": pl.Int64}) if splits is None
             else splits.lazy().filter((pl.col("block") == "motion")
                                       & (pl.col("parent") == "ka"))
             .select("file", pl.col("turn").alias("split_ka")).collect())
    tight = an.tightening(t).group_by("file").agg(pl.len().alias("tightenings"))
    out = (keys.join(an.durations(t).select("file", "turns"), on="file", how="left")
           .join(split, on="file", how="left")
           .join(tight, on="file", how="left")
           .join(crit_w, on="file", how="left")
           .with_columns(pl.col("tightenings").fill_null(0)))
    for c in ("crit_ka_yes", "crit_ka_no"):
        if c not in out.columns:
            out = out.with_columns(pl.lit(None, dtype=pl.Int64).alias(c))
    out = out.with_columns(
        ka_learned=pl.when(pl.col("crit_ka_yes").is_not_null()
                           & pl.col("crit_ka_no").is_not_null())
        .then(pl.max_horizontal("crit_ka_yes", "crit_ka_no")))
    for label, turn in ((str(at_turn), at_turn), ("end", None)):
        o = an.outcomes(t, at_turn=turn).filter(
            (pl.col("block") == "motion")
            & (((pl.col("state") == "ka_yes") & (pl.col("action") == "nod"))
               | ((pl.col("state") == "ka_no") & (pl.col("action") == "shake"))))
        w = o.with_columns(c=pl.col("state") + "." + pl.col("action") + "@" + label)
        for c in (f"ka_yes.nod@{label}", f"ka_no.shake@{label}"):
            part = w.filter(pl.col("c") == c).select("file", pl.col("p").alias(c))
            out = out.join(part, on="file", how="left")
    return out.sort("participant", "file")


def build(tables: dict[str, pl.DataFrame], *, data: Path | None = None, at_turn: int = 68,
          threshold: float = an.DEFAULT_THRESHOLD) -> str:
    t = an.with_turns(tables)
    ka = (an.curves(t, blocks=["motion"])
          .filter(pl.col("state").is_in(["ka", "ka_yes", "ka_no"])
                  & pl.col("action").is_in(["nod", "shake"]))
          .sort("participant", "file", "state", "action", "turn"))
    if data is not None:
        data.mkdir(parents=True, exist_ok=True)
        ka.write_csv(data / "curves_ka.csv")
    return ("## Figs. 8-10: ka learning of the stepwise learner\n\n"
            f"`crit_*`: turn from which P(nod | ka_yes) / P(shake | ka_no) stays above "
            f"{threshold}; `ka_learned`: the later of the two; `@{at_turn}`, `@end`: the "
            f"probabilities after turn {at_turn} and at the end.\n\n"
            + an.to_markdown(ka_summary(t, at_turn=at_turn, threshold=threshold)))


def main() -> None:
    ap = parser(__doc__)
    ap.add_argument("--data", type=Path, default=None, help="write the curves as csv here")
    ap.add_argument("--at-turn", type=int, default=68)
    ap.add_argument("--threshold", type=float, default=an.DEFAULT_THRESHOLD)
    args = ap.parse_args()
    emit(build(load(args.folder), data=args.data, at_turn=args.at_turn,
               threshold=args.threshold), args.out)


if __name__ == "__main__":
    run(main)
