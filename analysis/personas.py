"""Simulated personas over many seeds: does tightening of evaluation speed up ka learning?

Checks the paper's claim (Sec. III-D-3, Figs. 9-10): with tightening of evaluation (S1)
the stepwise learner splits ``ka`` and learns nod for Yes- and shake for No-questions
almost completely within about 70-100 turns; without it (S9) learning is slower. For each
condition and seed it simulates a session with :func:`dalog.simulate.simulate` and
reports, over the seeds, the tightenings found in the data, how often motion/ka split and
when, how often ka was learned (P(nod | ka_yes) and P(shake | ka_no) both above
``--threshold`` to the end) and the median turn it was. Conditions:

* ``tightening``: the built-in S1 persona (lenient rewards until turn 20, then strict);
* ``tightening-never-tightened``: the same persona, strict ("motion" rule) from turn 1,
  the ablation that isolates the tightening;
* ``patient``: the built-in S9 persona (strict from the start, more ka No-questions).

Run: ``.venv/bin/python analysis/personas.py [FOLDER] [-o OUT.md] [--seeds N]
[--turns T] [--learner L] [--save]``. FOLDER (default ``recordings/``) is only used with
``--save``, which writes every simulated session there as ``persona-<cond>-<seed>.mcap``.
"""

from __future__ import annotations

from pathlib import Path

import msgspec
import polars as pl
from _common import emit, parser, run
from curves import ka_summary

from dalog import analysis as an
from dalog.export import concat_tables, tables
from dalog.teachers import Persona, load_persona


def conditions() -> dict[str, Persona]:
    tight = load_persona("tightening")
    strict = msgspec.structs.replace(
        tight, name="tightening-never-tightened",
        stages=tuple(msgspec.structs.replace(s, reward="motion") for s in tight.stages))
    return {"tightening": tight, "tightening-never-tightened": strict,
            "patient": load_persona("patient")}


def simulate_all(seeds: int, turns: int, learner: str, save: Path | None = None
                 ) -> dict[str, pl.DataFrame]:
    from dalog.simulate import simulate

    per = []
    for name, persona in conditions().items():
        for seed in range(1, seeds + 1):
            stream = simulate(persona, learner, seed=seed, turns=turns,
                              participant=f"{name}-{seed:03d}")
            file = f"persona-{name}-{seed:03d}.mcap"
            if save is not None:
                from dalog.mcap import write_recording

                save.mkdir(parents=True, exist_ok=True)
                write_recording(save / file, stream, overwrite=True)
            per.append(tables(stream, file=file))
    return concat_tables(per)


def build_from(tabs: dict[str, pl.DataFrame], *, turns: int, learner: str,
               threshold: float = an.DEFAULT_THRESHOLD) -> str:
    summary = ka_summary(tabs, threshold=threshold).with_columns(
        condition=pl.col("participant").str.replace(r"-\d+$", ""))
    agg = (summary.group_by("condition", maintain_order=True)
           .agg(pl.len().alias("sessions"),
                pl.col("tightenings").mean().alias("tightenings/session"),
                pl.col("split_ka").is_not_null().mean().alias("ka split"),
                pl.col("split_ka").median().alias("median split turn"),
                pl.col("ka_learned").is_not_null().mean().alias("ka learned"),
                pl.col("ka_learned").median().alias("median turn learned"),
                pl.col("ka_yes.nod@68").median().alias("P(nod|ka_yes)@68"),
                pl.col("ka_no.shake@68").median().alias("P(shake|ka_no)@68"),
                pl.col("ka_no.shake@end").median().alias("P(shake|ka_no)@end")))
    return (f"## Personas: ka learning of the {learner} learner over "
            f"{summary.height // max(agg.height, 1)} seeds, {turns} turns each\n\n"
            f"'ka learned': P(nod | ka_yes) and P(shake | ka_no) both above {threshold} "
            "to the end; turns and probabilities are medians over the sessions where "
            "they exist.\n\n" + an.to_markdown(agg, digits=2))


def main() -> None:
    ap = parser(__doc__)
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--turns", type=int, default=150)
    ap.add_argument("--learner", default="stepwise")
    ap.add_argument("--threshold", type=float, default=an.DEFAULT_THRESHOLD)
    ap.add_argument("--save", action="store_true",
                    help="also write the simulated sessions into FOLDER")
    args = ap.parse_args()
    tabs = simulate_all(args.seeds, args.turns, args.learner,
                        save=args.folder if args.save else None)
    emit(build_from(tabs, turns=args.turns, learner=args.learner,
                    threshold=args.threshold), args.out)


if __name__ == "__main__":
    run(main)
