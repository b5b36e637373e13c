"""Recordings on disk re-reduced: replay, verify, diff, sweep.

Holds: :mod:`.files` (``dalog replay``: a recording's inputs through its learner again,
with other parameters, into a new recording; ``dalog verify``: every derived event
re-derives exactly; ``dalog diff``; re-exported here, so ``dalog.replay.replay_file`` is the
public path), :mod:`.sweep` (``dalog sweep``: one recording, every parameter set of a grid,
through the batch kernels) and :mod:`.sweep_output` (its tidy or wide rows, streamed to
Parquet or CSV).

May import: :mod:`dalog.mcap`, :mod:`dalog.reduce` and everything below them. Above
:mod:`dalog.mcap` because it reads and writes files; the pure folds it runs are
:mod:`dalog.reduce`'s.
"""

from __future__ import annotations

from dalog.replay.files import DiffResult as DiffResult
from dalog.replay.files import Mismatch as Mismatch
from dalog.replay.files import Replay as Replay
from dalog.replay.files import ReplaySummary as ReplaySummary
from dalog.replay.files import VerifyResult as VerifyResult
from dalog.replay.files import compare_final as compare_final
from dalog.replay.files import diff_files as diff_files
from dalog.replay.files import diff_streams as diff_streams
from dalog.replay.files import event_mismatch as event_mismatch
from dalog.replay.files import final_probabilities as final_probabilities
from dalog.replay.files import first_mismatch as first_mismatch
from dalog.replay.files import replay_file as replay_file
from dalog.replay.files import replay_stream as replay_stream
from dalog.replay.files import sha256_of as sha256_of
from dalog.replay.files import summarize_replay as summarize_replay
from dalog.replay.files import verify_events as verify_events
from dalog.replay.files import verify_file as verify_file
from dalog.replay.files import verify_stream as verify_stream

__all__ = [
    "DiffResult",
    "Mismatch",
    "Replay",
    "ReplaySummary",
    "VerifyResult",
    "compare_final",
    "diff_files",
    "diff_streams",
    "event_mismatch",
    "final_probabilities",
    "first_mismatch",
    "replay_file",
    "replay_stream",
    "sha256_of",
    "summarize_replay",
    "verify_events",
    "verify_file",
    "verify_stream",
]
