"""The paper's figures for a paper: matplotlib, PNG, SVG and PDF.

The only package of dalog that imports matplotlib (object-oriented API on the Agg canvas,
no pyplot). One module per figure family, each with a builder that takes the export
tables (:mod:`dalog.tables.export`, as :mod:`dalog.analysis` does) and a ``draw`` that takes
the builder's data (:mod:`dalog.figures.data`, pure polars):

* :func:`fig3` (:mod:`.walk`): the Yes-minus-No walk per particle with the rewards, and
  one fixed process's selection probability on the right axis;
* :func:`fig_curves` (:mod:`.curves`): Figs. 8-10, one panel per action, before split /
  Yes-utterances / No-utterances;
* :func:`table2` (:mod:`.table2`): Table II as a heat map across sessions;
* :func:`learning_curves` (:mod:`.seeds`): median and 5-95 % band across seeds;
* :func:`replication` (:mod:`.replication`): the paper's value against the simulated
  interval per Table II cell.

>>> fig = fig_curves(tables)                                   # doctest: +SKIP
>>> save(fig, outputs(Path("out/fig9"), None))                 # doctest: +SKIP

:func:`save` writes each format atomically; :func:`outputs` maps ``out/fig9`` to
``out/fig9.png``, ``.svg``, ``.pdf`` (``out/fig9.pdf``: that one only).
"""

from __future__ import annotations

from dalog.figures._curves import fig_curves as fig_curves
from dalog.figures._replication import replication as replication
from dalog.figures._seeds import learning_curves as learning_curves
from dalog.figures._style import DOUBLE as DOUBLE
from dalog.figures._style import FORMATS as FORMATS
from dalog.figures._style import SINGLE as SINGLE
from dalog.figures._style import caption_of as caption_of
from dalog.figures._style import check_outputs as check_outputs
from dalog.figures._style import outputs as outputs
from dalog.figures._style import save as save
from dalog.figures._table2 import table2 as table2
from dalog.figures._walk import fig3 as fig3

__all__ = [
    # Figs. 8-10, learning curves (curves)
    "fig_curves",
    # How close the model comes to the paper (replication)
    "replication",
    # Learning curves across seeds (seeds)
    "learning_curves",
    # Publication defaults shared by every figure (style)
    "DOUBLE",
    "FORMATS",
    "SINGLE",
    "caption_of",
    "check_outputs",
    "outputs",
    "save",
    # Table II as a heat map across sessions (table2)
    "table2",
    # Fig. 3, the Yes/No walk (walk)
    "fig3",
]
