"""Rich renderings of library results for the terminal (no logic beyond layout).

Every read command prints through a :class:`dalog.terminal.TerminalConsole`: text from
recordings is never parsed as rich markup and its control characters are shown as escapes
(:mod:`dalog.terminal`).
"""

from __future__ import annotations

import json

from rich.console import Console, Group
from rich.table import Table
from rich.text import Text

from dalog.present.info import RecordingInfo
from dalog.replay.files import DiffResult, ReplaySummary, VerifyResult
from dalog.terminal import terminal_text


def side_summary(side: dict[str, float]) -> str:
    """``camera 330 frames, audio 66.0 s in 660 blocks, note 1, ...`` (dalog info)."""
    words = {"/camera": "frames", "/note": "notes", "/media/status": "media states",
             "/media/clock": "clock offsets", "/utterance/span": "speech spans"}
    out = []
    for topic, n in sorted(side.items()):
        if topic == "audio_s":
            continue
        if topic == "/audio":
            out.append(f"sound {side.get('audio_s', 0):.1f} s in {int(n)} blocks")
        else:
            out.append(f"{int(n)} {words.get(topic, topic)}")
    return ", ".join(out)


def _fmt_p(p: float) -> str:
    return f"{p:.3f}"


def _brief(value: object) -> str:
    """A metadata value in a line: scalars as JSON, nested maps and lists elided."""
    if isinstance(value, dict):
        return "{...}" if value else "{}"
    if isinstance(value, list):
        return "[...]" if value else "[]"
    return json.dumps(value)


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
            head.add_row("metadata", ", ".join(
                f"{k}={_brief(v)}" for k, v in sorted(s.metadata.items())))
        head.add_row("dalog", f"{s.dalog_version} (schema v{s.schema_version})")
    head.add_row("turns", str(info.turns))
    head.add_row("ended", info.end_reason or "-")
    head.add_row("events", ", ".join(f"{k} {v}" for k, v in sorted(info.counts.items())))
    if info.side:
        head.add_row("side streams", side_summary(info.side))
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
        parts.append(Text(terminal_text(
            f"policy change at turn {turn}: {policy} {old} -> {new}")))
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


# ---------------------------------------------------------------- re-reduction


def _p(p: float | None) -> str:
    return "-" if p is None else f"{p:.3f}"


def _splits_text(splits: tuple[tuple[int, str, str], ...]) -> str:
    return ", ".join(f"{block}/{parent}@{turn}" for turn, block, parent in splits) or "none"


def print_replay_summary(s: ReplaySummary, out: str, console: Console) -> None:
    console.print(f"{out}: replay of {s.source} with learner {s.learner}, {s.turns} turns")
    changed = ", ".join(f"{k} {v['old']} -> {v['new']}" for k, v in s.changed.items())
    console.print(f"changed: {changed or 'nothing'}")
    first = "-" if s.first_divergence is None else f"turn {s.first_divergence}"
    blocks = ", ".join(f"{b} {n}" for b, n in s.divergent_blocks.items())
    console.print(f"divergences: {s.divergences} (first: {first})"
                  + (f"; by block: {blocks}" if blocks else ""))
    console.print(f"splits: old {_splits_text(s.splits_old)}; new {_splits_text(s.splits_new)}")
    if s.open_input:
        console.print(f"left out: the source's last input, {s.open_input}: the recording ends "
                      "before its decision (an interrupted session)")
    moved = [r for r in s.final if r[3] is None or r[4] is None or abs(r[3] - r[4]) >= 5e-4]
    if not moved:
        console.print(f"final selection probabilities: all {len(s.final)} unchanged")
        return
    t = Table(title=f"final selection probabilities that changed ({len(moved)} of "
              f"{len(s.final)}; 'dalog diff' shows all)", title_justify="left")
    for col in ("block", "state", "action", "old", "new"):
        t.add_column(col, justify="right" if col in ("old", "new") else "left")
    for block, state, action, a, b in moved:
        t.add_row(block, state, action, _p(a), _p(b))
    console.print(t)


def print_verify(results: list[VerifyResult], console: Console) -> None:
    for r in results:
        status = "finished" if r.finished else "unfinished"
        if r.cut_before:
            status += f", cut before the {r.cut_before}"
        if r.ok:
            console.print(f"{r.file}: OK ({r.events} events, {status})")
        else:
            assert r.mismatch is not None
            console.print(f"{r.file}: MISMATCH at {r.mismatch.line()}")


def diff_rows(d: DiffResult) -> list[dict[str, object]]:
    """A diff as one tidy table: summary items, splits, then final probabilities."""
    rows: list[dict[str, object]] = []

    def add(item: str, a: object, b: object, block: str = "", state: str = "",
            action: str = "") -> None:
        rows.append({"item": item, "block": block, "state": state, "action": action,
                     "a": a, "b": b})

    add("turns", d.turns, d.turns)
    add("first_choice_difference", d.first_choice_difference, d.first_choice_difference)
    add("first_divergence", d.first_divergence_a, d.first_divergence_b)
    add("divergences", d.divergences_a, d.divergences_b)
    sa = {(blk, par): t for t, blk, par in d.splits_a}
    sb = {(blk, par): t for t, blk, par in d.splits_b}
    for blk, par in list(sa) + [k for k in sb if k not in sa]:
        add("split_turn", sa.get((blk, par)), sb.get((blk, par)), blk, par)
    for block, state, action, a, b in d.final:
        add("final_p", None if a is None else round(a, 6), None if b is None else round(b, 6),
            block, state, action)
    return rows


def print_diff(d: DiffResult, fmt: str, console: Console) -> None:
    rows = diff_rows(d)
    cols = ["item", "block", "state", "action", "a", "b"]
    if fmt == "csv":
        import csv
        import io

        buf = io.StringIO()
        w = csv.DictWriter(buf, fieldnames=cols, lineterminator="\n")
        w.writeheader()
        for r in rows:
            w.writerow({k: ("" if v is None else v) for k, v in r.items()})
        console.file.write(buf.getvalue())
        return
    if fmt == "markdown":
        lines = [f"A: {d.a}  ", f"B: {d.b}", "", "| " + " | ".join(cols) + " |",
                 "|" + "---|" * len(cols)]
        lines += ["| " + " | ".join("-" if r[c] is None else str(r[c]) for c in cols) + " |"
                  for r in rows]
        console.file.write("\n".join(lines) + "\n")
        return
    t = Table(title=f"A = {d.a}   B = {d.b}", title_justify="left")
    for c in cols:
        t.add_column(c, justify="right" if c in ("a", "b") else "left")
    for r in rows:
        a, b = r["a"], r["b"]
        style = "bold yellow" if r["item"] != "turns" and a != b else None
        t.add_row(*("-" if r[c] is None else (f"{r[c]:.3f}" if isinstance(r[c], float)
                                               else str(r[c])) for c in cols), style=style)
    console.print(t)
