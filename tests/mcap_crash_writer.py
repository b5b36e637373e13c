"""A live-session stand-in for tests/mcap/test_mcap_crash.py, run as a subprocess.

``python tests/mcap_crash_writer.py OUT.mcap [--fsync] [--stop-at N]`` writes
:func:`crash_event` ``i`` for i = 0, 1, 2, ... to a durable recording, printing ``i + 1``
(the number of messages written) after each write, until it is killed or reaches
:data:`LIMIT`; with ``--stop-at N`` it waits, still writing-open, after N messages. On
Ctrl-C (SIGINT) the ``with`` block finishes the file and the process exits with status 130.
"""

from __future__ import annotations

import sys
import time

from dalog import events as ev
from dalog.mcap import RecordingWriter

LIMIT = 2_000_000
T0 = 1_700_000_000_000_000_000
_WORLD = ev.World(name="crash", objects=("apple", "banana"), words=("apple", "tasty"),
                  particles=("ka", "ne"), true_pairs=(ev.Pair("apple", "apple"),))


def crash_event(i: int) -> tuple[ev.Event, int]:
    """The i-th (event, log time) of the deterministic stream: a valid session (turns of
    perception, utterance, decision, reward, Q snapshot), cut anywhere by the tests."""
    t = T0 + i * 1_000_000
    if i == 0:
        return ev.SessionStart(rng="dalog.rng.v2",
            seq=0, turn=0, learner="stepwise", params={"alpha": 0.5},
                               seed=3, world=_WORLD, participant="crash",
                               dalog_version="test"), t
    turn = (i - 1) // 5 + 1
    obj = ("apple", "banana")[turn % 2]
    kind = (i - 1) % 5
    if kind == 0:
        return ev.Perception(seq=i, turn=turn, object=obj, source="simulated"), t
    if kind == 1:
        return ev.Utterance(seq=i, turn=turn, text=f"message {i} " + "x" * (i % 97),
                            word="tasty", particle="ka", label="no"), t
    if kind == 2:
        block = ev.BlockChoice(state="ka", action="shake",
                               probabilities={"nod": 0.5, "shake": 0.5}, draw=0.75)
        return ev.Decision(seq=i, turn=turn, object=obj, word="tasty", particle="ka",
                           blocks={"motion": block}, motion="shake", speech="no"), t
    if kind == 3:
        return ev.Reward(seq=i, turn=turn, value=1, judged_turn=turn), t
    return ev.QSnapshot(seq=i, turn=turn, block="motion", states={
        f"ka_{b}": {"nod": ev.ActionValue(q=i / 7, p=0.5), "shake": ev.ActionValue(q=-i, p=0.5)}
        for b in ("yes", "no")}), t


def main(argv: list[str]) -> int:
    out = sys.stdout
    stop_at = int(argv[argv.index("--stop-at") + 1]) if "--stop-at" in argv else LIMIT
    try:
        with RecordingWriter(argv[0], mode="durable", fsync="--fsync" in argv) as writer:
            for i in range(stop_at):
                writer.write(*crash_event(i))
                out.write(f"{i + 1}\n")
                out.flush()
            time.sleep(60)
    except KeyboardInterrupt:
        return 130
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
