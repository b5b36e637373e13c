"""Rich renderings of library results for the terminal (no logic beyond layout)."""

from __future__ import annotations

import json

from rich.console import Console, Group
from rich.table import Table
from rich.text import Text

from dalog.info import RecordingInfo


def _fmt_p(p: float) -> str:
    return f"{p:.3f}"


def info_renderable(info: RecordingInfo) -> Group:
    """``dalog info`` of one recording."""
    head = Table.grid(padding=(0, 2))
    head.add_column(style="bold")
    head.add_column()
    status = "finished" if info.finished else (
        f"UNFINISHED ({info.trailing_bytes} trailing bytes unreadable; "
        "'dalog recover' finishes it)")
    head.add_row("file", info.file)
    head.add_row("status", status)
    if info.start is not None:
        s = info.start
        head.add_row("participant", s.participant or "-")
        head.add_row("experiment", s.experiment or "-")
        head.add_row("operator", s.operator or "-")
        head.add_row("learner", s.learner)
        head.add_row("seed", str(s.seed))
        head.add_row("parameters", ", ".join(f"{k}={v}" for k, v in s.params.items()))
        head.add_row("world", f"{s.world.name}: objects {', '.join(s.world.objects)}; "
                     f"words {', '.join(s.world.words)}; "
                     f"particles {', '.join(s.world.particles)}")
        if s.metadata:
            head.add_row("metadata", json.dumps(s.metadata, sort_keys=True))
        head.add_row("dalog", f"{s.dalog_version} (schema v{s.schema_version})")
    head.add_row("turns", str(info.turns))
    head.add_row("ended", info.end_reason or "-")
    head.add_row("events", ", ".join(f"{k} {v}" for k, v in sorted(info.counts.items())))
    parts: list[Table | Text] = [head]
    if info.splits:
        t = Table(title="state splits", title_justify="left")
        for col in ("turn", "block", "parent", "children", "action", "p"):
            t.add_column(col)
        for sp in info.splits:
            t.add_row(str(sp.turn), sp.block, sp.parent, ", ".join(sp.children), sp.action,
                      _fmt_p(sp.probability))
        parts.append(t)
    else:
        parts.append(Text("no state splits"))
    for turn, policy, old, new in info.policy_changes:
        parts.append(Text(f"policy change at turn {turn}: {policy} {old} -> {new}"))
    if info.final_probabilities:
        t = Table(title="final selection probabilities", title_justify="left")
        t.add_column("block")
        t.add_column("state")
        t.add_column("actions")
        for block, states in info.final_probabilities.items():
            for state, acts in states.items():
                t.add_row(block, state,
                          "  ".join(f"{a} {_fmt_p(p)}" for a, p in acts.items()))
        parts.append(t)
    return Group(*parts)


def print_info(infos: list[RecordingInfo], console: Console) -> None:
    for i, info in enumerate(infos):
        if i:
            console.rule()
        console.print(info_renderable(info))
