"""What a recording is made of: the typed events, and how they become bytes and back.

Holds: :mod:`.types` (every event as a msgspec Struct, defined once; re-exported here, so
``dalog.events.Decision`` is the public path), :mod:`.codec` (JSON bytes and the JSON
Schemas of ``schemas/``), :mod:`.upcast` (recordings of earlier schema versions read as
today's), :mod:`.schemas` (writing and checking ``schemas/``).

May import: :mod:`dalog.errors` only. Everything else in dalog imports this.
"""

from __future__ import annotations

from dalog.events.types import DERIVED_TYPES as DERIVED_TYPES
from dalog.events.types import EVENT_TYPES as EVENT_TYPES
from dalog.events.types import INPUT_TYPES as INPUT_TYPES
from dalog.events.types import LIMITS as LIMITS
from dalog.events.types import MAX_SAFE_INT as MAX_SAFE_INT
from dalog.events.types import SCHEMA_VERSION as SCHEMA_VERSION
from dalog.events.types import TOPICS as TOPICS
from dalog.events.types import V1_TOPICS as V1_TOPICS
from dalog.events.types import ActionValue as ActionValue
from dalog.events.types import AnyEvent as AnyEvent
from dalog.events.types import BlockChoice as BlockChoice
from dalog.events.types import Correction as Correction
from dalog.events.types import Count as Count
from dalog.events.types import Decision as Decision
from dalog.events.types import DerivedEvent as DerivedEvent
from dalog.events.types import Event as Event
from dalog.events.types import Id as Id
from dalog.events.types import InputEvent as InputEvent
from dalog.events.types import Label as Label
from dalog.events.types import Name as Name
from dalog.events.types import Pair as Pair
from dalog.events.types import ParamName as ParamName
from dalog.events.types import ParamValue as ParamValue
from dalog.events.types import Perception as Perception
from dalog.events.types import PolicyChange as PolicyChange
from dalog.events.types import Probability as Probability
from dalog.events.types import QSnapshot as QSnapshot
from dalog.events.types import Reward as Reward
from dalog.events.types import RngVersion as RngVersion
from dalog.events.types import SessionEnd as SessionEnd
from dalog.events.types import SessionStart as SessionStart
from dalog.events.types import StateKey as StateKey
from dalog.events.types import StateSplit as StateSplit
from dalog.events.types import Text as Text
from dalog.events.types import Undo as Undo
from dalog.events.types import Utterance as Utterance
from dalog.events.types import World as World
from dalog.events.types import is_input as is_input
from dalog.events.types import kind_of as kind_of
from dalog.events.types import schema_name as schema_name
from dalog.events.types import without_seq as without_seq

__all__ = [
    # the event base
    "Event",
    # inputs
    "SessionStart",
    "Perception",
    "Utterance",
    "Reward",
    "Correction",
    "Undo",
    "SessionEnd",
    # derived
    "Decision",
    "QSnapshot",
    "StateSplit",
    "PolicyChange",
    # values inside events
    "Pair",
    "World",
    "BlockChoice",
    "ActionValue",
    # type aliases and constants
    "SCHEMA_VERSION",
    "MAX_SAFE_INT",
    "LIMITS",
    "Name",
    "StateKey",
    "Id",
    "ParamName",
    "Text",
    "Probability",
    "Count",
    "RngVersion",
    "ParamValue",
    "Label",
    "InputEvent",
    "DerivedEvent",
    "AnyEvent",
    "INPUT_TYPES",
    "DERIVED_TYPES",
    "EVENT_TYPES",
    "TOPICS",
    "V1_TOPICS",
    # helpers
    "kind_of",
    "schema_name",
    "is_input",
    "without_seq",
]
