"""Reward rules: how a simulated teacher judges the robot's response (+1 or -1).

A rule is a pure function of the true situation (the utterance's label ``yes``/``no`` and
its particle) and the robot's response (motion ``nod``/``shake``/``none``, speech
``nee``/``none``). ``nee_particles`` are the particles after which a Yes-utterance
deserves *nee* (``ne``, Sec. II-A of the paper). docs/MODEL.md says which persona uses
which rule and why.

============== ============================================== ===========================
rule           Yes-utterance: + when                          No-utterance: + when
============== ============================================== ===========================
``lenient``    ``nod`` (any speech), or no motion with        ``shake`` (any speech)
               ``nee``
``motion``     ``nod`` (any speech), or no motion with        ``shake`` (any speech)
               ``nee`` after a nee particle
``motion-only`` ``nod`` (any speech)                          ``shake`` (any speech)
``strict``     ``nod``, with ``nee`` after a nee particle     ``shake`` with no speech
               and no speech otherwise
============== ============================================== ===========================

Everything else is -1. No rule rewards a head shake to a Yes-utterance or a nod to a
No-utterance: no participant is documented doing so.

The three ``motion`` rules are Sec. III-D-1's motion-focused evaluation (+ for a nod, -
for a shake or for neither motion nor speech; without motion, *nee* was judged
differently by each participant: + for any particle, + only after ``ne``, or -).
``strict`` is the full criterion of Sec. II-A (nod for yo; nod and *nee* for ne; nod or
shake by the facts for ka; no *nee* otherwise).

:func:`rule_table` is the same function as an array over every situation and response,
for the batch teacher: computed *from* :func:`rule_reward`, so both agree by construction.
"""

from __future__ import annotations

from functools import cache
from typing import Final, Literal

import numpy as np
import numpy.typing as npt

RuleName = Literal["lenient", "motion", "motion-only", "strict"]
RULES: Final[tuple[RuleName, ...]] = ("lenient", "motion", "motion-only", "strict")
RewardValue = Literal[1, -1]

#: Response names in the order of the batch arrays (the stepwise learner's action order).
MOTIONS: Final = ("nod", "shake", "none")
SPEECHES: Final = ("nee", "none")
LABELS: Final = ("yes", "no")
NOD: Final = 0
SHAKE: Final = 1
NO_MOTION: Final = 2
NEE: Final = 0


def rule_reward(rule: RuleName, lab: str, particle: str, motion: str, speech: str,
                nee_particles: tuple[str, ...] = ("ne",)) -> RewardValue:
    """The reward ``rule`` gives the response (``motion``, ``speech``) to an utterance of
    label ``lab`` with ``particle`` (see the module doc for the table)."""
    wants_nee = particle in nee_particles
    if lab == "no":
        ok = motion == "shake" and (rule != "strict" or speech == "none")
    elif rule == "strict":
        ok = motion == "nod" and speech == ("nee" if wants_nee else "none")
    elif motion == "nod":
        ok = True
    elif motion == "none" and speech == "nee":
        ok = rule == "lenient" or (rule == "motion" and wants_nee)
    else:
        ok = False
    return 1 if ok else -1


@cache
def rule_table(rule: RuleName, particles: tuple[str, ...], nee_particles: tuple[str, ...]
               ) -> npt.NDArray[np.int8]:
    """``out[label, particle, motion, speech]`` = :func:`rule_reward` (label 0 yes, 1 no;
    particles in ``particles`` order; motions :data:`MOTIONS`; speeches :data:`SPEECHES`).
    Read-only."""
    out = np.empty((2, len(particles), 3, 2), dtype=np.int8)
    for i, lab in enumerate(LABELS):
        for j, particle in enumerate(particles):
            for k, motion in enumerate(MOTIONS):
                for m, speech in enumerate(SPEECHES):
                    out[i, j, k, m] = rule_reward(rule, lab, particle, motion, speech,
                                                  nee_particles)
    out.setflags(write=False)
    return out
