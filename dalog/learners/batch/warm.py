"""Compile every batch kernel into numba's on-disk cache ahead of first use.

``python -m dalog.learners.batch.warm`` (run by ``make venv``, so by ``make demo`` and
``make test``) steps a short session of each learner (made by the learner itself, so
nothing above the learners is imported) through :func:`run` in
every mode a command uses (with and without history, with and without per-decision
divergences, one shared seed and one seed per set). numba compiles each loop for the
argument types it meets, and ``cache=True`` (:mod:`.jit`) writes the machine code next to
the package, so the first ``dalog sweep`` or ``dalog fit`` after an install loads it
instead of compiling (docs/DEPENDENCIES.md, "No compile wait"). A later run loads the
cache and takes about a second; a changed kernel source is compiled again by numba itself.
"""

from __future__ import annotations

import itertools
import sys
import time

from dalog.events import Decision, Event, Perception, Reward, Utterance
from dalog.learners import get, make_start
from dalog.learners.batch import LEARNERS, ParamSets, compile_recording, run
from dalog.world import default_world, label

#: The session each kernel is compiled on: long enough for splits and a policy change,
#: short enough to take no time to step.
TURNS = 40


def session(learner: str, turns: int = TURNS) -> list[Event]:
    """A recording of ``learner`` made by the learner itself: every object, word and
    particle in turn, a nod to a Yes-utterance and a shake to a No-utterance rewarded
    (numbered as a recording is: derived events take the seqs after their input)."""
    world = default_world()
    lrn = get(learner)
    start = make_start(learner, None, 1, world, "warm")
    state = lrn.init(start)
    events: list[Event] = [start]

    def feed(event: Event) -> tuple[Event, ...]:
        nonlocal state
        state, derived = lrn.step(state, event)
        events.append(event)
        events.extend(derived)
        return derived

    shown = itertools.cycle(itertools.product(world.objects, world.words, world.particles))
    for turn in range(1, turns + 1):
        obj, word, particle = next(shown)
        truth = label(world, obj, word)
        feed(Perception(seq=len(events), turn=turn, object=obj, source="simulated"))
        (decision,) = [d for d in feed(Utterance(
            seq=len(events), turn=turn, text=f"{word} da {particle}", word=word,
            particle=particle, label=truth)) if isinstance(d, Decision)]
        good = decision.motion == ("nod" if truth == "yes" else "shake")
        feed(Reward(seq=len(events), turn=turn, value=1 if good else -1, judged_turn=turn))
    return events


def warm() -> list[str]:
    """Run each learner's kernel in every mode; the modes run, as ``learner:mode``."""
    done = []
    for learner in LEARNERS:
        prog = compile_recording(session(learner))
        sets = ParamSets.from_grid(learner, {}, {"alpha": [0.1, 0.2]})
        for history in (False, True):
            for decisions in (False, True):
                run(prog, sets, history=history, decisions=decisions)
                done.append(f"{learner}:history={history},decisions={decisions}")
        run(prog, sets, seed=[1, 2])
        done.append(f"{learner}:seed per set")
    return done


def main() -> None:
    start = time.perf_counter()
    modes = warm()
    print(f"numba kernels compiled and cached ({len(modes)} runs, "
          f"{time.perf_counter() - start:.1f} s)", file=sys.stderr)


if __name__ == "__main__":
    main()
