"""What a recording holds, in brief (the data behind ``dalog info``).

:func:`summarize` is pure (events in, a :class:`RecordingInfo` out); :func:`summarize_file`
reads the events of a file for it.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Iterable
from pathlib import Path

import msgspec

from dalog import events as ev
from dalog.events.side import SIDE_TOPICS, RawAudio
from dalog.mcap import Message, open_recording


class SplitInfo(msgspec.Struct, frozen=True):
    turn: int
    block: str
    parent: str
    children: tuple[str, ...]
    action: str
    probability: float


class RecordingInfo(msgspec.Struct, frozen=True):
    """Summary of one recording."""

    file: str
    finished: bool
    trailing_bytes: int
    start: ev.SessionStart | None
    turns: int
    counts: dict[str, int]
    splits: tuple[SplitInfo, ...]
    policy_changes: tuple[tuple[int, str, str, str], ...]
    end_reason: str | None
    #: block -> state -> action -> selection probability, from each block's last snapshot
    final_probabilities: dict[str, dict[str, dict[str, float]]]
    #: side streams (dalog.events.side): topic -> messages; "audio_s": seconds of sound
    side: dict[str, float] = {}


def summarize(
    events: Iterable[ev.Event], *, file: str, finished: bool = True, trailing_bytes: int = 0
) -> RecordingInfo:
    """Fold a stream into its summary."""
    start: ev.SessionStart | None = None
    counts: Counter[str] = Counter()
    turns = 0
    splits: list[SplitInfo] = []
    policy: list[tuple[int, str, str, str]] = []
    end_reason: str | None = None
    last_q: dict[str, ev.QSnapshot] = {}
    for e in events:
        counts[ev.kind_of(type(e))] += 1
        if isinstance(e, ev.SessionStart):
            start = e
        elif isinstance(e, ev.Reward):
            turns = max(turns, e.judged_turn)
        elif isinstance(e, ev.QSnapshot):
            last_q[e.block] = e
        elif isinstance(e, ev.StateSplit):
            splits.append(SplitInfo(e.turn, e.block, e.parent, e.children, e.action,
                                    e.probability))
        elif isinstance(e, ev.PolicyChange):
            policy.append((e.turn, e.policy, e.old, e.new))
        elif isinstance(e, ev.SessionEnd):
            end_reason = e.reason
    final = {
        block: {s: {a: av.p for a, av in acts.items()} for s, acts in snap.states.items()}
        for block, snap in last_q.items()
    }
    return RecordingInfo(
        file=file, finished=finished, trailing_bytes=trailing_bytes, start=start,
        turns=turns, counts=dict(counts), splits=tuple(splits),
        policy_changes=tuple(policy), end_reason=end_reason, final_probabilities=final,
    )


def summarize_file(path: str | Path) -> RecordingInfo:
    """The summary of one recording (finished or not), read from its file."""
    rec = open_recording(path)
    side_counts: Counter[str] = Counter()
    seconds = 0.0

    def events() -> Iterable[ev.Event]:
        nonlocal seconds
        for m in rec.messages_skipping(SIDE_TOPICS):
            if isinstance(m, Message):
                yield m.event
                continue
            side_counts[m.topic] += 1
            if m.topic == "/audio":
                audio = m.decode_side()
                assert isinstance(audio, RawAudio)
                seconds += len(audio.data) / 2 / max(audio.number_of_channels, 1) / max(
                    audio.sample_rate, 1)

    info = summarize(events(), file=str(path))
    side: dict[str, float] = dict(side_counts)
    if seconds:
        side["audio_s"] = round(seconds, 3)
    # Whether the file is finished is only known once its stream has been read.
    return msgspec.structs.replace(info, finished=rec.finished,
                                   trailing_bytes=rec.trailing_bytes, side=side)
