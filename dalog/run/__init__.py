"""Where work runs and what it leaves: processes, clusters, signals, progress, outputs.

Holds: :mod:`.parallel` (in this process, ``--jobs N`` worker processes) and :mod:`.cluster`
(``--cluster``: Dask; the optional extra ``dalog[cluster]``), :mod:`.signals` (Ctrl-C and
SIGTERM: one line, the right exit code, nothing half-written; every wait on input),
:mod:`.fsio` (outputs made whole or not at all, locks, refusing to overwrite),
:mod:`.progress` (the progress bar of a long command).

May import: :mod:`dalog.errors` only; everything above may import it. The bottom of the
house: nothing here knows what a recording is.
"""
