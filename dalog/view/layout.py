"""What the blueprint needs to know of a session (or of several): :class:`Layout`.

A layout is known from the SessionStart alone (the learner's blocks and actions, the
world's particles, the fixed process) and grows with what the events show (split
states, blocks or actions a newer learner has): a live view re-sends its blueprint when
its layout changes.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import Final

from dalog import events as ev

MEMORY: Final = "memory"
#: The block whose choice answers the utterance's dialogue act (shown on the dashboard).
INTERNAL_ORDER: Final[tuple[str, ...]] = ("process", "motion")
#: Fig. 3's fixed process per learner: (block, action) (as :mod:`dalog.figures.data`).
FIXED_PROCESS: Final[dict[str, tuple[str, str]]] = {
    "switching": ("process", "recall"), "stepwise": ("motion", "nod")}


@dataclass
class Layout:
    """Particles, blocks and their actions, and what else the session's plots show."""

    particles: list[str] = field(default_factory=list)
    blocks: list[str] = field(default_factory=list)  # per-particle blocks, memory excluded
    actions: dict[str, list[str]] = field(default_factory=dict)  # block -> actions
    memory: bool = False
    splits: bool = False  # whether states may split (stepwise)
    split_states: list[tuple[str, str]] = field(default_factory=list)  # (block, parent)
    fixed: tuple[str, str] | None = None  # Fig. 3's (block, action)
    learners: list[str] = field(default_factory=list)
    compare: str | None = None  # the compared session's role ("replay"), if any
    media: bool = False  # the session has camera frames or sound (dalog.view.media)

    def merge(self, other: Layout) -> None:
        """Add what ``other`` knows (order: first seen)."""
        for mine, theirs in ((self.particles, other.particles), (self.blocks, other.blocks),
                             (self.learners, other.learners)):
            mine.extend(x for x in theirs if x not in mine)
        self.split_states.extend(x for x in other.split_states if x not in self.split_states)
        for block, acts in other.actions.items():
            have = self.actions.setdefault(block, [])
            have.extend(a for a in acts if a not in have)
        self.memory = self.memory or other.memory
        self.splits = self.splits or other.splits
        self.fixed = self.fixed or other.fixed
        self.compare = self.compare or other.compare
        self.media = self.media or other.media

    def key(self) -> tuple[object, ...]:
        """Changes whenever the blueprint would."""
        return (tuple(self.particles), tuple(self.blocks),
                tuple((b, tuple(a)) for b, a in self.actions.items()), self.memory,
                self.splits, tuple(self.split_states), self.fixed, self.compare)

    @property
    def internal(self) -> str | None:
        """The dashboard's block: process (switching) or motion (stepwise), else the first."""
        for b in INTERNAL_ORDER:
            if b in self.blocks:
                return b
        return self.blocks[0] if self.blocks else None

    def add_split(self, block: str, parent: str) -> None:
        """Record that ``parent`` of ``block`` split."""
        self.splits = True
        if (block, parent) not in self.split_states:
            self.split_states.append((block, parent))

    def has_split(self, block: str, particle: str) -> bool:
        """Whether the particle's state of ``block`` split (its plots have 3x the series)."""
        return (block, particle) in self.split_states

    def add_block(self, block: str, actions: Iterable[str]) -> bool:
        """Record a block and its actions; True when that changed the layout."""
        if block == MEMORY:
            changed = not self.memory
            self.memory = True
            return changed
        changed = False
        if block not in self.blocks:
            self.blocks.append(block)
            changed = True
        have = self.actions.setdefault(block, [])
        for a in actions:
            if a not in have:
                have.append(a)
                changed = True
        return changed


def of_start(start: ev.SessionStart) -> Layout:
    """The layout a session start tells: its learner's blocks and actions, its world."""
    lay = Layout(particles=list(start.world.particles), learners=[start.learner],
                 fixed=FIXED_PROCESS.get(start.learner), splits=start.learner == "stepwise")
    try:
        from dalog.learners import get

        learner = get(start.learner)
        state = learner.init(start)
        for block in learner.blocks:
            lay.add_block(block, learner.actions_of(state, block) if block != MEMORY else ())
    except Exception:
        pass
    return lay


def merged(layouts: Iterable[Layout]) -> Layout:
    """One layout for several sessions (the paper's particles when none is known)."""
    lay = Layout()
    for one in layouts:
        lay.merge(one)
    if not lay.particles:
        lay.particles = ["yo", "ne", "ka"]
    return lay


def of_messages(messages: Iterable[tuple[ev.Event, int]]) -> Layout:
    """The layout of a whole session, from its events (no logging)."""
    lay = Layout()
    for e, _ in messages:
        if isinstance(e, ev.SessionStart):
            lay.merge(of_start(e))
        elif isinstance(e, ev.QSnapshot):
            lay.add_block(e.block, next(iter(e.states.values()), {}))
        elif isinstance(e, ev.StateSplit):
            lay.add_split(e.block, e.parent)
    return lay
