"""The replication report as markdown (the text side of :mod:`dalog.replicate`)."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from dalog.teachers.persona import TABLE2_CELLS

if TYPE_CHECKING:
    from dalog.replicate import ClaimCheck, Replication, Table2


def _cell(text: str) -> str:
    """Text safe inside a markdown table cell."""
    return text.replace("|", "\\|")


def _num(x: float) -> str:
    return "n/a" if not np.isfinite(x) else f"{x:.3g}"


def _table2(table: Table2) -> str:
    by: dict[str, dict[str, str]] = {}
    inside = table.inside[0]
    for i, (p, c) in enumerate(zip(table.participants, table.cells, strict=True)):
        mark = "**in**" if inside[i] else "out"
        by.setdefault(p, {})[c] = (f"{table.paper[i]:.3f} / {table.median[0, i]:.3f} "
                                   f"[{table.lo[0, i]:.3f}, {table.hi[0, i]:.3f}] {mark}")
    from dalog.replicate import half_of

    cells = [c for c in TABLE2_CELLS if c in table.cells]
    lines = ["| participant | half | " + " | ".join(cells) + " |",
             "|---|---|" + "---|" * len(cells)]
    for p, row in by.items():
        lines.append(f"| {p} | {half_of(p)} | " + " | ".join(row.get(c, "") for c in cells)
                     + " |")
    per_cell = ["| cell | inside |", "|---|---:|"]
    for c in cells:
        idx = [i for i, x in enumerate(table.cells) if x == c]
        per_cell.append(f"| {c} | {int(inside[idx].sum())}/{len(idx)} |")
    return "\n".join(lines) + "\n\nCells inside, per column:\n\n" + "\n".join(per_cell) + "\n"


def _claims(checks: list[ClaimCheck]) -> str:
    lines = ["| claim | paper | source | participants | measure | simulated | rule | holds |",
             "|---|---|---|---|---|---:|---|---|"]
    for c in checks:
        lines.append(f"| {c.claim.key} | {_cell(c.claim.text)} | {c.claim.source} | "
                     f"{', '.join(c.names)} | {_cell(c.claim.measure)} | "
                     f"{_num(float(c.value[0]))} | {c.claim.rule} | "
                     f"{'**yes**' if c.holds[0] else 'no'} |")
    return "\n".join(lines) + "\n"


def replication_markdown(rep: Replication, heading: str = "##") -> str:
    """The whole report of one parameter set."""
    from dalog.replicate import describe_params

    s = rep.scores()
    h2, h3 = heading, heading + "#"
    out = [f"{h2} Replication under {rep.label}\n",
           f"{rep.seeds} seeds per participant persona (seeds {rep.first_seed}.."
           f"{rep.first_seed + rep.seeds - 1}); "
           + "; ".join(f"{lrn}: {describe_params(p)}" for lrn, p in rep.params.items()) + ".\n",
           f"**Score**: {rep.score_line()}.\n"]
    halves = [f"{k}: {v[0]}/{v[1]}" for k, v in s.items() if "(" in k]
    if halves:
        out.append("By half (fit = odd-numbered participants, held-out = even-numbered): "
                   + "; ".join(halves) + ".\n")
    if rep.table is not None:
        out.append(f"{h3} Experiment 1: Table II (switching learner)\n")
        out.append("Each cell: the paper's probability / the simulated median [5 %, 95 %] "
                   "over seeds at the end of the session; **in** when the paper's value "
                   "lies in the interval.\n")
        out.append(_table2(rep.table))
    checks = rep.claims.get(None, [])
    if checks:
        out.append(f"{h3} Experiment 2: the claims of Sec. III-D (stepwise learner)\n")
        out.append("ka_score = min(P(nod | state of a Yes-question), P(shake | state of a "
                   "No-question)); learned >= 0.9, almost learned >= 0.8 (dalog.claims).\n")
        out.append(_claims(checks))
        held = [c.claim.key for c in checks if c.holds[0]]
        failed = [c.claim.key for c in checks if not c.holds[0]]
        out.append(f"Reproduced ({len(held)}): {', '.join(held) or 'none'}.  \n"
                   f"Not reproduced ({len(failed)}): {', '.join(failed) or 'none'}.\n")
    if rep.table is not None:
        t = rep.table
        inside = t.inside[0]
        gap = np.maximum(np.maximum(t.lo[0] - t.paper, t.paper - t.hi[0]), 0.0)
        near = int(((gap > 0) & (gap <= 0.01)).sum())
        far = [f"{p} {c} (paper {t.paper[i]:.3f}, simulated {t.median[0, i]:.3f} "
               f"[{t.lo[0, i]:.3f}, {t.hi[0, i]:.3f}])"
               for i, (p, c) in enumerate(zip(t.participants, t.cells, strict=True))
               if gap[i] > 0.1]
        out.append(f"Table II: {int(inside.sum())} of {inside.size} cells reproduced "
                   f"(inside the 90 % interval), {inside.size - int(inside.sum())} not; of "
                   f"those, {near} miss the interval by at most 0.01 and {len(far)} by more "
                   f"than 0.1: {'; '.join(far) or 'none'}.\n")
    return "\n".join(out)
