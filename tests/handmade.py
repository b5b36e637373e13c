"""A hand-built stepwise session whose every value a test can predict (view, figures).

Four turns with particle ka: Yes, Yes, No, Yes (rewards +1, +1, -1, +1); the motion block
splits ka at turn 3; P(nod | ka) is 0.6, 0.7, 0.8 before the split, P(nod | ka_yes) 0.85
and 0.9, P(nod | ka_no) 0.7 after it.
"""

from __future__ import annotations

import msgspec

from dalog import events as ev
from dalog.learners import make_start

T0 = 1_700_000_000 * 10**9
S = 10**9


def split_session(text: str = "ringo da ka") -> list[tuple[ev.Event, int]]:
    """The session of the module docstring (``text``: what is said every turn)."""
    start = make_start("stepwise", None, seed=1, world=None, participant="H1",
                       metadata={"teacher": "hand"})
    msgs: list[tuple[ev.Event, int]] = [(start, T0)]
    seq = 1

    def add(e: ev.Event, t: int) -> None:
        nonlocal seq
        msgs.append((msgspec.structs.replace(e, seq=seq), t))
        seq += 1

    def av(p: float) -> ev.ActionValue:
        return ev.ActionValue(q=p - 0.5, p=p)

    for turn in range(1, 5):
        t = T0 + turn * 10 * S
        label: ev.Label = "yes" if turn != 3 else "no"
        obj = "apple" if label == "yes" else "banana"
        add(ev.Perception(seq=0, turn=turn, object=obj, source="simulated"), t)
        add(ev.Utterance(seq=0, turn=turn, text=text, word="apple", particle="ka",
                         label=label), t + S)
        state = "ka" if turn <= 3 else "ka_yes"
        nod = 0.5 + 0.1 * turn
        add(ev.Decision(seq=0, turn=turn, object=obj, word="apple", particle="ka", blocks={
            "motion": ev.BlockChoice(state=state, action="nod",
                                     probabilities={"nod": nod, "shake": 1 - nod}, draw=0.1)},
            motion="nod", speech="none", belief="yes"), t + S)
        add(ev.Reward(seq=0, turn=turn, value=1 if turn != 3 else -1, judged_turn=turn),
            t + 2 * S)
        if turn == 3:
            add(ev.StateSplit(seq=0, turn=3, block="motion", parent="ka",
                              children=("ka_yes", "ka_no"), action="nod", probability=0.8),
                t + 2 * S)
            add(ev.PolicyChange(seq=0, turn=3, policy="memorization", old="always_consistent",
                                new="reward_driven"), t + 2 * S)
        states = {"ka": {"nod": av(nod), "shake": av(1 - nod)}}
        if turn >= 3:
            states["ka_yes"] = {"nod": av(0.7 + 0.05 * turn), "shake": av(0.3 - 0.05 * turn)}
            states["ka_no"] = {"nod": av(0.7), "shake": av(0.3)}
        add(ev.QSnapshot(seq=0, turn=turn, block="motion", states=states), t + 2 * S)
        add(ev.QSnapshot(seq=0, turn=turn, block="memory", states={
            "apple_apple": {"consistent": av(0.6), "inconsistent": av(0.4)}}), t + 2 * S)
    add(ev.SessionEnd(seq=0, turn=4, reason="completed", turns=4), T0 + 60 * S)
    return msgs


def undo_session() -> list[tuple[ev.Event, int]]:
    """:func:`split_session` with a mis-keyed -1 at turn 2 taken back by an Undo: the
    undone Reward, its snapshots (P(nod | ka) 0.1), the Undo, the restored snapshot
    (turn 1's 0.6), then the kept +1 and its snapshots, as the contract orders them."""
    msgs = split_session()
    i = next(k for k, (e, _) in enumerate(msgs)
             if isinstance(e, ev.Reward) and e.judged_turn == 2)
    t = msgs[i][1]

    def av(p: float) -> ev.ActionValue:
        return ev.ActionValue(q=p - 0.5, p=p)

    def motion(p: float) -> ev.QSnapshot:
        return ev.QSnapshot(seq=0, turn=2, block="motion",
                            states={"ka": {"nod": av(p), "shake": av(1 - p)}})

    wrong: list[tuple[ev.Event, int]] = [
        (ev.Reward(seq=0, turn=2, value=-1, judged_turn=2), t), (motion(0.1), t),
        (ev.Undo(seq=0, turn=2, undone_seq=0, reason="mis-keyed"), t), (motion(0.6), t)]
    out = msgs[:i] + wrong + msgs[i:]
    renumbered = [(msgspec.structs.replace(e, seq=n), tt) for n, (e, tt) in enumerate(out)]
    undone = renumbered[i][0].seq
    j = i + 2
    undo = renumbered[j][0]
    assert isinstance(undo, ev.Undo)
    renumbered[j] = (msgspec.structs.replace(undo, undone_seq=undone), renumbered[j][1])
    return renumbered
