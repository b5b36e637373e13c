"""Live sessions: every event a typed MCAP message the moment it happens.

Holds: :mod:`.core` (``SessionCore``, the pure session: perceive, hear, correct, reward,
undo, end, each returning the events to record), :mod:`.session` (``dalog.Session``, the
Python API: a SessionCore joined to a recording writer, listeners and signals),
:mod:`.open_turn` (what a session left open when it stopped), :mod:`.foxglove` (live
publishing over the Foxglove WebSocket protocol), :mod:`.drivers` (the terminal and the
robot line protocol, each driving a Session).

May import: :mod:`dalog.mcap` (the writer), :mod:`dalog.learners`, :mod:`dalog.world`,
:mod:`dalog.events`, :mod:`dalog.run`; foxglove-sdk in :mod:`.foxglove` only.
"""
