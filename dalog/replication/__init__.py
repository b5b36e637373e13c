"""Simulated teachers against the paper: simulate, replicate, fit, and the claims.

Holds: :mod:`.simulate` (one simulated session, event by event, as a live one is recorded)
and :mod:`.simulation_files` (many, to files); :mod:`.replicate` (every participant of the
paper simulated over seeds in the batch closed loop and scored) with :mod:`.measures`
(sessions reduced to numbers), :mod:`.scores` (the proper scores of Table II and their
skill against a null), :mod:`.claims` (each claim of the paper as a check),
:mod:`.persona_checks` (what the paper says of the teachers), :mod:`.report` (the
markdown) and :mod:`.from_dataset` (Table II from recorded sessions instead); :mod:`.fit`
(the search of the declared unknowns on one half, scored on the other) and
:mod:`.verdict` (what is reproduced, under which teacher, and what is not).

May import: :mod:`dalog.tables` (a dataset), :mod:`dalog.replay` (the sweep's grids),
:mod:`dalog.record` (the session core a simulation runs), :mod:`dalog.teachers`,
:mod:`dalog.learners`, :mod:`dalog.analysis` and everything below.
"""
