"""A live session stand-in for the fault tests, run as a subprocess.

``python tests/mcap_live_writer.py OUT.mcap SEED [--fsync] [--turns N] [--hold]``
writes a simulated session (persona ``patient``, learner ``stepwise``, seed SEED) to a
durable recording one group at a time (an input and the events derived from it, with
:meth:`RecordingWriter.write_group`), as a live session does. Before each group it reads
one line from stdin (the parent decides how far it goes); after each group that holds a
reward it prints ``answered T`` (the turn is answered: the robot has responded and the
person judged it). At the end of stdin it closes the file normally; ``--hold`` keeps it
open instead (waiting, its lock held) until it is killed.
"""

from __future__ import annotations

import sys
import time

from dalog import events as ev
from dalog.mcap import RecordingWriter
from dalog.replication.simulate import simulate


def groups(seed: int, turns: int) -> list[list[tuple[ev.Event, int]]]:
    """The session's groups: each input with the events derived from it."""
    out: list[list[tuple[ev.Event, int]]] = []
    for event, t in simulate("patient", "stepwise", seed=seed, turns=turns):
        if ev.is_input(event) or not out:
            out.append([(event, t)])
        else:
            out[-1].append((event, t))
    return out


def main(argv: list[str]) -> int:
    path, seed = argv[0], int(argv[1])
    turns = int(argv[argv.index("--turns") + 1]) if "--turns" in argv else 200
    session = groups(seed, turns)
    with RecordingWriter(path, mode="durable", fsync="--fsync" in argv) as writer:
        print("ready", flush=True)
        for group in session:
            if not sys.stdin.readline():
                break
            writer.write_group(group)
            rewards = [e.turn for e, _ in group if isinstance(e, ev.Reward)]
            if rewards:
                print(f"answered {rewards[0]}", flush=True)
        if "--hold" in argv:
            time.sleep(600)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
