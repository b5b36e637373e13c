"""Where a cut recording stopped: its last turn, if the cut left it open.

A live recording is written turn-atomically (an input and the events derived from it are
one group), so a cut (SIGKILL, power loss) can leave only whole groups, plus at most one
torn last group that every reader drops. What a cut *can* leave is an **open turn**: a
turn that began (a perception) and was not judged (no reward after its last decision, or
a reward that was undone). :func:`open_turn` finds it by folding the events once (bounded
memory); ``dalog recover`` says what it found.

Decided here: ``recover`` keeps an open turn as it is, never invents the reward nobody
gave, and never drops it: its decision may already have been acted on by the robot (an
answered turn is never lost). A replay and a sweep re-reduce it up to where it stopped;
a researcher who wants only judged turns reads ``turns`` of the summary.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

from dalog import events as ev


@dataclass(frozen=True)
class OpenTurn:
    """The last turn of a recording that was cut before the turn was judged."""

    turn: int
    #: what the turn has: "a perception", "an utterance" or "a decision" (its last input)
    reached: str
    #: the last decision's motion and speech ("" before a decision)
    decision: str = ""

    def line(self) -> str:
        """One clause for the terminal."""
        shown = f" ({self.decision})" if self.decision else ""
        return (f"turn {self.turn} was open (cut after {self.reached}{shown}, before its "
                "reward): kept as it is, no reward invented")


@dataclass(frozen=True)
class LastTurn:
    """What :func:`open_turn` saw: the open turn (None: every turn was judged), and
    whether the session was closed (a SessionEnd)."""

    open: OpenTurn | None
    closed: bool
    judged: int


def open_turn(events: Iterable[ev.Event]) -> LastTurn:
    """The open turn of ``events`` (one pass)."""
    turn, reached, decision = 0, "", ""
    judged = 0
    closed = False
    for e in events:
        if isinstance(e, ev.Perception):
            turn, reached, decision = e.turn, "a perception", ""
        elif isinstance(e, ev.Utterance):
            reached = "an utterance"
        elif isinstance(e, ev.Decision):
            reached, decision = "a decision", f"{e.motion}, {e.speech}"
        elif isinstance(e, ev.Reward):
            reached = ""
            judged += 1
        elif isinstance(e, ev.Undo):
            reached = "a decision (its reward undone)"
            judged -= 1
        elif isinstance(e, ev.SessionEnd):
            closed = True
    if not reached or turn == 0:
        return LastTurn(open=None, closed=closed, judged=judged)
    return LastTurn(open=OpenTurn(turn=turn, reached=reached, decision=decision),
                    closed=closed, judged=judged)


__all__ = ["LastTurn", "OpenTurn", "open_turn"]
