"""Simulated teachers against the paper: simulate, replicate, fit, and the claims.

Holds: :mod:`.simulate` (one simulated session, event by event, as a live one is recorded)
and :mod:`.simulation_files` (many, to files), :mod:`.replicate` (every participant of the
paper simulated over seeds in the batch closed loop, scored against Table II and the
claims of Sec. III-D, and its markdown report) with :mod:`.from_dataset` (Table II from
recorded sessions instead), :mod:`.claims` (each claim as a check with its numbers),
:mod:`.fit` (grid search of unreported parameters on one half of the participants, scored
on the other).

May import: :mod:`dalog.tables` (a dataset), :mod:`dalog.replay` (the sweep's grids),
:mod:`dalog.record` (the session core a simulation runs), :mod:`dalog.teachers`,
:mod:`dalog.learners`, :mod:`dalog.analysis` and everything below.
"""
