"""What the paper leaves out, declared: named unknowns with documented ranges.

A persona field marked ``guess:`` that the outcome depends on is an **unknown**: a name,
the participants it applies to (a duration group of one experiment, so that one value is
shared by the group and stays identifiable), a range or a list of choices, and the reason
for that range. The unknowns are data (``dalog/data/unknowns.json``, or any file of the
same form); ``dalog fit`` searches them together with the learner parameters the paper
does not report (``kind: learner``). A value of ``None`` (not searched) leaves the persona
as its file says.

Kinds (how a value changes a persona; :func:`apply`, pure):

================== ======================================================================
``ka_share``       the share of the session's utterances that carry ka (yo and ne share
                   the rest in their file's proportion; every No-count is kept)
``ka_no_share``    the share of the ka utterances that are No-utterances
``reward``         the reward rule (:mod:`dalog.teachers.rules`); a tightening the new rule
                   already punishes is dropped (the rule holds it from the start)
``tightening_targets`` which situations the undocumented tightenings target (a named list
                   of situations; the first ``documented`` tightenings are kept)
``tightening_after`` how many + an undocumented tightening gives before it punishes
``early_no_weight`` the No-density of the first phase relative to the others
``early_until``    where the first phase ends (the second phase's start)
``learner``        a learner parameter (``param``), not a persona field
================== ======================================================================

Bad declarations (no range, a range or choice a persona cannot express, an empty space,
a participant of another group) are one-line :class:`~dalog.errors.ParameterError`\\ s
naming the file, the unknown and the field.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from functools import cache
from importlib import resources
from pathlib import Path
from typing import Final, Literal

import msgspec

from dalog.errors import ParameterError
from dalog.events import ParamValue
from dalog.run.inputs import read_input
from dalog.teachers.persona import Counts, Persona, Phase, Tightening, builtin_personas
from dalog.teachers.persona import with_overrides as _with
from dalog.teachers.rules import RULES, rule_reward

Kind = Literal["ka_share", "ka_no_share", "reward", "tightening_targets",
               "tightening_after", "early_no_weight", "early_until", "learner"]
APPLY_ORDER: Final = ("ka_share", "ka_no_share", "early_until", "early_no_weight",
                      "tightening_targets", "tightening_after", "reward", "learner")
UNKNOWNS_FILE: Final = "unknowns.json"
Situation = tuple[Literal["yes", "no"], str, Literal["nod", "shake", "none"],
                  Literal["nee", "none"]]
Value = float | int | str


class Unknown(msgspec.Struct, frozen=True, forbid_unknown_fields=True, kw_only=True):
    """One declared unknown (see the module doc)."""

    name: str
    experiment: Literal[1, 2]
    kind: Kind
    #: The duration group whose members share the value ("all": the whole experiment).
    group: Literal["short", "middle", "long", "all"] = "all"
    #: The participants it applies to (persona kinds; all of them in ``group``).
    personas: tuple[str, ...] = ()
    #: ``learner``: the learner parameter.
    param: str = ""
    range: tuple[float, float] | None = None
    integer: bool = False
    choices: tuple[str, ...] = ()
    #: ``tightening_targets``: each choice's situations (label, particle, motion, speech).
    targets: dict[str, tuple[Situation, ...]] = msgspec.field(default_factory=dict)
    #: Tightening kinds: the persona's first ``documented`` tightenings are the paper's.
    documented: int = 0
    #: Why this range (the paper's words, or what the persona can express).
    source: str

    def __hash__(self) -> int:  # the dict field makes the generated hash fail
        return hash(self.name)

    def values(self) -> tuple[Value, ...]:
        """The ends of the range (or every choice): what validation tries."""
        if self.choices:
            return self.choices
        assert self.range is not None
        lo, hi = self.range
        return (int(lo), int(hi)) if self.integer else (lo, hi)

    def edge(self, value: Value, tolerance: float = 0.025) -> str | None:
        """"low" / "high" when ``value`` lies within ``tolerance`` of the range's width
        of an end (an optimum there may lie outside the range); None otherwise."""
        if self.range is None or isinstance(value, str):
            return None
        lo, hi = self.range
        width = (hi - lo) * tolerance
        if value <= lo + width:
            return "low"
        if value >= hi - width:
            return "high"
        return None


class Unknowns(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    about: str
    unknowns: tuple[Unknown, ...]

    def of(self, experiment: int, kinds: Sequence[str] | None = None) -> tuple[Unknown, ...]:
        return tuple(u for u in self.unknowns if u.experiment == experiment
                     and (kinds is None or u.kind in kinds))

    def by_name(self) -> dict[str, Unknown]:
        return {u.name: u for u in self.unknowns}


# --------------------------------------------------------------------------- transforms


def _fail(unknown: Unknown, value: Value, persona: Persona, why: str) -> ParameterError:
    return ParameterError(f"unknown '{unknown.name}' = {value!r}: persona '{persona.name}' "
                          f"cannot express it ({why})")


def _largest_remainders(total: int, weights: Sequence[float]) -> list[int]:
    s = sum(weights)
    exact = [total * w / s if s > 0 else total / len(weights) for w in weights]
    base = [math.floor(x) for x in exact]
    order = sorted(range(len(exact)), key=lambda i: (-(exact[i] - base[i]), i))
    for i in order[:total - sum(base)]:
        base[i] += 1
    return base


def _ka_share(p: Persona, u: Unknown, v: float) -> dict[str, object]:
    if "ka" not in p.counts:
        raise _fail(u, v, p, "it has no utterance with ka")
    if not 0.0 <= v <= 1.0:
        raise _fail(u, v, p, "a share lies in [0, 1]")
    ka_total = round(v * p.turns)
    ka = p.counts["ka"]
    others = [k for k in p.counts if k != "ka"]
    rest = p.turns - ka_total
    need = sum(p.counts[k].no for k in others)
    if ka_total < ka.no or rest < need:
        raise _fail(u, v, p, f"{ka_total} ka utterances of {p.turns} leave no room for its "
                             f"{ka.no} No-utterances with ka and {need} with other particles")
    yes = _largest_remainders(rest - need, [p.counts[k].yes for k in others])
    counts = {k: Counts(yes=y, no=p.counts[k].no) for k, y in zip(others, yes, strict=True)}
    counts["ka"] = Counts(yes=ka_total - ka.no, no=ka.no)
    return {"counts": {k: counts[k] for k in p.counts}}


def _ka_no_share(p: Persona, u: Unknown, v: float) -> dict[str, object]:
    if "ka" not in p.counts:
        raise _fail(u, v, p, "it has no utterance with ka")
    if not 0.0 <= v <= 1.0:
        raise _fail(u, v, p, "a share lies in [0, 1]")
    ka = p.counts["ka"]
    total = ka.yes + ka.no
    no = round(v * total)
    return {"counts": {**p.counts, "ka": Counts(yes=total - no, no=no)}}


def _kept(p: Persona, rule: str, tightenings: Sequence[Tightening]) -> list[Tightening]:
    """The tightenings ``rule`` rewards (a tightening turns a + into a -)."""
    return [t for t in tightenings if rule_reward(rule, t.label, t.particle, t.motion,  # type: ignore[arg-type]
                                                  t.speech, p.nee_particles) == 1]


def _reward(p: Persona, u: Unknown, v: str) -> dict[str, object]:
    if v not in RULES:
        raise _fail(u, v, p, f"no reward rule '{v}' (rules: {', '.join(RULES)})")
    return {"reward": v, "tightenings": _kept(p, v, p.tightenings)}


def _targets(p: Persona, u: Unknown, v: str) -> dict[str, object]:
    if v not in u.targets:
        raise _fail(u, v, p, f"no target list '{v}' (lists: {', '.join(u.targets)})")
    kept = list(p.tightenings[:u.documented])
    guessed = p.tightenings[u.documented:]
    after = guessed[0].after if guessed else (kept[0].after if kept else 0)
    seen = {t.situation() for t in kept}
    new = [Tightening(label=s[0], particle=s[1], motion=s[2], speech=s[3], after=after)
           for s in u.targets[v] if tuple(s) not in seen]
    return {"tightenings": _kept(p, p.reward, kept) + _kept(p, p.reward, new)}


def _after(p: Persona, u: Unknown, v: float) -> dict[str, object]:
    if v < 0 or v != int(v):
        raise _fail(u, v, p, "a count of + rewards is a whole number >= 0")
    return {"tightenings": [*p.tightenings[:u.documented],
                            *(msgspec.structs.replace(t, after=int(v))
                              for t in p.tightenings[u.documented:])]}


def _early_weight(p: Persona, u: Unknown, v: float) -> dict[str, object]:
    if len(p.phases) < 2:
        raise _fail(u, v, p, "it has a single phase")
    if not (math.isfinite(v) and v >= 0):
        raise _fail(u, v, p, "a No-density is finite and >= 0")
    return {"phases": [msgspec.structs.replace(p.phases[0], no_weight=v), *p.phases[1:]]}


def _early_until(p: Persona, u: Unknown, v: float) -> dict[str, object]:
    if len(p.phases) < 2:
        raise _fail(u, v, p, "it has a single phase")
    upper = p.phases[2].at if len(p.phases) > 2 else 1.0
    if not 0.0 < v < upper:
        raise _fail(u, v, p, f"the first phase ends inside (0, {upper:g})")
    return {"phases": [p.phases[0], Phase(at=v, no_weight=p.phases[1].no_weight),
                       *p.phases[2:]]}


_TRANSFORMS: Final = {"ka_share": _ka_share, "ka_no_share": _ka_no_share, "reward": _reward,
                      "tightening_targets": _targets, "tightening_after": _after,
                      "early_no_weight": _early_weight, "early_until": _early_until}


def apply(persona: Persona, values: Mapping[Unknown, Value | None]) -> Persona:
    """``persona`` with every unknown that applies to it set to its value (None: as the
    file says), validated. Kinds apply in :data:`APPLY_ORDER` (the tightening kinds see
    the file's tightenings, whose first ``documented`` are the paper's; the reward rule
    comes last and drops what it already punishes)."""
    p = persona
    changed = False
    for u, v in sorted(values.items(), key=lambda kv: APPLY_ORDER.index(kv[0].kind)):
        if v is None or u.kind == "learner" or persona.name not in u.personas:
            continue
        fields = _TRANSFORMS[u.kind](p, u, v)  # type: ignore[operator]
        data = msgspec.to_builtins(fields)
        p = _with(p, data, where=f"unknown '{u.name}' = {v!r} on persona '{persona.name}'")
        changed = True
    if changed:
        note = "; ".join(f"{u.name}={v}" for u, v in values.items()
                         if v is not None and persona.name in u.personas)
        p = msgspec.structs.replace(p, description=f"{p.description} [unknowns: {note}]")
    return p


def learner_values(values: Mapping[Unknown, Value | None], experiment: int
                   ) -> dict[str, ParamValue]:
    """The ``learner`` unknowns' values of one experiment, as parameter overrides."""
    return {u.param: v for u, v in values.items()
            if u.kind == "learner" and u.experiment == experiment and v is not None}


# --------------------------------------------------------------------------- loading


def _bad(where: str, u: Unknown | str, fld: str, why: str) -> ParameterError:
    name = u if isinstance(u, str) else u.name
    return ParameterError(f"{where}: unknown '{name}': field '{fld}' {why}")


def validate(table: Unknowns, where: str = "<unknowns>") -> Unknowns:
    """Every unknown declared well and expressible by every persona it applies to, at
    both ends of its range and for every choice."""
    from dalog.learners import get as get_learner
    from dalog.learners import params_from_mapping
    from dalog.teachers.batch import EXPERIMENT_LEARNER

    personas = builtin_personas()
    seen: set[str] = set()
    for u in table.unknowns:
        if not u.name.strip():
            raise _bad(where, u, "name", "is empty")
        if u.name in seen:
            raise _bad(where, u, "name", "repeats an earlier unknown")
        seen.add(u.name)
        if not u.source.strip():
            raise _bad(where, u, "source", "is empty (say why this range)")
        if u.kind == "tightening_targets" and not u.choices:
            raise _bad(where, u, "choices", "is empty: an empty search space")
        if u.range is None and not u.choices:
            raise _bad(where, u, "range", "is missing (give a range [lo, hi] or choices)")
        if u.range is not None and u.choices:
            raise _bad(where, u, "range", "and 'choices' are both given")
        if u.range is not None:
            lo, hi = u.range
            if not (math.isfinite(lo) and math.isfinite(hi)) or lo >= hi:
                raise _bad(where, u, "range", f"[{lo:g}, {hi:g}] is empty or not finite: "
                                              "an empty search space")
            if u.integer and (lo != int(lo) or hi != int(hi)):
                raise _bad(where, u, "range", "of an integer unknown has a fractional end")
        if len(set(u.choices)) != len(u.choices):
            raise _bad(where, u, "choices", "repeats a choice")
        if u.kind == "learner":
            lrn = EXPERIMENT_LEARNER[u.experiment]
            fields = get_learner(lrn).params_type.__struct_fields__
            if u.param not in fields:
                raise _bad(where, u, "param", f"names no parameter of the {lrn} learner "
                                              f"(its parameters: {', '.join(fields)})")
            for v in u.values():
                try:
                    params_from_mapping(lrn, {u.param: v})
                except ParameterError as exc:
                    raise _bad(where, u, "range" if u.range else "choices",
                               f"holds {v!r}, which the {lrn} learner refuses: {exc}"
                               ) from None
            continue
        if u.param:
            raise _bad(where, u, "param", "belongs to a 'learner' unknown only")
        if not u.personas:
            raise _bad(where, u, "personas", "is empty")
        if u.kind == "tightening_targets":
            missing = [c for c in u.choices if c not in u.targets]
            if missing:
                raise _bad(where, u, "targets", f"has no list for choice '{missing[0]}'")
        for name in u.personas:
            p = personas.get(name)
            if p is None:
                raise _bad(where, u, "personas", f"names unknown persona '{name}'")
            if p.experiment != u.experiment or (u.group != "all" and p.group != u.group):
                raise _bad(where, u, "personas", f"names '{name}' of experiment "
                                                 f"{p.experiment}, group '{p.group}', not "
                                                 f"of experiment {u.experiment}, group "
                                                 f"'{u.group}'")
            for v in u.values():
                try:
                    apply(p, {u: v})
                except ParameterError as exc:
                    raise _bad(where, u, "range" if u.range else "choices",
                               f"is outside what persona '{name}' can express: {exc}"
                               ) from None
    return table


def _decode(raw: bytes, where: str) -> Unknowns:
    try:
        table = msgspec.json.decode(raw, type=Unknowns)
    except (msgspec.ValidationError, msgspec.DecodeError) as exc:
        raise ParameterError(f"{where}: not a valid unknowns file: {exc}") from None
    return validate(table, where)


@cache
def builtin_unknowns() -> Unknowns:
    """The unknowns shipped with dalog (``dalog/data/unknowns.json``)."""
    raw = resources.files("dalog").joinpath("data", UNKNOWNS_FILE).read_bytes()
    return _decode(raw, f"dalog/data/{UNKNOWNS_FILE}")


def load_unknowns(path: str | Path | None = None) -> Unknowns:
    """The built-in unknowns, or a file of the same form."""
    if path is None:
        return builtin_unknowns()
    p = Path(path)
    return _decode(read_input(p, "unknowns", ParameterError), str(p))
