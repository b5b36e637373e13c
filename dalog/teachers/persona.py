"""Personas: a simulated teacher's parameters as data, validated, loaded by name or file.

A :class:`Persona` says how long a session is (``turns``), exactly how many Yes- and
No-utterances it holds per particle (``counts``, summing to ``turns``), how the
No-utterances are spread over the session (``phases``: a relative No-density from a
fraction of the session on), which reward rule judges the robot (``reward``,
:mod:`dalog.teachers.rules`), which situations the teacher tightens after rewarding them
(``tightenings``, :mod:`dalog.teachers._tightening`), recognition errors the operator
corrects, and the paper's own results for that participant (``paper``, Table II cells).

The built-in personas are one JSON file each in ``dalog/data/personas/`` (``P1.json`` ..
``P14.json`` for Experiment 1, ``S1.json`` .. ``S12.json`` for Experiment 2): a newcomer
adds a persona by adding a file. Every field a built-in file sets names its source in
``sources`` (the table, section or figure of the paper, or ``guess: ...`` with the
reason); the loader refuses a built-in file that does not. ``aliases.json`` maps the
names of earlier dalog versions (``staged``, ``tightening``, ...) to participants.

Validation errors are one line naming the file (or persona) and the field.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping
from functools import cache
from importlib import resources
from pathlib import Path
from typing import Annotated, Any, Final, Literal

import msgspec

from dalog.errors import ParameterError
from dalog.events import Label, Name, World
from dalog.run.inputs import read_input
from dalog.teachers.rules import RuleName, rule_reward
from dalog.world import default_world, label
from dalog.world.lexicon import Style

#: The longest session a persona may ask for (a bound checked before any work).
MAX_TURNS: Final = 1_000_000
PERSONA_DIR: Final = "personas"
ALIASES_FILE: Final = "aliases.json"

#: Synthetic timing inside a turn (seconds after the perception): the utterance, and an
#: operator's correction after the utterance (used by :func:`validate_persona`).
UTTERANCE_OFFSET_S: Final = 1.0
CORRECTION_DELAY_S: Final = 0.8

#: Table II's cells (Experiment 1, the switching learner): "<particle> <action>" ->
#: (block, particle, action).
TABLE2_CELLS: Final[Mapping[str, tuple[str, str, str]]] = {
    "yo memorize": ("process", "yo", "memorize"), "yo none": ("speech", "yo", "none"),
    "ne recall": ("process", "ne", "recall"), "ne nee": ("speech", "ne", "nee"),
    "ka recall": ("process", "ka", "recall"), "ka none": ("speech", "ka", "none"),
}

Ratio = Annotated[float, msgspec.Meta(ge=0.0, le=1.0)]
Seconds = Annotated[float, msgspec.Meta(ge=0.0)]
Weight = Annotated[float, msgspec.Meta(ge=0.0)]
Turns = Annotated[int, msgspec.Meta(ge=1, le=MAX_TURNS)]
Count = Annotated[int, msgspec.Meta(ge=0, le=MAX_TURNS)]
Group = Literal["short", "middle", "long"]


class Counts(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """How many Yes- and No-utterances with one particle a session holds."""

    yes: Count
    no: Count


class Phase(msgspec.Struct, frozen=True, forbid_unknown_fields=True, omit_defaults=True):
    """From the fraction ``at`` of the session on, No-utterances have density
    ``no_weight`` relative to the other phases (0: none here while any other place is left).
    ``particles`` pins how many utterances with a particle fall in this phase (exactly;
    Fig. 3(a): P2's first 43 turns hold 16 with ne); the phase's other turns take the
    other particles' utterances (:mod:`dalog.teachers.schedule`)."""

    at: Annotated[float, msgspec.Meta(ge=0.0, lt=1.0)]
    no_weight: Weight
    particles: dict[Name, Count] | None = None

    def __hash__(self) -> int:  # the dict field makes the generated hash fail
        return hash((self.at, self.no_weight, tuple(sorted((self.particles or {}).items()))))


class Tightening(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """A situation and response the teacher rewards + ``after`` times, then punishes."""

    label: Label
    particle: Name
    motion: Literal["nod", "shake", "none"]
    speech: Literal["nee", "none"]
    after: Count

    def situation(self) -> tuple[str, str, str, str]:
        return (self.label, self.particle, self.motion, self.speech)


class Persona(msgspec.Struct, frozen=True, forbid_unknown_fields=True, kw_only=True):
    """A simulated teacher's parameters (see the module doc and docs/MODEL.md)."""

    name: str
    description: str = ""
    #: The paper's experiment (1: switching learner, 2: stepwise) and duration group.
    experiment: Literal[1, 2] | None = None
    group: Group | None = None
    turns: Turns
    #: Per particle, the exact number of Yes- and No-utterances (summing to ``turns``).
    counts: dict[Name, Counts]
    #: The No-density over the session; the first phase starts at 0.
    phases: tuple[Phase, ...] = (Phase(at=0.0, no_weight=1.0),)
    reward: RuleName
    tightenings: tuple[Tightening, ...] = ()
    #: P(the system first sees another object); the operator corrects it.
    perception_error: Ratio = 0.0
    #: P(the system first hears another (word, particle)); the operator corrects it.
    utterance_error: Ratio = 0.0
    #: P(the person presses the other button than the rule says).
    reward_noise: Ratio = 0.0
    #: Particles after which a Yes-utterance deserves ``nee``.
    nee_particles: tuple[Name, ...] = ("ne",)
    #: Relative frequency of the written style of the utterance text.
    styles: dict[Style, Weight] = msgspec.field(
        default_factory=lambda: {"romaji": 1.0, "kana": 1.0})
    #: Turn duration (seconds), drawn uniformly in [min, max].
    turn_seconds: tuple[Seconds, Seconds] = (4.0, 6.0)
    #: Reward latency after the (last) decision's input: min + (max - min) * u**2.
    latency_seconds: tuple[Seconds, Seconds] = (0.3, 1.8)
    #: The paper's results for this participant (Table II cells, :data:`TABLE2_CELLS`).
    paper: dict[str, Ratio] = msgspec.field(default_factory=dict)
    #: Where each field's value comes from: the paper (table, section, figure) or a guess.
    sources: dict[str, str] = msgspec.field(default_factory=dict)

    def __hash__(self) -> int:  # dict fields make the generated hash fail
        return hash(msgspec.json.encode(self))

    def phase_of(self, turn: int) -> int:
        """The index of the phase ``turn`` (1-based) falls in."""
        x = (turn - 1) / self.turns
        index = 0
        for i, ph in enumerate(self.phases):
            if ph.at <= x:
                index = i
        return index

    def no_total(self) -> int:
        return sum(c.no for c in self.counts.values())

    def phase_turns(self) -> list[int]:
        """How many turns each phase holds."""
        out = [0] * len(self.phases)
        for t in range(1, self.turns + 1):
            out[self.phase_of(t)] += 1
        return out


FIELDS: Final = tuple(f.name for f in msgspec.structs.fields(Persona))


def _fail(where: str, fld: str, message: str) -> ParameterError:
    return ParameterError(f"{where}: field '{fld}' {message}")


def validate_persona(persona: Persona, world: World | None = None,
                     where: str = "<persona>") -> Persona:
    """Check a persona against ``world``; a ParameterError naming ``where`` and the field."""
    world = default_world() if world is None else world
    if not persona.name.strip():
        raise _fail(where, "name", "is empty")
    _check_counts(persona, world, where)
    _check_phases(persona, where)
    seen: set[tuple[str, str, str, str]] = set()
    for i, tg in enumerate(persona.tightenings):
        fld = f"tightenings[{i}]"
        if tg.particle not in world.particles:
            raise _fail(where, f"{fld}.particle", f"names unknown particle '{tg.particle}'")
        if tg.situation() in seen:
            raise _fail(where, fld, "repeats the situation of an earlier tightening")
        seen.add(tg.situation())
        if rule_reward(persona.reward, tg.label, tg.particle, tg.motion, tg.speech,
                       persona.nee_particles) != 1:
            raise _fail(where, fld, f"names a response the rule '{persona.reward}' already "
                                    "punishes (a tightening turns a + into a -)")
    for p in persona.nee_particles:
        if p not in world.particles:
            raise _fail(where, "nee_particles", f"names unknown particle '{p}'")
    if not any(math.isfinite(w) and w > 0 for w in persona.styles.values()):
        raise _fail(where, "styles", "gives no style a positive weight")
    for fld in ("turn_seconds", "latency_seconds"):
        lo, hi = getattr(persona, fld)
        if lo > hi:
            raise _fail(where, fld, f"has min {lo} above max {hi}")
    budget = UTTERANCE_OFFSET_S + CORRECTION_DELAY_S + persona.latency_seconds[1]
    if budget >= persona.turn_seconds[0]:
        raise _fail(where, "latency_seconds", f"max {persona.latency_seconds[1]} s does not "
                                              f"fit in the shortest turn "
                                              f"({persona.turn_seconds[0]} s)")
    for cell in persona.paper:
        if cell not in TABLE2_CELLS:
            raise _fail(where, f"paper.{cell}", f"is not a Table II cell (cells: "
                                                f"{', '.join(TABLE2_CELLS)})")
    for key in persona.sources:
        if key not in FIELDS:
            raise _fail(where, f"sources.{key}", "names no persona field")
    return persona


def _check_counts(persona: Persona, world: World, where: str) -> None:
    for particle in persona.counts:
        if particle not in world.particles:
            raise _fail(where, f"counts.{particle}", f"names unknown particle '{particle}' "
                                                     f"(known: {', '.join(world.particles)})")
    total = sum(c.yes + c.no for c in persona.counts.values())
    if total != persona.turns:
        raise _fail(where, "counts", f"sum to {total} utterances, but 'turns' is "
                                     f"{persona.turns} (they must agree)")
    for lab, want in (("yes", any(c.yes for c in persona.counts.values())),
                      ("no", persona.no_total() > 0)):
        if want and not any(label(world, o, w) == lab for o in world.objects
                            for w in world.words):
            raise _fail(where, "counts", f"asks for {lab.capitalize()}-utterances but the "
                                         f"world '{world.name}' has no such pair")


def _check_phases(persona: Persona, where: str) -> None:
    if not persona.phases:
        raise _fail(where, "phases", "is empty")
    if persona.phases[0].at != 0.0:
        raise _fail(where, "phases[0].at", f"must be 0, got {persona.phases[0].at}")
    for i in range(1, len(persona.phases)):
        if persona.phases[i].at <= persona.phases[i - 1].at:
            raise _fail(where, f"phases[{i}].at", "must exceed the previous phase's")
    for i, ph in enumerate(persona.phases):
        if not math.isfinite(ph.no_weight):
            raise _fail(where, f"phases[{i}].no_weight", "must be finite")
    _check_pins(persona, where)


def _check_pins(persona: Persona, where: str) -> None:
    """Pinned particle counts fit their phase and the session's counts, and each pinned
    phase's other turns can be filled by the other particles."""
    pinned = {p: 0 for p in persona.counts}
    lengths = persona.phase_turns()
    free = {p: c.yes + c.no for p, c in persona.counts.items()}
    for i, ph in enumerate(persona.phases):
        for p, n in (ph.particles or {}).items():
            if p not in persona.counts:
                raise _fail(where, f"phases[{i}].particles.{p}", "names a particle the "
                                                                 "counts do not have")
            pinned[p] += n
            free[p] -= n
    for p, n in pinned.items():
        total = persona.counts[p].yes + persona.counts[p].no
        if n > total:
            raise _fail(where, "phases", f"pin {n} utterances with {p} but counts hold "
                                         f"{total}")
    used = 0
    for i, ph in enumerate(persona.phases):
        if not ph.particles:
            continue
        fill = lengths[i] - sum(ph.particles.values())
        if fill < 0:
            raise _fail(where, f"phases[{i}].particles", f"pin {sum(ph.particles.values())}"
                                                         f" utterances in {lengths[i]} turns")
        room = sum(n for p, n in free.items() if p not in ph.particles) - used
        if fill > room:
            raise _fail(where, f"phases[{i}].particles", f"leave {fill} turns that the other "
                                                         f"particles' {room} utterances "
                                                         "cannot fill")
        used += fill


# --------------------------------------------------------------------------- loading


def _decode(data: Any, where: str, world: World | None) -> Persona:
    try:
        persona = msgspec.convert(data, type=Persona)
    except msgspec.ValidationError as exc:
        raise ParameterError(f"{where}: not a valid persona: {exc}") from None
    return validate_persona(persona, world, where)


def _check_sources(data: Mapping[str, Any], where: str) -> None:
    """A built-in file names a source for every field it sets."""
    sources = data.get("sources", {})
    for key in data:
        if key in ("name", "description", "sources"):
            continue
        text = sources.get(key, "") if isinstance(sources, dict) else ""
        if not isinstance(text, str) or not text.strip():
            raise ParameterError(f"{where}: field '{key}' names no source (add "
                                 f"'sources.{key}': the paper's table/section/figure, or "
                                 "'guess: <why>')")


def _natural(name: str) -> tuple[str, int, str]:
    m = re.fullmatch(r"([A-Za-z]*)(\d+)(.*)", name)
    return (m.group(1), int(m.group(2)), m.group(3)) if m else (name, -1, "")


@cache
def builtin_personas() -> dict[str, Persona]:
    """The personas shipped with dalog, by name (P1..P14, then S1..S12)."""
    folder = resources.files("dalog").joinpath("data", PERSONA_DIR)
    out: dict[str, Persona] = {}
    files = sorted((f for f in folder.iterdir() if f.name.endswith(".json")
                    and f.name != ALIASES_FILE), key=lambda f: _natural(f.name))
    for f in files:
        where = f"dalog/data/{PERSONA_DIR}/{f.name}"
        try:
            data = msgspec.json.decode(f.read_bytes(), type=dict[str, Any])
        except (msgspec.ValidationError, msgspec.DecodeError) as exc:
            raise ParameterError(f"{where}: not a valid persona: {exc}") from None
        _check_sources(data, where)
        persona = _decode(data, where, None)
        if persona.name in out:
            raise ParameterError(f"{where}: field 'name' repeats persona '{persona.name}'")
        out[persona.name] = persona
    return out


class _Aliases(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    about: str
    aliases: dict[str, str]


@cache
def aliases() -> dict[str, str]:
    """Names of earlier dalog versions -> the participant persona they now stand for."""
    where = f"dalog/data/{PERSONA_DIR}/{ALIASES_FILE}"
    raw = resources.files("dalog").joinpath("data", PERSONA_DIR, ALIASES_FILE).read_bytes()
    try:
        table = msgspec.json.decode(raw, type=_Aliases).aliases
    except (msgspec.ValidationError, msgspec.DecodeError) as exc:
        raise ParameterError(f"{where}: not a valid alias file: {exc}") from None
    for alias, target in table.items():
        if target not in builtin_personas():
            raise ParameterError(f"{where}: alias '{alias}' names unknown persona '{target}'")
    return table


def participant_names(experiment: int | None = None) -> tuple[str, ...]:
    """The built-in participant personas (of one experiment, or all)."""
    return tuple(n for n, p in builtin_personas().items()
                 if experiment is None or p.experiment == experiment)


def persona_names() -> tuple[str, ...]:
    """Every name ``--teacher`` accepts: the participants, then the aliases."""
    return participant_names() + tuple(aliases())


def example_personas() -> tuple[str, ...]:
    """The aliases, one persona per kind of teacher (the files of ``recordings/``)."""
    return tuple(aliases())


def persona_to_json(persona: Persona) -> bytes:
    """A persona as a JSON file's bytes (what :func:`load_persona` reads)."""
    return msgspec.json.format(msgspec.json.encode(persona), indent=2) + b"\n"


def scaled_counts(persona: Persona, turns: int) -> dict[str, Counts]:
    """``persona``'s counts scaled to ``turns`` utterances (largest remainders; ties go to
    the earlier particle, Yes before No), summing exactly to ``turns``."""
    cells = [(p, lab, getattr(c, lab)) for p, c in persona.counts.items()
             for lab in ("yes", "no")]
    exact = [n * turns / persona.turns for _, _, n in cells]
    base = [math.floor(x) for x in exact]
    order = sorted(range(len(cells)), key=lambda i: (-(exact[i] - base[i]), i))
    for i in order[:turns - sum(base)]:
        base[i] += 1
    out: dict[str, dict[str, int]] = {p: {} for p in persona.counts}
    for (p, lab, _), n in zip(cells, base, strict=True):
        out[p][lab] = n
    return {p: Counts(**v) for p, v in out.items()}


def _scaled_pins(persona: Persona, counts: Mapping[str, Counts], turns: int
                 ) -> list[dict[str, Any]]:
    """``persona``'s phases with every pinned count scaled to ``turns`` (rounded, at most
    the particle's scaled utterances and the phase's scaled turns)."""
    scaled = msgspec.structs.replace(persona, turns=turns, counts=dict(counts))
    lengths = scaled.phase_turns()
    out = []
    for i, ph in enumerate(persona.phases):
        row: dict[str, Any] = {"at": ph.at, "no_weight": ph.no_weight}
        if ph.particles:
            room = lengths[i]
            pins = {}
            for p, n in ph.particles.items():
                c = counts[p]
                pins[p] = min(round(n * turns / persona.turns), c.yes + c.no, room)
                room -= pins[p]
            others = sum(c.yes + c.no for p, c in counts.items() if p not in pins)
            for p in pins:  # rounding left turns the other particles cannot fill
                c = counts[p]
                extra = min(max(room - others, 0), c.yes + c.no - pins[p])
                pins[p] += extra
                room -= extra
            row["particles"] = pins
        out.append(row)
    return out


def with_overrides(persona: Persona, overrides: Mapping[str, Any], world: World | None = None,
                   where: str | None = None) -> Persona:
    """``persona`` with top-level fields replaced (e.g. ``{"turns": 300}``), validated.

    A new ``turns`` without new ``counts`` scales the counts to it (:func:`scaled_counts`),
    and any pinned phase counts with them.
    """
    where = where or f"persona '{persona.name}' overrides"
    data = msgspec.to_builtins(persona)
    for key, value in overrides.items():
        if key not in data:
            raise ParameterError(f"{where}: unknown persona field '{key}' (known: "
                                 f"{', '.join(data)})")
        data[key] = value
    if "turns" in overrides and "counts" not in overrides:
        turns = overrides["turns"]
        if isinstance(turns, int) and not isinstance(turns, bool) and 1 <= turns <= MAX_TURNS:
            counts = scaled_counts(persona, turns)
            data["counts"] = msgspec.to_builtins(counts)
            if "phases" not in overrides and any(ph.particles for ph in persona.phases):
                data["phases"] = _scaled_pins(persona, counts, turns)
            data["sources"] = {**persona.sources, "counts": persona.sources.get(
                "counts", "") + f" (scaled from {persona.turns} to {turns} utterances)"}
    return _decode(data, where, world)


def load_persona(name_or_path: str | Path, overrides: Mapping[str, Any] | None = None,
                 world: World | None = None) -> Persona:
    """A built-in persona (or alias) by name, or a persona JSON file, then overrides."""
    key = str(name_or_path)
    builtins = builtin_personas()
    key = aliases().get(key, key) if isinstance(name_or_path, str) else key
    if isinstance(name_or_path, str) and key in builtins:
        persona = builtins[key]
        if world is not None:
            validate_persona(persona, world, f"persona '{key}'")
    else:
        p = Path(name_or_path)
        if not p.suffix and not p.exists():
            raise ParameterError(f"unknown persona '{key}' (known: "
                                 f"{', '.join(persona_names())}; or give a .json file)")
        raw = read_input(p, "persona", ParameterError)
        try:
            data = msgspec.json.decode(raw)
        except msgspec.DecodeError as exc:
            raise ParameterError(f"{p}: not a valid persona: {exc}") from None
        persona = _decode(data, str(p), world)
    if overrides:
        persona = with_overrides(persona, overrides, world)
    return persona
