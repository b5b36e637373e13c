"""What a simulated teacher says on every turn: the exact-count schedule of a session.

A persona's ``counts`` fix how many Yes- and No-utterances with each particle a session
holds; the schedule decides *when* each comes, as a pure function of (persona, world,
seed), computed for an array of seeds at once (the scalar teacher asks for one seed):

1. **Particles**: the multiset of particles (``counts``) in a random order: turn ``t``
   gets the ``k``-th item when its draw ``order`` is the ``k``-th smallest of the session
   (ties by turn).
2. **No-utterances**: for each particle, which of its utterances are the No-utterances is
   a weighted sample without replacement (Efraimidis-Spirakis): each utterance of the
   particle has the key ``log(u) / w`` (``u``: the draw ``no``, ``w``: the ``no_weight``
   of the turn's phase) and the ``counts[p].no`` largest keys are the No-utterances (ties
   to the earlier turn). A phase of weight 0 gets No-utterances only when the other
   phases have too few utterances of that particle (then those with the largest ``u``
   first).
3. **Object and word**: the object is drawn (``object``) among the objects that have a
   word of the utterance's label, the word (``word``) among that object's words of that
   label (``dalog/data/world.json``: a No-utterance with an apple says "banana").

So a session has exactly the persona's counts, whatever the seed. The draws are
:data:`TEACHER_DRAWS` (:mod:`dalog.learners.rng` v2, the teacher's own domain, so they never
coincide with the learner's); the four the schedule needs share one Philox call per
(seed, turn).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Final

import numpy as np
import numpy.typing as npt

from dalog.events import World
from dalog.learners.rng import Domain
from dalog.teachers.persona import Persona
from dalog.world import label

I64 = npt.NDArray[np.int64]
Bool = npt.NDArray[np.bool_]

#: The teacher's draws: its own domain, its frequent purposes four to a Philox call. The
#: first four are the schedule's; the rest are the scalar teacher's text, timing and
#: recognition errors (which do not change what a learner learns).
TEACHER_DRAWS: Final = Domain("teacher", 2, (
    "order", "no", "object", "word",
    "text.style", "text.variant", "latency", "duration",
    "misrecognise.perception", "misrecognise.utterance", "reward.noise", "misrecognise.object",
    "misrecognise.combo", "misrecognise.text.variant", "epoch",
))
SCHEDULE_DRAWS: Final = ("order", "no", "object", "word")
_TINY: Final = 2.0**-33  # log(u + _TINY) is finite for u = 0


def draw(seed: int, turn: int, purpose: str) -> float:
    """A uniform float in [0, 1), a pure function of (seed, turn, purpose)."""
    return TEACHER_DRAWS.uniform(seed, turn, purpose)


@dataclass(frozen=True)
class Schedule:
    """Per seed (rows) and turn (columns, turn ``t`` at ``t - 1``): indices into the
    world's particles, objects and words, and whether the utterance is a No-utterance."""

    particle: I64
    no: Bool
    object: I64
    word: I64


@dataclass(frozen=True)
class _Words:
    """Objects that have a word of a label, and each object's words of that label."""

    objects: I64  # candidate objects (at least one entry; a dummy 0 when none)
    words: I64  # (objects, max words) padded
    lengths: I64  # words per object


def _words(world: World, want: str) -> _Words:
    per = [[j for j, w in enumerate(world.words) if label(world, o, w) == want]
           for o in world.objects]
    cand = [i for i, ws in enumerate(per) if ws] or [0]
    width = max(1, *(len(ws) for ws in per))
    table = np.zeros((len(world.objects), width), dtype=np.int64)
    for i, ws in enumerate(per):
        table[i, :len(ws)] = ws
    return _Words(np.asarray(cand, dtype=np.int64), table,
                  np.asarray([max(1, len(ws)) for ws in per], dtype=np.int64))


def phase_weights(persona: Persona) -> npt.NDArray[np.float64]:
    """The No-weight of every turn (turn ``t`` at ``t - 1``)."""
    x = np.arange(persona.turns) / persona.turns
    starts = np.asarray([ph.at for ph in persona.phases])
    index = np.searchsorted(starts, x, side="right") - 1
    return np.asarray([ph.no_weight for ph in persona.phases])[index]


def _pinned_particles(persona: Persona, particles: tuple[str, ...], seeds: npt.NDArray[
        np.uint64], u_order: npt.NDArray[np.float64]) -> npt.NDArray[np.int8]:
    """Step 1 with pinned phases, for every seed at once: the *free* items are the counts
    less every pin (item ``i`` with the draw ``phase.fill.<k>`` at counter ``i + 1``). Each
    pinned phase ``k`` in turn takes its pinned utterances and, for its other turns, the
    free items of the particles it does not pin with the smallest draws that no earlier
    phase took; the unpinned phases share what is left. Every segment (a pinned phase, or
    the turns of all unpinned phases) then orders its items by ``order`` as step 1 does."""
    rows, n_turns = len(seeds), persona.turns
    phase = np.asarray([persona.phase_of(t) for t in range(1, n_turns + 1)])
    idx = {p: i for i, p in enumerate(particles)}
    free = {p: c.yes + c.no for p, c in persona.counts.items()}
    for ph in persona.phases:
        for p, n in (ph.particles or {}).items():
            free[p] -= n
    item = np.asarray([idx[p] for p in persona.counts for _ in range(free[p])],
                      dtype=np.int64)
    taken = np.zeros((rows, len(item)), dtype=np.bool_)
    out = np.empty((rows, n_turns), dtype=np.int8)
    counter = np.arange(1, len(item) + 1, dtype=np.uint64)[None, :]

    def place(turns: npt.NDArray[np.int64], items: npt.NDArray[np.int64]) -> None:
        order = turns[np.argsort(u_order[:, turns], axis=1, kind="stable")]
        np.put_along_axis(out, order, np.sort(items, axis=1).astype(np.int8), axis=1)

    for k, ph in enumerate(persona.phases):
        if not ph.particles:
            continue
        turns = np.flatnonzero(phase == k)
        pinned = np.asarray([idx[p] for p, n in ph.particles.items() for _ in range(n)],
                            dtype=np.int64)
        fill = len(turns) - len(pinned)
        u = TEACHER_DRAWS.uniforms_array(seeds[:, None], counter, (f"phase.fill.{k}",))[0] \
            if len(item) else np.zeros((rows, 0))
        allowed = ~np.isin(item, [idx[p] for p in ph.particles])[None, :] & ~taken
        key = np.where(allowed, u, np.inf)
        chosen = np.argsort(key, axis=1, kind="stable")[:, :fill]
        np.put_along_axis(taken, chosen, True, axis=1)
        place(turns, np.concatenate([np.broadcast_to(pinned, (rows, len(pinned))),
                                     item[chosen]], axis=1))
    rest = np.flatnonzero(~np.isin(phase, [k for k, ph in enumerate(persona.phases)
                                           if ph.particles]))
    left = np.broadcast_to(item, taken.shape)[~taken].reshape(rows, -1)
    place(rest, left)
    return out


def schedule(persona: Persona, world: World, seeds: npt.ArrayLike) -> Schedule:
    """The schedule of ``persona`` for every seed in ``seeds`` (see the module doc)."""
    s = np.asarray(seeds, dtype=np.uint64).reshape(-1)
    n_turns = persona.turns
    u = TEACHER_DRAWS.uniforms_array(s[:, None], np.arange(1, n_turns + 1, dtype=np.uint64)
                                     [None, :], SCHEDULE_DRAWS)
    u_order, u_no, u_obj, u_word = u[0], u[1], u[2], u[3]
    rows = len(s)
    particles = world.particles
    sizes = np.asarray([persona.counts[p].yes + persona.counts[p].no if p in persona.counts
                        else 0 for p in particles], dtype=np.int64)
    wanted = np.asarray([persona.counts[p].no if p in persona.counts else 0
                         for p in particles], dtype=np.int64)
    items = np.repeat(np.arange(len(particles), dtype=np.int8), sizes)
    if any(ph.particles for ph in persona.phases):
        particle = _pinned_particles(persona, particles, s, u_order)
    else:
        rank = np.argsort(u_order, axis=1, kind="stable")
        particle = np.empty((rows, n_turns), dtype=np.int8)
        np.put_along_axis(particle, rank, np.broadcast_to(items, (rows, n_turns)), axis=1)

    # Sort a row's turns by key (stable), then group them by particle (stable: each
    # particle's turns stay in key order). Every row holds the same multiset of particles,
    # so particle p's group is the same slice of every row, and its first counts[p].no
    # entries are its No-utterances (the same as sorting each particle's turns alone).
    w = phase_weights(persona)[None, :]
    with np.errstate(divide="ignore", invalid="ignore"):
        key = np.where(w > 0, np.log(u_no + _TINY) / np.where(w > 0, w, 1.0),
                       -1e300 * (1.0 + u_no))
    by_key = np.argsort(-key, axis=1, kind="stable")
    grouped = np.argsort(np.take_along_axis(particle, by_key, axis=1), axis=1, kind="stable")
    starts = np.concatenate([[0], np.cumsum(sizes)[:-1]])
    pick = np.zeros(n_turns, dtype=np.bool_)
    for i in np.flatnonzero(wanted):
        pick[starts[i]:starts[i] + wanted[i]] = True
    no_turns = np.take_along_axis(by_key, grouped[:, pick], axis=1)
    no = np.zeros((rows, n_turns), dtype=np.bool_)
    np.put_along_axis(no, no_turns, True, axis=1)

    yes_w, no_w = _words(world, "yes"), _words(world, "no")
    obj = np.where(no, no_w.objects[(u_obj * len(no_w.objects)).astype(np.int64)],
                   yes_w.objects[(u_obj * len(yes_w.objects)).astype(np.int64)])
    k_yes = (u_word * yes_w.lengths[obj]).astype(np.int64)
    k_no = (u_word * no_w.lengths[obj]).astype(np.int64)
    word = np.where(no, no_w.words[obj, np.minimum(k_no, no_w.words.shape[1] - 1)],
                    yes_w.words[obj, np.minimum(k_yes, yes_w.words.shape[1] - 1)])
    return Schedule(particle=particle.astype(np.int64), no=no, object=obj, word=word)
