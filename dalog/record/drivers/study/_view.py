"""What the study station's pages show, folded from the session's events: pure, no I/O.

:class:`StudyView` listens to a :class:`~dalog.record.session.Session` (or is fed a
recording's events by ``dalog study --replay``) and keeps what the participant page and
the experimenter console draw: the open turn (object, what was heard and its parse, the
robot's response), and one row per answered turn for the console's plots: the particle,
the utterance's label, the reward, and for each block of the learner the selection
probabilities of the state it used, read from the table after that turn's reward (so the
plots show what the robot learned from the turn). An undone reward takes its row back; the
new reward writes it again.
"""

from __future__ import annotations

from typing import Any

from dalog import events as ev

#: The open turn's phases, as the pages name them.
IDLE, PERCEIVED, DECIDED = "idle", "perceived", "decided"


class StudyView:
    """The pages' state of one session (see the module doc)."""

    def __init__(self, start: ev.SessionStart) -> None:
        self.start = start
        self.turn = 0
        self.phase = IDLE
        self.object = ""
        self.utterance: dict[str, str] = {}
        self.decision: dict[str, Any] = {}
        self.ended = ""
        self.rows: list[dict[str, Any]] = []
        self._row: dict[str, Any] | None = None  # the turn being rewarded now
        self._blocks: dict[str, str] = {}  # block -> state of the last decision

    def on_event(self, e: ev.Event, log_time_ns: int = 0) -> None:
        """Fold one event (a session listener)."""
        if isinstance(e, ev.Perception):
            self.turn, self.phase, self.object = e.turn, PERCEIVED, e.object
            self.utterance, self.decision, self._row = {}, {}, None
        elif isinstance(e, ev.Utterance):
            self.utterance = {"text": e.text, "word": e.word, "particle": e.particle,
                              "label": e.label}
        elif isinstance(e, ev.Correction):
            if e.target == "perception" and e.object is not None:
                self.object = e.object
            elif e.target == "utterance":
                self.utterance = {"text": e.text or "", "word": e.word or "",
                                  "particle": e.particle or "", "label": e.label or ""}
            if e.label is not None and self.utterance:
                self.utterance["label"] = e.label
        elif isinstance(e, ev.Decision):
            self.phase = DECIDED
            self.decision = {"motion": e.motion, "speech": e.speech, "belief": e.belief,
                             "attempt": e.attempt, "seq": e.seq}
            self._blocks = {name: b.state for name, b in e.blocks.items()}
        elif isinstance(e, ev.Reward):
            self.phase = IDLE
            self._row = {"turn": e.turn, "particle": self.utterance.get("particle", ""),
                         "label": self.utterance.get("label", ""), "reward": e.value,
                         "motion": self.decision.get("motion", ""),
                         "speech": self.decision.get("speech", ""), "blocks": {}}
            self.rows.append(self._row)
        elif isinstance(e, ev.QSnapshot):
            state = self._blocks.get(e.block)
            if self._row is not None and state is not None and state in e.states:
                self._row["blocks"][e.block] = {
                    a: round(v.p, 6) for a, v in e.states[state].items()}
        elif isinstance(e, ev.Undo):
            if self.rows and self.rows[-1]["turn"] == e.turn:
                self.rows.pop()
            self.phase, self._row = DECIDED, None
        elif isinstance(e, ev.SessionEnd):
            self.ended = e.reason

    def state(self) -> dict[str, Any]:
        """What every page is sent after each input (JSON values)."""
        s = self.start
        return {"participant": s.participant, "learner": s.learner, "seed": s.seed,
                "objects": list(s.world.objects), "particles": list(s.world.particles),
                "turn": self.turn, "phase": self.phase, "object": self.object,
                "utterance": self.utterance, "decision": self.decision,
                "ended": self.ended, "answered": len(self.rows)}

    def row(self) -> dict[str, Any] | None:
        """The last answered turn's row (sent once after its reward), if any."""
        return self.rows[-1] if self.rows else None
