"""The turn log's lines and the session document (markdown), as text (no rerun here),
and the :class:`Turn` they are written from (what :mod:`dalog.view._fold` knows of the open
turn).

Every log line begins with the full turn number (``#123``): the log view hides its own
turn column, which truncates numbers past 99.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass

from dalog import events as ev
from dalog.view.style import TextMode, shown_text, utterance_text

__all__ = ["Turn", "document", "policy_line", "shown", "split_line", "start_line",
           "turn_line", "utterance_text"]


@dataclass
class Turn:
    """What is known of the open turn."""

    turn: int
    object: str | None = None
    text: str = ""
    word: str | None = None
    particle: str | None = None
    label: str | None = None
    decision: ev.Decision | None = None
    corrections: int = 0
    t: int = 0


shown = shown_text


def _fmt(x: float) -> str:
    return f"{x:.2f}"


def _yes_no(label: str | None) -> str:
    return {"yes": "Yes-U", "no": "No-U"}.get(label or "", "?")


def _markdown_table(rows: Iterable[tuple[str, object]]) -> str:
    return "\n".join(f"- **{k}**: {v}" for k, v in rows)


def teacher_name(teacher: object) -> str:
    """A simulated teacher's persona name from a session's ``metadata.teacher``."""
    if isinstance(teacher, Mapping):
        for k in ("persona", "name", "teacher"):
            if k in teacher:
                return str(teacher[k])
    return str(teacher)


def start_line(e: ev.SessionStart) -> str:
    teacher = e.metadata.get("teacher")
    return (f"session start: {e.participant} · {e.learner} · seed {e.seed}"
            + (f" · simulated teacher {teacher_name(teacher)}" if teacher else ""))


def policy_line(e: ev.PolicyChange) -> str:
    return (f"#{e.turn} policy {e.policy}: {e.old} -> {e.new}"
            + (f" ({e.reason})" if e.reason else ""))


def split_line(e: ev.StateSplit) -> str:
    return (f"#{e.turn} split: {e.block} state '{e.parent}' -> {', '.join(e.children)} "
            f"({e.action} had p={_fmt(e.probability)} and was punished)")


def _choice(c: ev.BlockChoice) -> str:
    return f"{c.action} ({_fmt(c.probabilities.get(c.action, 0.0))})"


def turn_line(cur: Turn, reward: int | None, mode: TextMode) -> str:
    """One turn: object, utterance (parse, label), decision, reward, corrections."""
    parts = [f"#{cur.turn} {cur.object or '?'} shown"]
    if cur.text:
        said = utterance_text(cur.text, cur.word, cur.particle, mode)
        parts.append(f"\u201c{said}\u201d ({cur.word}, {cur.particle}; "
                     f"{_yes_no(cur.label)})")
    d = cur.decision
    if d is None:
        parts.append("no decision")
    else:
        if d.belief is not None:
            parts.append(f"belief {d.belief}")
        if "process" in d.blocks:
            s = _choice(d.blocks["process"])
            if d.recall_probability is not None:
                s += (f", P({d.word}|{d.object})={_fmt(d.recall_probability)} "
                      + ("verified" if d.verified else "not verified"))
            parts.append(s)
        resp = []
        for block, action in (("motion", d.motion), ("speech", d.speech)):
            c = d.blocks.get(block)
            resp.append(action if c is None else
                        f"{action} ({_fmt(c.probabilities.get(c.action, 0.0))})")
        states = {c.state for b, c in d.blocks.items() if b != "memory"} - {d.particle}
        parts.append("-> " + " + ".join(resp)
                     + (f" [{', '.join(sorted(states))}]" if states else ""))
    parts.append(f"reward {reward:+d}" if reward is not None else "no reward")
    if cur.corrections:
        parts.append(f"after {cur.corrections} correction"
                     + ("s" if cur.corrections > 1 else ""))
    return " · ".join(parts)


def document(e: ev.SessionStart, *, file: str, turns: int, counts: Mapping[str, list[int]],
             splits: Sequence[ev.StateSplit], policies: Sequence[ev.PolicyChange],
             end: ev.SessionEnd | None) -> str:
    """The session panel: who, learner, parameters, teacher, world, summary so far."""
    teacher = e.metadata.get("teacher")
    head = [("participant", e.participant), ("file", file or "-"),
            ("learner", e.learner), ("seed", e.seed),
            ("teacher", f"{teacher_name(teacher)} (simulated)" if teacher else "human")]
    head += [(k, v) for k, v in (("experiment", e.experiment), ("operator", e.operator),
                                 ("lexicon", e.lexicon)) if v]
    head += [("dalog", e.dalog_version), ("schema", e.schema_version)]
    md = [f"## {e.participant} · {e.learner}", _markdown_table(head),
          "### Parameters", _markdown_table(sorted(e.params.items()))]
    other = {k: v for k, v in e.metadata.items() if k != "teacher"}
    if isinstance(teacher, Mapping):
        other.update({f"teacher.{k}": v for k, v in teacher.items()})
    if other:
        md += ["### Metadata", _markdown_table(sorted(other.items()))]
    w = e.world
    md += ["### World", _markdown_table([
        ("name", w.name), ("objects", ", ".join(w.objects)),
        ("words", ", ".join(w.words)), ("particles", ", ".join(w.particles)),
        ("true pairs", ", ".join(f"{p.object} ~ {p.word}" for p in w.true_pairs))])]
    summary: list[tuple[str, object]] = [("turns", turns)]
    summary += [(f"{p}: Yes-U / No-U", f"{c[0]} / {c[1]}") for p, c in counts.items()]
    summary += [(f"split #{s.turn}", f"{s.block} '{s.parent}' ({s.action} "
                 f"p={_fmt(s.probability)})") for s in splits]
    summary += [(f"policy #{p.turn}", f"{p.policy}: {p.old} -> {p.new}") for p in policies]
    if end is not None:
        summary.append(("end", f"{end.reason} ({end.turns} turns)"))
    md += ["### So far" if end is None else "### Summary", _markdown_table(summary)]
    return "\n\n".join(md)
