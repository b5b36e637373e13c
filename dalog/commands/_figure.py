"""``dalog figure``: the paper's figures as PNG, SVG and PDF (:mod:`dalog.figures`).

matplotlib is imported only when the command runs, so ``dalog --help`` stays fast.
"""

from __future__ import annotations

import sys
from enum import StrEnum
from pathlib import Path
from typing import Annotated

import typer

from dalog.commands._common import LenientOpt
from dalog.errors import DalogError, ParameterError


class Kind(StrEnum):
    fig3 = "fig3"
    curves = "curves"
    table2 = "table2"
    learning = "learning"
    replication = "replication"


#: Which options each kind takes (anything else given is a usage error).
_OPTIONS: dict[Kind, set[str]] = {
    Kind.fig3: {"particle", "process"},
    Kind.curves: {"particle", "block", "action"},
    Kind.table2: {"at_turn"},
    Kind.learning: {"particle", "block"},
    Kind.replication: {"note"},
}
_ONE_FILE = {Kind.fig3, Kind.curves, Kind.replication}


def register(app: typer.Typer) -> None:
    """Add ``dalog figure`` to ``app``."""
    app.command(name="figure")(figure)


def _check_options(kind: Kind, given: dict[str, object]) -> None:
    wrong = [k for k, v in given.items() if v not in (None, [], "") and k not in
             _OPTIONS[kind]]
    if wrong:
        opts = ", ".join("--" + w.replace("_", "-") for w in wrong)
        raise ParameterError(f"{opts}: not an option of '{kind.value}' figures")


def figure(
    kind: Annotated[Kind, typer.Argument(
        help="fig3 (Yes−No walk + a fixed process), curves (Figs. 8-10), table2 (heat "
             "map), learning (median and 5-95 % band across seeds), replication (paper "
             "vs simulated interval).", show_default=False)],
    files: Annotated[list[Path], typer.Argument(
        help="Recordings (.mcap); for replication, the table of 'dalog replicate' "
             "(.parquet or .csv).", show_default=False)],
    out: Annotated[Path, typer.Option(
        "-o", "--out", help="Output path without suffix (writes OUT.png, OUT.svg, "
        "OUT.pdf), or with one of those suffixes (writes that format only).",
        show_default=False)],
    formats: Annotated[str | None, typer.Option(
        "--format", help="Comma-separated formats: png,svg,pdf (default: all three).",
        show_default=False)] = None,
    particle: Annotated[list[str] | None, typer.Option(
        "--particle", help="fig3, learning: the particles drawn (repeatable; default "
        "all); curves: the one particle (default ka).", show_default=False)] = None,
    block: Annotated[str | None, typer.Option(
        "--block", help="curves, learning: the learner block (default motion for "
        "stepwise, process for switching).", show_default=False)] = None,
    action: Annotated[list[str] | None, typer.Option(
        "--action", help="curves: one panel per action (repeatable; default the "
        "paper's: nod and shake for motion, else every action).",
        show_default=False)] = None,
    process: Annotated[str | None, typer.Option(
        "--process", help="fig3: BLOCK.ACTION of the right axis (default process.recall "
        "for switching, motion.nod for stepwise).", show_default=False)] = None,
    at_turn: Annotated[int | None, typer.Option(
        "--at-turn", help="table2: the probabilities after this turn, not at the end.",
        show_default=False)] = None,
    note: Annotated[str | None, typer.Option(
        "--note", help="replication: added to the caption (learner, parameters, seeds "
        "of the simulation).", show_default=False)] = None,
    force: Annotated[bool, typer.Option("--force", help="Overwrite existing output.")]
    = False,
    lenient: LenientOpt = False,
) -> None:
    """Draw one of the paper's figures (matplotlib; PNG, SVG and PDF) with its caption.

    Example: [bold]dalog figure curves recordings/tightening-stepwise.mcap -o fig9[/bold]

    fig3: per particle the cumulative Yes−No utterances (blue circle: reward +1, red
    triangle: −1) and, on the right axis, the selection probability of one fixed process.
    curves: Figs. 8-10, per action the state before its split and its Yes-/No-utterance
    states after it. table2: Table II across sessions as a heat map. learning: the
    probability of the correct response across seeds (median, 5-95 % band) per persona.
    replication: each Table II cell, the paper's value against the simulated interval.
    Every figure names file, participant, learner and parameters in its caption line.
    """
    from dalog import figures as fg
    from dalog.run.progress import describe_files

    _check_options(kind, {"particle": particle, "block": block, "action": action,
                          "process": process, "at_turn": at_turn, "note": note})
    if kind in _ONE_FILE and len(files) != 1:
        raise ParameterError(f"'{kind.value}' draws one file, got {len(files)} "
                             f"({describe_files(files)})")
    fmt = [f.strip().lower() for f in formats.split(",") if f.strip()] if formats else None
    targets = fg.outputs(out, fmt)
    if any(t.resolve() == f.resolve() for t in targets for f in files):
        raise DalogError(f"{out}: would overwrite an input")
    fg.check_outputs(targets, overwrite=force)
    if kind is Kind.replication:
        from dalog.figures.data import read_replication

        fig = fg.replication(read_replication(str(files[0])), source=files[0].name,
                             note=note or "")
        written = fg.save(fig, targets)
    else:
        from dalog.tables import What
        from dalog.tables.kinds import dataset_of

        if kind is Kind.curves and particle and len(particle) > 1:
            raise ParameterError("curves: one --particle per figure")
        # Only the tables the figure needs, read into a scratch dataset (in a worker for
        # a large recording) and scanned lazily: memory bounded whatever the length.
        needs = What.curves if kind in (Kind.curves, Kind.learning) else What.outcomes
        with dataset_of(needs, files, None, isolate=True) as scratch:
            # q_values is left to be derived from q_snapshot: a block's filter then
            # applies before the snapshots' states are exploded
            tabs = {k: v for k, v in scratch.tables().items() if k != "q_values"}
            if kind is Kind.fig3:
                fig = fg.fig3(tabs, particles=particle, process=process)
            elif kind is Kind.curves:
                fig = fg.fig_curves(tabs, block=block, particle=particle[0] if particle
                                    else None, actions=action)
            elif kind is Kind.table2:
                fig = fg.table2(tabs, at_turn=at_turn)
            else:
                fig = fg.learning_curves(tabs, block=block, particles=particle)
            written = fg.save(fig, targets)
    sys.stdout.write(f"{', '.join(str(p) for p in written)}: {kind.value} of "
                     f"{describe_files(files)}\n")
