"""Recorded sessions for tests, driven through dalog.Session by a small staged teacher.

The teacher is plain test code (not dalog's simulated teachers): Yes-utterances only for
``yes_turns`` turns, rewarding nods; then a third of the utterances are No-utterances and
the reward is strict (nod for Yes, shake for No). That is enough for the stepwise learner
to split states and change its memorization policy.
"""

from __future__ import annotations

import itertools
import random
from pathlib import Path

from dalog import Session
from dalog.world import default_world, label

ROMAJI = {"apple": "ringo", "banana": "banana", "tasty": "oishi sou"}


def record_session(path: Path, *, learner: str = "stepwise", turns: int = 60,
                   seed: int = 1, yes_turns: int = 25, corrections: bool = True,
                   params: dict[str, str] | None = None) -> Path:
    world = default_world()
    rng = random.Random(seed)
    clock = itertools.count(1_700_000_000_000_000_000 + seed * 10**12, 700_000_000)
    with Session(path, participant=f"T{seed}", learner=learner, seed=seed, params=params,
                 clock=lambda: next(clock)) as s:
        for turn in range(1, turns + 1):
            obj = rng.choice(world.objects)
            particle = rng.choice(world.particles)
            if turn <= yes_turns or rng.random() > 1 / 3:
                word = rng.choice([w for w in world.words if label(world, obj, w) == "yes"])
            else:
                word = rng.choice([w for w in world.words if label(world, obj, w) == "no"])
            s.perceive(obj)
            d = s.hear(f"{ROMAJI[word]} da {particle}")
            if corrections and turn % 17 == 0:
                d_new = s.correct(text=f"{ROMAJI[word]} desu {particle}", reason="test")
                assert d_new is not None
                d = d_new
            yes = label(world, obj, word) == "yes"
            if turn <= yes_turns:
                r = 1 if d.motion == "nod" else -1
            else:
                r = 1 if d.motion == ("nod" if yes else "shake") else -1
            s.reward(r)
    return path
