"""The replication report as markdown: the proper-score skill first, then every Table II
cell, every claim with the sentence it tests, and the persona checks apart."""

from __future__ import annotations

import numpy as np

from dalog.replication import scores as sc
from dalog.replication.replicate import (
    HALVES,
    ClaimCheck,
    Replication,
    Table2,
    describe_params,
    half_of,
)
from dalog.teachers.persona import TABLE2_CELLS


def _cell(text: str) -> str:
    """Text safe inside a markdown table cell."""
    return text.replace("|", "\\|").replace("\n", " ")


def _num(x: float) -> str:
    return "n/a" if not np.isfinite(x) else f"{x:.3g}"


def uniform_crps(x: np.ndarray) -> np.ndarray:
    """CRPS of ``x`` under a uniform [0, 1] distribution: x^2 - x + 1/3."""
    out: np.ndarray = x * x - x + 1.0 / 3.0
    return out


def skill_table(rep: Replication) -> str:
    """The skill per half and per column, with the inside/sharp/wide counts."""
    t = rep.table
    assert t is not None
    cs = t.cell_scores()
    cells = np.asarray(t.cells)
    rows = ["| cells | n | CRPS skill [90 % CI] | CRPS | null CRPS | inside | sharp | wide |",
            "|---|---:|---|---:|---:|---:|---:|---:|"]
    groups: list[tuple[str, np.ndarray]] = [("all", np.ones(len(cells), dtype=bool))]
    groups += [(f"{h} half", t.mask(h)) for h in HALVES if h in rep.skills]
    groups += [(c, cells == c) for c in dict.fromkeys(t.cells)]
    for name, mask in groups:
        key = name.removesuffix(" half")
        k, c = rep.skills[key], cs.counts(mask)
        rows.append(f"| {name} | {c['cells']} | {k} | {k.score:.4f} | {k.null:.4f} | "
                    f"{c['inside']} | {c['sharp']} | {c['wide']} |")
    uni = float(uniform_crps(t.paper).mean())
    return ("\n".join(rows) + "\n\nSkill = 1 - CRPS / null CRPS (0: no better than scoring "
            "each participant's row against another participant's simulation; 1: exact). "
            f"A uniform [0, 1] guess has CRPS {uni:.4f} (skill against it: "
            f"{1 - rep.skills['all'].score / uni:.3f}). Sharp: a hit whose 90 % interval is "
            f"narrower than {sc.SHARP:g}; wide: wider than {sc.WIDE:g}.\n")


def table2_cells(table: Table2) -> str:
    cs = table.cell_scores()
    by: dict[str, dict[str, str]] = {}
    for i, (p, c) in enumerate(zip(table.participants, table.cells, strict=True)):
        mark = "**in**" if cs.inside[i] else "out"
        by.setdefault(p, {})[c] = (f"{table.paper[i]:.3f} / {table.median[0, i]:.3f} "
                                   f"[{table.lo[0, i]:.3f}, {table.hi[0, i]:.3f}] "
                                   f"p{100 * cs.percentile[i]:.0f} {mark}")
    cells = [c for c in TABLE2_CELLS if c in table.cells]
    lines = ["| participant | half | " + " | ".join(cells) + " |",
             "|---|---|" + "---|" * len(cells)]
    for p, row in by.items():
        lines.append(f"| {p} | {half_of(p)} | " + " | ".join(row.get(c, "") for c in cells)
                     + " |")
    return "\n".join(lines) + "\n"


def claims_table(checks: list[ClaimCheck], *, first: str = "claim", halves: bool = True
                 ) -> str:
    """One row per claim (or persona check: ``first="check"``, no half column)."""
    half = ["half"] if halves else []
    head = [first, *half, "the paper says", "source", "participants", "measure", "simulated",
            "rule", "holds"]
    align = ["---"] * len(head)
    align[head.index("simulated")] = "---:"
    lines = ["| " + " | ".join(head) + " |", "|" + "|".join(align) + "|"]
    for c in checks:
        row = [c.claim.key, *([c.claim.half] if halves else []), f'"{_cell(c.claim.quote)}"',
               c.claim.source, ", ".join(c.names), _cell(c.claim.measure),
               _num(float(c.value[0])), c.claim.rule, "**yes**" if c.holds[0] else "no"]
        lines.append("| " + " | ".join(row) + " |")
    return "\n".join(lines) + "\n"


def markdown(rep: Replication, heading: str = "##") -> str:
    """The whole report of one parameter set."""
    h2, h3 = heading, heading + "#"
    out = [f"{h2} Replication under {rep.label}\n",
           f"{rep.seeds} seeds per participant persona (seeds {rep.first_seed}.."
           f"{rep.first_seed + rep.seeds - 1}); "
           + "; ".join(f"{lrn}: {describe_params(p)}" for lrn, p in rep.params.items()) + ".\n",
           f"**Score**: {rep.score_line()}.\n"]
    if rep.table is not None:
        out.append(f"{h3} Experiment 1: Table II (switching learner)\n")
        out.append("The headline is the CRPS skill, a proper score that rewards being right "
                   "and sharp (dalog.replication.scores); 'inside' is the secondary count of "
                   "cells whose paper value lies in the simulated 5-95 % interval. Halves: "
                   "fit = odd-numbered participants, held-out = even-numbered.\n")
        out.append(skill_table(rep))
        out.append("Each cell: the paper's probability / the simulated median [5 %, 95 %] "
                   "over seeds at the end of the session, the paper value's percentile in "
                   "the simulated distribution, and **in** when it lies in the interval.\n")
        out.append(table2_cells(rep.table))
    checks = rep.claims.get(None, [])
    if checks:
        out.append(f"{h3} Experiment 2: the claims of Sec. III (stepwise learner)\n")
        out.append("Each claim quotes the sentence it tests. ka_score = min(P(nod | state of "
                   "a Yes-question), P(shake | state of a No-question)); learned >= 0.9, "
                   "almost learned >= 0.8, does >= 0.5; a participant's value is its median "
                   "over seeds (dalog.replication.claims). Halves: the claims in the paper's "
                   "order, alternately fit and held-out (fixed before any fit).\n")
        out.append(claims_table(checks))
        held = [c.claim.key for c in checks if c.holds[0]]
        failed = [c.claim.key for c in checks if not c.holds[0]]
        out.append(f"Reproduced ({len(held)}): {', '.join(held) or 'none'}.  \n"
                   f"Not reproduced ({len(failed)}): {', '.join(failed) or 'none'}.\n")
    if rep.persona_checks:
        out.append(f"{h3} Persona checks (what the teachers did; not in the score)\n")
        out.append("What the paper reports of the participants themselves, checked on the "
                   "personas as simulated (dalog.replication.persona_checks).\n")
        out.append(claims_table(rep.persona_checks, first="check", halves=False))
    return "\n".join(out)
