"""Simulated teachers: seeded, pure programs that play the person's side of a session.

A :class:`Persona` is data (shipped in ``dalog/data/personas.json``, or a lab's own JSON
file): how long the session is, and per :class:`Stage` (from a turn on) how often each
particle is used, how often an utterance with that particle is a No-utterance, and which
reward rule judges the robot. A :class:`Teacher` is a persona with a seed:

* :meth:`Teacher.plan` ``(turn) -> TurnPlan``: what is shown, what is said (the text is
  written by :func:`dalog.lexicon.surface`), whether the system first mis-recognises the
  object or the utterance (then the operator corrects it before the reward), the reward
  latency and the turn's duration.
* :meth:`Teacher.reward` ``(plan, motion, speech) -> +1 | -1``: the stage's rule applied
  to the true situation (label, particle) and the robot's response.

Both are pure functions of (persona, seed, turn, inputs): every random choice is a keyed
hash of (seed, turn, purpose) mapped to [0, 1) (:func:`draw`), in a ``teacher/`` domain so
it never coincides with the learner's draws. No clock, no I/O (except reading the packaged
persona file), no global random state.

Reward rules (``label`` is the ground truth of the utterance, ``particle`` its particle):

========= ============================================= ==============================
rule      Yes-utterance: + when                          No-utterance: + when
========= ============================================= ==============================
lenient   motion is ``nod`` or speech is ``nee``         motion is ``shake``
motion    ``nod``; or no motion with ``nee`` after a     ``shake``
          nee particle (``ne``)
strict    ``nod``, and ``nee`` after a nee particle,     ``shake`` and no speech
          no speech otherwise
========= ============================================= ==============================

``lenient`` is the first stage of participant S1 (Sec. III-C: no motion with ``nee`` to
a Yes-question rewarded +, later -). ``motion`` is how Experiment 2's participants are
described (Sec. III-D-1: + for a nod, - for no motion or a shake; speech counts only
without motion); the Experiment 2 personas use it as their final criterion. ``strict``
is the full criterion of Sec. II-A (nod for yo; nod and nee for ne; nod or shake by the
facts for ka; no nee otherwise), which Experiment 1's speech results (Table II: no speech
learned for yo and ka) imply; the Experiment 1 persona (``staged``) uses it.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import cache
from importlib import resources
from pathlib import Path
from typing import Annotated, Any, Final, Literal

import msgspec

from dalog.errors import ParameterError
from dalog.events import Label, Name, World
from dalog.lexicon import STYLES, Lexicon, Style, default_lexicon, surface, surfaces
from dalog.rng import Domain
from dalog.world import default_world, label

PERSONAS_FILE: Final = "personas.json"

RuleName = Literal["lenient", "motion", "strict"]
RULES: Final[tuple[RuleName, ...]] = ("lenient", "motion", "strict")
RewardValue = Literal[1, -1]

Ratio = Annotated[float, msgspec.Meta(ge=0.0, le=1.0)]
Seconds = Annotated[float, msgspec.Meta(ge=0.0)]
Turn = Annotated[int, msgspec.Meta(ge=1)]

#: Synthetic timing inside a turn (seconds after the perception): the utterance, and an
#: operator's correction after the utterance. The reward follows the last of them by the
#: drawn latency; the next turn starts after the drawn turn duration.
UTTERANCE_OFFSET_S: Final = 1.0
CORRECTION_DELAY_S: Final = 0.8



# --------------------------------------------------------------------------- randomness


#: The teacher's draws: a domain of their own, its frequent purposes four to a Philox call.
TEACHER_DRAWS: Final = Domain("teacher", 2, (
    "particle", "no", "object", "word",
    "text.style", "text.variant", "latency", "duration",
    "misrecognise.perception", "misrecognise.utterance", "reward.noise", "misrecognise.object",
    "misrecognise.combo", "misrecognise.text.variant", "epoch",
))


def draw(seed: int, turn: int, purpose: str) -> float:
    """A uniform float in [0, 1), a pure function of (seed, turn, purpose).

    :data:`TEACHER_DRAWS` (:mod:`dalog.rng` v2, the teacher's own domain).
    """
    return TEACHER_DRAWS.uniform(seed, turn, purpose)


def _pick(u: float, weights: Mapping[Any, float], order: tuple[str, ...]) -> str:
    """The first name (in ``order``) whose cumulative weight exceeds ``u * total``."""
    items = [(n, weights.get(n, 0.0)) for n in order if weights.get(n, 0.0) > 0.0]
    total = sum(w for _, w in items)
    acc = 0.0
    for name, weight in items:
        acc += weight
        if u * total < acc:
            return name
    return items[-1][0]


# --------------------------------------------------------------------------- persona


class Stage(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """The teacher's behaviour from turn ``start`` on (until the next stage)."""

    start: Turn
    #: P(No-utterance | particle); a particle left out never gets No-utterances.
    no_ratio: dict[Name, float]
    #: Relative frequency of each particle; a particle left out is never used.
    particle_mix: dict[Name, float]
    reward: RuleName


class Persona(msgspec.Struct, frozen=True, forbid_unknown_fields=True, kw_only=True):
    """A simulated teacher's parameters (see the module doc and ``personas.json``)."""

    name: str
    description: str = ""
    turns: Turn
    stages: tuple[Stage, ...]
    #: P(the system first sees another object); the operator corrects it.
    perception_error: Ratio = 0.0
    #: P(the system first hears another (word, particle)); the operator corrects it.
    utterance_error: Ratio = 0.0
    #: P(the person presses the other button than the rule says).
    reward_noise: Ratio = 0.0
    #: Particles after which a Yes-utterance deserves ``nee``.
    nee_particles: tuple[Name, ...] = ("ne",)
    #: Relative frequency of the written style of the utterance text.
    styles: dict[Style, float] = msgspec.field(
        default_factory=lambda: {"romaji": 1.0, "kana": 1.0})
    #: Turn duration (seconds), drawn uniformly in [min, max].
    turn_seconds: tuple[Seconds, Seconds] = (4.0, 6.0)
    #: Reward latency after the (last) decision's input: min + (max - min) * u**2.
    latency_seconds: tuple[Seconds, Seconds] = (0.3, 1.8)

    def __hash__(self) -> int:  # dict fields make the generated hash fail
        return hash(msgspec.json.encode(self))

    def stage_index(self, turn: int) -> int:
        """The index of the stage in force on ``turn``."""
        index = 0
        for i, st in enumerate(self.stages):
            if st.start <= turn:
                index = i
        return index

    def stage(self, turn: int) -> Stage:
        return self.stages[self.stage_index(turn)]


def validate_persona(persona: Persona, world: World | None = None,
                     where: str = "<persona>") -> Persona:
    """Check a persona against ``world``; ParameterError naming ``where`` and the field."""
    world = default_world() if world is None else world

    def fail(fld: str, message: str) -> ParameterError:
        return ParameterError(f"{where}: field '{fld}' {message}")

    if not persona.name:
        raise fail("name", "is empty")
    if not persona.stages:
        raise fail("stages", "is empty")
    if persona.stages[0].start != 1:
        raise fail("stages[0].start", f"must be 1, got {persona.stages[0].start}")
    for i, st in enumerate(persona.stages):
        if i and st.start <= persona.stages[i - 1].start:
            raise fail(f"stages[{i}].start", f"must exceed the previous stage's start "
                                             f"{persona.stages[i - 1].start}, got {st.start}")
        for fld in ("no_ratio", "particle_mix"):
            table: dict[str, float] = getattr(st, fld)
            unknown = [p for p in table if p not in world.particles]
            if unknown:
                raise fail(f"stages[{i}].{fld}", f"names unknown particle '{unknown[0]}' "
                                                 f"(known: {', '.join(world.particles)})")
            top = 1.0 if fld == "no_ratio" else math.inf
            for particle, value in table.items():
                if not 0.0 <= value <= top:
                    raise fail(f"stages[{i}].{fld}.{particle}",
                               f"must be in [0, {top:g}], got {value}")
        if sum(st.particle_mix.values()) <= 0.0:
            raise fail(f"stages[{i}].particle_mix", "gives no particle a positive weight")
        for particle, ratio in st.no_ratio.items():
            if ratio > 0.0 and not _has_label(world, "no"):
                raise fail(f"stages[{i}].no_ratio.{particle}",
                           "asks for No-utterances but the world has no untrue pair")
    for p in persona.nee_particles:
        if p not in world.particles:
            raise fail("nee_particles", f"names unknown particle '{p}'")
    for style, weight in persona.styles.items():
        if not 0.0 <= weight < math.inf:
            raise fail(f"styles.{style}", f"must be a weight >= 0, got {weight}")
    if sum(persona.styles.values()) <= 0.0:
        raise fail("styles", "gives no style a positive weight")
    for fld in ("turn_seconds", "latency_seconds"):
        lo, hi = getattr(persona, fld)
        if lo > hi:
            raise fail(fld, f"has min {lo} above max {hi}")
    budget = UTTERANCE_OFFSET_S + CORRECTION_DELAY_S + persona.latency_seconds[1]
    if budget >= persona.turn_seconds[0]:
        raise fail("latency_seconds", f"max {persona.latency_seconds[1]} s does not fit in "
                                      f"the shortest turn ({persona.turn_seconds[0]} s)")
    return persona


def _has_label(world: World, want: Label) -> bool:
    return any(label(world, o, w) == want for o in world.objects for w in world.words)


def _decode_persona(data: Any, where: str, world: World | None) -> Persona:
    try:
        persona = msgspec.convert(data, type=Persona)
    except msgspec.ValidationError as exc:
        raise ParameterError(f"{where}: not a valid persona: {exc}") from None
    return validate_persona(persona, world, where)


@cache
def builtin_personas() -> dict[str, Persona]:
    """The personas shipped with dalog, by name (in file order)."""
    where = f"dalog/data/{PERSONAS_FILE}"
    raw = resources.files("dalog").joinpath("data", PERSONAS_FILE).read_bytes()
    try:
        items = msgspec.json.decode(raw, type=list[dict[str, Any]])
    except (msgspec.ValidationError, msgspec.DecodeError) as exc:
        raise ParameterError(f"{where}: not a valid persona list: {exc}") from None
    out: dict[str, Persona] = {}
    for i, item in enumerate(items):
        persona = _decode_persona(item, f"{where}[{i}]", None)
        out[persona.name] = persona
    return out


def persona_names() -> tuple[str, ...]:
    """Names of the built-in personas."""
    return tuple(builtin_personas())


def persona_to_json(persona: Persona) -> bytes:
    """A persona as a JSON file's bytes (what :func:`load_persona` reads)."""
    return msgspec.json.format(msgspec.json.encode(persona), indent=2) + b"\n"


def with_overrides(persona: Persona, overrides: Mapping[str, Any], world: World | None = None,
                   where: str | None = None) -> Persona:
    """``persona`` with top-level fields replaced (e.g. ``{"turns": 300}``), validated."""
    where = where or f"persona '{persona.name}' overrides"
    data = msgspec.to_builtins(persona)
    for key, value in overrides.items():
        if key not in data:
            raise ParameterError(f"{where}: unknown persona field '{key}' (known: "
                                 f"{', '.join(data)})")
        data[key] = value
    return _decode_persona(data, where, world)


def load_persona(name_or_path: str | Path, overrides: Mapping[str, Any] | None = None,
                 world: World | None = None) -> Persona:
    """A built-in persona by name, or a persona JSON file (one object), then overrides."""
    key = str(name_or_path)
    builtins = builtin_personas()
    if isinstance(name_or_path, str) and key in builtins:
        persona = builtins[key]
        if world is not None:
            validate_persona(persona, world, f"persona '{key}'")
    else:
        p = Path(name_or_path)
        if not p.suffix and not p.exists():
            raise ParameterError(f"unknown persona '{key}' (known: {', '.join(builtins)}; "
                                 "or give a .json file)")
        try:
            raw = p.read_bytes()
        except OSError as exc:
            raise ParameterError(f"{p}: cannot read persona file: {exc.strerror}") from None
        try:
            data = msgspec.json.decode(raw)
        except msgspec.DecodeError as exc:
            raise ParameterError(f"{p}: not a valid persona: {exc}") from None
        persona = _decode_persona(data, str(p), world)
    if overrides:
        persona = with_overrides(persona, overrides, world)
    return persona


# --------------------------------------------------------------------------- rules


def rule_reward(rule: RuleName, lab: Label, particle: str, motion: str, speech: str,
                nee_particles: tuple[str, ...] = ("ne",)) -> RewardValue:
    """The reward a rule gives a response (motion, speech) to a (label, particle) situation.

    ``motion`` is ``nod``/``shake``/``none``, ``speech`` ``nee``/``none`` (the learners'
    action names). See the module doc for the table.
    """
    wants_nee = lab == "yes" and particle in nee_particles
    if lab == "no":
        ok = motion == "shake" and (rule != "strict" or speech == "none")
    elif rule == "lenient":
        ok = motion == "nod" or speech == "nee"
    elif rule == "motion":
        ok = motion == "nod" or (motion == "none" and speech == "nee" and wants_nee)
    else:
        ok = motion == "nod" and speech == ("nee" if wants_nee else "none")
    return 1 if ok else -1


# --------------------------------------------------------------------------- teacher


class Misrecognition(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """What the system first got on a turn when perception or speech recognition erred.

    ``target`` says which input was wrong; the others fields are the input as first
    received (for ``perception`` the wrong ``object`` and the true utterance; for
    ``utterance`` the true object and a wrong (word, particle, text)), and ``label`` its
    ground truth. The operator then issues a Correction with the plan's true values.
    """

    target: Literal["perception", "utterance"]
    object: Name
    word: Name
    particle: Name
    text: str
    label: Label


class TurnPlan(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """What the teacher does on one turn (the true situation, after any correction)."""

    turn: int
    stage: int
    object: Name
    word: Name
    particle: Name
    label: Label
    text: str
    misrecognition: Misrecognition | None
    latency_s: float
    duration_s: float


@dataclass(frozen=True)
class Teacher:
    """A persona with a seed (and the world and lexicon it speaks)."""

    persona: Persona
    seed: int
    world: World = field(default_factory=default_world)
    lexicon: Lexicon = field(default_factory=default_lexicon)

    def __post_init__(self) -> None:
        if not 0 <= self.seed < 2**63:
            raise ParameterError(f"teacher seed must be in [0, 2**63), got {self.seed}")

    def _u(self, turn: int, purpose: str) -> float:
        return draw(self.seed, turn, purpose)

    def _choose_word(self, turn: int, obj: str, want: Label, purpose: str) -> str:
        words = [w for w in self.world.words if label(self.world, obj, w) == want]
        if not words:  # e.g. an object that every word is true of: say anything
            words = list(self.world.words)
        return words[int(self._u(turn, purpose) * len(words))]

    def _text(self, turn: int, word: str, particle: str, purpose: str) -> str:
        # The style is drawn once per turn, so a mis-recognised text is written alike.
        style = _pick(self._u(turn, "text.style"), self.persona.styles, STYLES)
        variant = int(self._u(turn, f"{purpose}.variant") * (1 << 20))
        return surface(word, particle, style, variant, self.lexicon)  # type: ignore[arg-type]

    def plan(self, turn: int) -> TurnPlan:
        """The teacher's turn ``turn`` (>= 1): object shown, utterance, recognition error."""
        if turn < 1:
            raise ParameterError(f"turn must be >= 1, got {turn}")
        p = self.persona
        index = p.stage_index(turn)
        st = p.stages[index]
        world = self.world
        particle = _pick(self._u(turn, "particle"), st.particle_mix, world.particles)
        is_no = self._u(turn, "no") < st.no_ratio.get(particle, 0.0)
        obj = world.objects[int(self._u(turn, "object") * len(world.objects))]
        word = self._choose_word(turn, obj, "no" if is_no else "yes", "word")
        text = self._text(turn, word, particle, "text")
        mis: Misrecognition | None = None
        if len(world.objects) > 1 and self._u(turn, "misrecognise.perception") < \
                p.perception_error:
            others = [o for o in world.objects if o != obj]
            wrong = others[int(self._u(turn, "misrecognise.object") * len(others))]
            mis = Misrecognition(target="perception", object=wrong, word=word,
                                 particle=particle, text=text,
                                 label=label(world, wrong, word))
        elif self._u(turn, "misrecognise.utterance") < p.utterance_error:
            # A recognition error gets one of the two slots wrong: the word or the particle.
            combos = [(w, q) for w in world.words for q in world.particles
                      if (w == word) != (q == particle)]
            if combos:
                w2, q2 = combos[int(self._u(turn, "misrecognise.combo") * len(combos))]
                mis = Misrecognition(target="utterance", object=obj, word=w2, particle=q2,
                                     text=self._text(turn, w2, q2, "misrecognise.text"),
                                     label=label(world, obj, w2))
        lo, hi = p.latency_seconds
        latency = lo + (hi - lo) * self._u(turn, "latency") ** 2
        tlo, thi = p.turn_seconds
        duration = tlo + (thi - tlo) * self._u(turn, "duration")
        return TurnPlan(turn=turn, stage=index, object=obj, word=word, particle=particle,
                        label=label(world, obj, word), text=text, misrecognition=mis,
                        latency_s=latency, duration_s=duration)

    def reward(self, plan: TurnPlan, motion: str, speech: str) -> RewardValue:
        """The + or - for the robot's (final) response on ``plan``'s turn."""
        p = self.persona
        value = rule_reward(p.stage(plan.turn).reward, plan.label, plan.particle, motion,
                            speech, p.nee_particles)
        if p.reward_noise > 0.0 and self._u(plan.turn, "reward.noise") < p.reward_noise:
            return -1 if value == 1 else 1
        return value


def make_teacher(persona: str | Path | Persona, seed: int, *, overrides: Mapping[str, Any] | None
            = None, world: World | None = None, lexicon: Lexicon | None = None) -> Teacher:
    """A Teacher from a persona (name, file or Persona), with optional overrides."""
    w = default_world() if world is None else world
    if isinstance(persona, Persona):
        per = validate_persona(persona, w, f"persona '{persona.name}'")
        if overrides:
            per = with_overrides(per, overrides, w)
    else:
        per = load_persona(persona, overrides, w)
    lex = default_lexicon() if lexicon is None else lexicon
    for word in w.words:
        for particle in w.particles:
            for style, weight in per.styles.items():
                if weight > 0.0 and not surfaces(word, particle, style, lex):
                    raise ParameterError(f"lexicon '{lex.name}' cannot write ({word}, "
                                         f"{particle}) in style {style}")
    return Teacher(persona=per, seed=seed, world=w, lexicon=lex)


__all__ = [
    "RULES",
    "Misrecognition",
    "Persona",
    "RuleName",
    "Stage",
    "Teacher",
    "TurnPlan",
    "builtin_personas",
    "draw",
    "load_persona",
    "make_teacher",
    "persona_names",
    "persona_to_json",
    "rule_reward",
    "validate_persona",
    "with_overrides",
]
