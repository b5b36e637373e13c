"""Analysis of many sessions at once: the paper's tables and figures as tidy polars frames.

Every function takes the per-kind tables of :mod:`dalog.tables.export` (``tables`` /
``concat_tables``, or ``pl.scan_parquet`` of an export: eager or lazy frames) for any
number of sessions, and returns a :class:`polars.DataFrame` keyed by ``file`` (one
recording = one session) with ``participant`` and ``learner``. Pure: no I/O, no clock.

Decisions (written down here, relied on by ``dalog table`` and ``analysis/``):

* **Answered turn**: a turn with a Reward (``judged_turn``). Turns never rewarded are left
  out everywhere; a session without rewards has no rows in per-turn frames and a row of
  zeros (counts) or nulls (probabilities) in per-session frames.
* **Undone rewards** do not count: a Reward taken back by an Undo, the events derived
  from it and the snapshots of the restored tables are left out everywhere
  (:func:`~dalog.analysis._base.kept`); a turn whose only rewards were undone is not
  answered.
* **Inputs after corrections**: a turn's object is the last one set by its Perception or
  a Correction (by ``seq``); word and particle likewise from the Utterance and
  Corrections; its ``label`` is the last non-null label of the Utterance and the turn's
  Corrections. ``motion``/``speech``/``belief`` are those of the turn's last Decision (the
  one the reward judged); null when the recording has no decisions.
* **Probabilities** come from the QSnapshot tables: :func:`curves` from the tidy
  ``q_values``, :func:`outcomes` and :func:`turns_to_criterion` from the wide
  ``q_snapshot`` (one row per snapshot, a ``states.<s>.<a>.p`` column per state and
  action: many times fewer rows to touch); either table is derived from the other when
  only one is given. A state frozen by a split (its ``StateSplit`` at turn ``t``) is kept
  by the learner in later snapshots; here its curve ends at ``t`` and it is left out of
  outcomes at turns ``>= t``.
* **Order**: per-session frames are sorted by participant, then file; :func:`curves`
  (millions of rows) keeps each curve in the input's order and the curves unsorted.
* Pass :func:`with_turns` of the tables to compute several frames: the per-turn table,
  the sessions and the particles are then computed once.
* **Particles** are the sessions' worlds' (``world.particles`` of the SessionStart), in
  world order, plus any other particle heard; the paper's world when there is neither.
* State keys sort by particle (world order), each parent before its ``_yes``/``_no``.

Scaffolding measures (Sec. II-C, III-C of the paper):

* :func:`yes_no_walk` is Fig. 3: per particle, +1 per Yes- and -1 per No-utterance,
  cumulated at the turn of each utterance with that particle, with the reward.
* :func:`stages` fits a piecewise-constant No-ratio to each (session, particle) sequence
  of No-indicators by **exact optimal partitioning**: dynamic programming minimises
  ``sum over segments of the Bernoulli negative log-likelihood at the segment's MLE +
  penalty * (number of change points)`` over every partition whose segments have at least
  ``min_segment`` utterances (default 5). ``penalty`` defaults to ``1.5 * ln(n)`` (``n``:
  utterances with that particle), BIC-like (BIC's ``ln n`` per change point, for its two
  parameters, location and new rate, times 1.5): on 300 simulated constant sequences of
  20-200 utterances it finds a spurious change in at most ~4 % (against ~15 % at
  ``1.0 * ln n``), and it finds a 0.05 -> 0.5 jump half-way in 100 utterances > 99 % of
  the time. A sequence shorter than ``2 * min_segment`` is one stage. Ties between equal
  costs go to the smallest candidate start (the longer last segment). Its time grows with
  the square of the sequence: a sequence of more than ``max_utterances``
  (:data:`MAX_STAGE_UTTERANCES`, 50,000: ~100 s) is refused with one line naming the
  session and particle, unless the limit is raised (``None``: no limit).
* :func:`tightening` (Sec. III-C): within one session and one situation (label, particle,
  robot motion, robot speech), taken in turn order, every run of ``+`` rewards followed
  directly by a run of ``-`` rewards (of at least ``min_plus`` and ``min_minus`` rewards)
  is one tightening, listed with the first and last ``+`` turns and the first ``-`` turn.
* :func:`durations` groups sessions by answered turns: ``short`` below ``short_below``
  (default 30), ``long`` from ``long_from`` (default 90), else ``middle``. The defaults
  separate the paper's Experiment 2 groups (short < 22, middle 32-68, long 94-105);
  ``bounds`` gives a file its own (``dalog table`` groups a session whose teacher is an
  Experiment 1 participant by :data:`EXPERIMENT_BOUNDS`: short below 55, long from 100).

Modules: :mod:`~dalog.analysis.turns` (the per-turn table), :mod:`~dalog.analysis._tables`
(Tables I and II, durations), :mod:`~dalog.analysis.curves` (learning curves, turns to
criterion), :mod:`~dalog.analysis.stages` (change points),
:mod:`~dalog.analysis._scaffolding` (Fig. 3 walk, tightening), :mod:`~dalog.analysis._report`
(all tables at once, markdown); every public name is importable from ``dalog.analysis``.
"""

from __future__ import annotations

from dalog.analysis._base import BOOL as BOOL
from dalog.analysis._base import DEFAULT_LONG_FROM as DEFAULT_LONG_FROM
from dalog.analysis._base import DEFAULT_MIN_SEGMENT as DEFAULT_MIN_SEGMENT
from dalog.analysis._base import DEFAULT_PARTICLES as DEFAULT_PARTICLES
from dalog.analysis._base import DEFAULT_PENALTY_SCALE as DEFAULT_PENALTY_SCALE
from dalog.analysis._base import DEFAULT_SHORT_BELOW as DEFAULT_SHORT_BELOW
from dalog.analysis._base import DEFAULT_THRESHOLD as DEFAULT_THRESHOLD
from dalog.analysis._base import FLOAT as FLOAT
from dalog.analysis._base import INT as INT
from dalog.analysis._base import SESSION_KEYS as SESSION_KEYS
from dalog.analysis._base import STR as STR
from dalog.analysis._base import Frame as Frame
from dalog.analysis._base import Tables as Tables
from dalog.analysis._base import of_learner as of_learner
from dalog.analysis._base import particles_of as particles_of
from dalog.analysis._base import sessions as sessions
from dalog.analysis._base import state_sort_key as state_sort_key
from dalog.analysis._report import all_tables as all_tables
from dalog.analysis._report import concat_frames as concat_frames
from dalog.analysis._report import to_markdown as to_markdown
from dalog.analysis._scaffolding import TIGHTENING_SCHEMA as TIGHTENING_SCHEMA
from dalog.analysis._scaffolding import WALK_SCHEMA as WALK_SCHEMA
from dalog.analysis._scaffolding import tightening as tightening
from dalog.analysis._scaffolding import tightening_of_ranges as tightening_of_ranges
from dalog.analysis._scaffolding import yes_no_walk as yes_no_walk
from dalog.analysis._tables import EXPERIMENT_BOUNDS as EXPERIMENT_BOUNDS
from dalog.analysis._tables import KEY_ACTIONS as KEY_ACTIONS
from dalog.analysis._tables import OUTCOME_SCHEMA as OUTCOME_SCHEMA
from dalog.analysis._tables import durations as durations
from dalog.analysis._tables import outcome_table as outcome_table
from dalog.analysis._tables import outcomes as outcomes
from dalog.analysis._tables import pivot_outcomes as pivot_outcomes
from dalog.analysis._tables import utterance_table as utterance_table
from dalog.analysis._tables import utterance_table_of_ranges as utterance_table_of_ranges
from dalog.analysis.curves import CORRECT_RESPONSES as CORRECT_RESPONSES
from dalog.analysis.curves import CRITERION_SCHEMA as CRITERION_SCHEMA
from dalog.analysis.curves import CURVE_SCHEMA as CURVE_SCHEMA
from dalog.analysis.curves import curves as curves
from dalog.analysis.curves import turns_to_criterion as turns_to_criterion
from dalog.analysis.stages import MAX_STAGE_UTTERANCES as MAX_STAGE_UTTERANCES
from dalog.analysis.stages import STAGE_SCHEMA as STAGE_SCHEMA
from dalog.analysis.stages import change_points as change_points
from dalog.analysis.stages import change_points_batch as change_points_batch
from dalog.analysis.stages import segment_cost as segment_cost
from dalog.analysis.stages import stages as stages
from dalog.analysis.stages import stages_of_ranges as stages_of_ranges
from dalog.analysis.turns import TURN_SCHEMA as TURN_SCHEMA
from dalog.analysis.turns import turns as turns
from dalog.analysis.turns import with_turns as with_turns

__all__ = [
    # Shared pieces of the analysis (_base)
    "BOOL",
    "DEFAULT_LONG_FROM",
    "EXPERIMENT_BOUNDS",
    "DEFAULT_MIN_SEGMENT",
    "DEFAULT_PARTICLES",
    "DEFAULT_PENALTY_SCALE",
    "DEFAULT_SHORT_BELOW",
    "DEFAULT_THRESHOLD",
    "FLOAT",
    "INT",
    "SESSION_KEYS",
    "STR",
    "Frame",
    "Tables",
    "of_learner",
    "particles_of",
    "sessions",
    "state_sort_key",
    # Learning curves (curves)
    "CORRECT_RESPONSES",
    "CRITERION_SCHEMA",
    "CURVE_SCHEMA",
    "curves",
    "turns_to_criterion",
    # every table at once, and markdown (report)
    "all_tables",
    "concat_frames",
    "to_markdown",
    # Fig. 3 walk and tightening (scaffolding)
    "TIGHTENING_SCHEMA",
    "WALK_SCHEMA",
    "tightening",
    "tightening_of_ranges",
    "yes_no_walk",
    # Stages of the No-ratio (stages)
    "MAX_STAGE_UTTERANCES",
    "STAGE_SCHEMA",
    "change_points",
    "change_points_batch",
    "segment_cost",
    "stages",
    "stages_of_ranges",
    # Table I, outcomes, durations (tables)
    "KEY_ACTIONS",
    "OUTCOME_SCHEMA",
    "durations",
    "outcome_table",
    "outcomes",
    "pivot_outcomes",
    "utterance_table",
    "utterance_table_of_ranges",
    # The per-turn table every other analysis starts from (turns)
    "TURN_SCHEMA",
    "turns",
    "with_turns",
]
