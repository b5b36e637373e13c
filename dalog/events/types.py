"""Every event dalog records, defined once.

This module is the single source of truth for what a recording holds. Each event is a
frozen, tagged :mod:`msgspec` Struct; ``schemas/`` is generated from these classes
(``dalog schemas --write``) and a test fails when the two drift apart.

Inputs (the source of truth, never re-derived):
    :class:`SessionStart`, :class:`Perception`, :class:`Utterance`, :class:`Reward`,
    :class:`Correction`, :class:`SessionEnd`.
Derived by a learner (re-derivable at any time from the inputs):
    :class:`Decision`, :class:`QSnapshot`, :class:`StateSplit`, :class:`PolicyChange`.

Conventions (decided here, relied upon everywhere):

* ``seq`` is the event's position in its file's stream (0, 1, 2, ...), strictly
  increasing in write order. A replay renumbers; inputs are compared without ``seq``.
* ``turn`` counts from 1; a turn is perception -> utterance -> decision -> reward. The
  session start has turn 0; the session end carries the last turn begun.
* Names of objects, words, particles, blocks and actions are lowercase identifiers
  (``[a-z][a-z0-9]*``). State keys join names with ``_``: ``ka``, ``ka_yes``, ``ka_no``
  (particle, belief) and ``apple_banana`` (object, word) for the memory block. Maps are
  keyed by these names, so a generic viewer can plot ``blocks.motion.probabilities.nod``
  or ``states.ka.nod.p`` by path.
* Time lives in the MCAP log time of each message, not in the events. Derived events take
  the log time of the input that caused them, so re-reduction never reads a clock.
* Floats are finite; probabilities and Q values are float64.
* Integers (seeds, turns, seq) stay below 2**53, which JSON readers in JavaScript
  (Foxglove) hold exactly; strings have documented maximum lengths (:data:`LIMITS`), so
  a schema-checked message is bounded.

Schema history: v1 (dalog 0.1) had SessionStart and SessionEnd on one topic ``/session``,
no ``rng`` field (its draws were ``dalog.rng.v1``) and seeds up to 2**63 - 1; v2 puts them
on ``/session/start`` and ``/session/end``, adds :class:`Undo` and ``SessionStart.rng``.
:mod:`dalog.events.upcast` reads v1 messages as v2 events.
"""

from __future__ import annotations

from typing import Annotated, Any, Final, Literal

import msgspec

SCHEMA_VERSION: Final = 2

#: Largest integer a JSON reader in JavaScript holds exactly (2**53 - 1).
MAX_SAFE_INT: Final = 2**53 - 1

#: Maximum lengths (characters) of the strings of an event.
LIMITS: Final[dict[str, int]] = {
    "name": 64,          # object, word, particle, block, action, learner names
    "state_key": 200,    # ka_yes, apple_banana, ...
    "id": 200,           # participant, operator, experiment, lexicon, world name
    "text": 1000,        # an utterance, a correction's text, a reason
}

Name = Annotated[str, msgspec.Meta(pattern=r"^[a-z][a-z0-9]*$", max_length=LIMITS["name"])]
StateKey = Annotated[str, msgspec.Meta(pattern=r"^[a-z][a-z0-9]*(_[a-z][a-z0-9]*)*$",
                                       max_length=LIMITS["state_key"])]
Id = Annotated[str, msgspec.Meta(max_length=LIMITS["id"])]
ParamName = Annotated[str, msgspec.Meta(pattern=r"^[a-z][a-z0-9_]*$", max_length=LIMITS["name"])]
Text = Annotated[str, msgspec.Meta(max_length=LIMITS["text"])]
Probability = Annotated[float, msgspec.Meta(ge=0.0, le=1.0)]
Count = Annotated[int, msgspec.Meta(ge=0, le=MAX_SAFE_INT)]
#: The version of the counter-based draws (:mod:`dalog.learners.rng`) a session's learner uses.
RngVersion = Literal["dalog.rng.v1", "dalog.rng.v2"]
ParamValue = bool | int | float | str
Label = Literal["yes", "no"]


class Pair(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """An (object, content word) pair."""

    object: Name
    word: Name


class World(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """What the robot can see and hear, and which object-word pairs are true.

    ``true_pairs`` decides the ground-truth Yes/No label of an utterance; the learner
    never looks at it.
    """

    name: Id
    objects: tuple[Name, ...]
    words: tuple[Name, ...]
    particles: tuple[Name, ...]
    true_pairs: tuple[Pair, ...]


class Event(msgspec.Struct, frozen=True, kw_only=True, tag_field="kind",
            forbid_unknown_fields=True):
    """Base of every event: its place in the stream and the turn it belongs to."""

    seq: Count
    turn: Count


# --------------------------------------------------------------------------- inputs


class SessionStart(Event, tag="session_start", frozen=True):
    """Opens a recording: who, which learner with which parameters, and the world."""

    learner: Name
    params: dict[ParamName, ParamValue]
    seed: Count
    #: How the learner draws its random numbers (``dalog.rng.v2`` for every new session).
    rng: RngVersion
    world: World
    participant: Id
    dalog_version: Id
    experiment: Id = ""
    operator: Id = ""
    lexicon: Id = ""
    metadata: dict[str, Any] = {}
    schema_version: int = SCHEMA_VERSION


class Perception(Event, tag="perception", frozen=True):
    """The object the robot sees; it begins a turn."""

    object: Name
    source: Literal["camera", "operator", "simulated"]
    confidence: Probability | None = None


class Utterance(Event, tag="utterance", frozen=True):
    """What the person said, its parse, and its ground-truth label under the world."""

    text: Text
    word: Name
    particle: Name
    label: Label


class Reward(Event, tag="reward", frozen=True):
    """The person's + or - for the decision of ``judged_turn``."""

    value: Literal[1, -1]
    judged_turn: Count
    latency_s: Annotated[float, msgspec.Meta(ge=0.0)] | None = None


class Correction(Event, tag="correction", frozen=True):
    """An operator replaces this turn's perception or utterance before the reward.

    For ``target == "perception"`` only ``object`` is set; for ``"utterance"``, ``text``,
    ``word`` and ``particle``. ``label`` is the utterance's label after the correction
    (a corrected object can change it). The learner decides again on the corrected input;
    both decisions stay in the file and the reward judges the last one.
    """

    target: Literal["perception", "utterance"]
    object: Name | None = None
    text: Text | None = None
    word: Name | None = None
    particle: Name | None = None
    label: Label | None = None
    reason: Text = ""


class Undo(Event, tag="undo", frozen=True):
    """The person takes back the reward of ``turn`` (seq ``undone_seq``) before the next
    turn began: a mis-keyed + or -.

    Nothing is deleted: the undone Reward and the events derived from it stay in the
    file. The learner returns to its state before that reward (its derived events: one
    QSnapshot per block, the tables as restored) and the turn awaits a new Reward.
    Analyses count only rewards that were not undone.
    """

    undone_seq: Count
    target: Literal["reward"] = "reward"
    reason: Text = ""


class SessionEnd(Event, tag="session_end", frozen=True):
    """Closes a recording."""

    reason: Literal["completed", "operator_quit", "interrupted"]
    turns: Count


# --------------------------------------------------------------------------- derived


class BlockChoice(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """One block's choice on one turn: the state used, the action, how likely it was."""

    state: StateKey
    action: Name
    probabilities: dict[Name, Probability]
    draw: Annotated[float, msgspec.Meta(ge=0.0, lt=1.0)]


class Decision(Event, tag="decision", frozen=True):
    """The robot's response to an utterance, with every internal choice behind it.

    ``blocks`` holds each sampled block (switching: ``process`` and ``speech``; stepwise:
    ``memory`` (the consistency check), ``motion`` and ``speech``). ``motion`` and
    ``speech`` are what the person sees and hears. ``belief`` is the stepwise consistency
    belief; ``recall_probability``/``verified`` the switching recall check. ``attempt``
    counts re-decisions after corrections within the turn (0 first).
    """

    object: Name
    word: Name
    particle: Name
    blocks: dict[Name, BlockChoice]
    motion: Name
    speech: Name
    belief: Label | None = None
    recall_probability: Probability | None = None
    verified: bool | None = None
    attempt: Count = 0


class ActionValue(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """Q value and selection probability of one action in one state."""

    q: float
    p: Probability


class QSnapshot(Event, tag="q_snapshot", frozen=True):
    """A whole block's table after the update of a reward: ``states[s][a] = (q, p)``."""

    block: Name
    states: dict[StateKey, dict[Name, ActionValue]]


class StateSplit(Event, tag="state_split", frozen=True):
    """Scaffolding detected: ``parent`` of ``block`` became (particle, yes)/(particle, no)."""

    block: Name
    parent: StateKey
    children: tuple[StateKey, ...]
    action: Name
    probability: Probability


class PolicyChange(Event, tag="policy_change", frozen=True):
    """A one-way change of how the learner works (e.g. the memorization policy)."""

    policy: Name
    old: Id
    new: Id
    reason: Text = ""


InputEvent = SessionStart | Perception | Utterance | Reward | Correction | Undo | SessionEnd
DerivedEvent = Decision | QSnapshot | StateSplit | PolicyChange
AnyEvent = (SessionStart | Perception | Utterance | Reward | Correction | Undo | SessionEnd
            | Decision | QSnapshot | StateSplit | PolicyChange)

INPUT_TYPES: Final[tuple[type[Event], ...]] = (
    SessionStart, Perception, Utterance, Reward, Correction, Undo, SessionEnd)
DERIVED_TYPES: Final[tuple[type[Event], ...]] = (Decision, QSnapshot, StateSplit, PolicyChange)
EVENT_TYPES: Final[tuple[type[Event], ...]] = INPUT_TYPES + DERIVED_TYPES

#: The MCAP topic of each event type: one schema per topic.
TOPICS: Final[dict[type[Event], str]] = {
    SessionStart: "/session/start",
    SessionEnd: "/session/end",
    Perception: "/perception",
    Utterance: "/utterance",
    Decision: "/decision",
    Reward: "/reward",
    QSnapshot: "/learner/q",
    StateSplit: "/learner/split",
    PolicyChange: "/learner/policy",
    Correction: "/correction",
    Undo: "/undo",
}

#: The topics of schema v1 files where they differ (read by :mod:`dalog.events.upcast`).
V1_TOPICS: Final[dict[type[Event], str]] = {SessionStart: "/session", SessionEnd: "/session"}


def kind_of(cls: type[Event]) -> str:
    """The tag of an event type (``"decision"``, ...)."""
    tag = cls.__struct_config__.tag
    assert isinstance(tag, str)
    return tag


def schema_name(cls: type[msgspec.Struct]) -> str:
    """The versioned schema name of an event type, e.g. ``dalog.Decision``."""
    return f"dalog.{cls.__name__}"


def is_input(event: Event) -> bool:
    """True for events that are the source of truth (never re-derived)."""
    return isinstance(event, INPUT_TYPES)


def without_seq(event: Event) -> Event:
    """The same event with ``seq`` zeroed, for comparing streams that were renumbered."""
    return msgspec.structs.replace(event, seq=0)
