"""What the figures plot, as polars frames: pure functions of the export tables.

No matplotlib here (and no I/O, no clock): every function takes the per-kind tables of
:mod:`dalog.tables.export` (what :mod:`dalog.analysis` takes) and returns a tidy frame that one
drawing function of :mod:`dalog.figures` turns into a figure. Tests check these frames
against the events; the drawing tests check the figures' structure.

Decisions (written down here, relied on by the figures and ``docs``):

* **Fixed process** (Fig. 3's green line): the selection probability of one fixed
  (block, action), not of whichever action was chosen. Defaults per learner in
  :data:`FIXED_PROCESS`: switching ``process.recall`` (the paper's 'recall &
  comparison'), stepwise ``motion.nod``. Its state is the particle's; after a split the
  parent's curve ends and the ``_yes``/``_no`` children's begin.
* **Variant** of a state: ``""`` for a particle's state before any split, ``"yes"`` /
  ``"no"`` for its children (Figs. 8-10: before split, Yes-utterances, No-utterances).
* **Correct response** (learning curves across seeds): for a particle and an utterance
  label, the action :data:`dalog.analysis.CORRECT_RESPONSES` names for the state such an
  utterance uses at that turn (the particle's state, or its ``_yes``/``_no`` child from
  the split turn on). A block that lists a ``_yes``/``_no`` child of the particle takes
  its ``"*"`` default for the unlisted label; one that lists none takes the particle's.
* **Group** of a session (learning curves): its simulated teacher's persona
  (``metadata.teacher``) when there is one, else its participant; with its learner.
  Statistics at a turn use the sessions that reached that turn (``n`` says how many).
* **Long sessions are drawn binned** (Fig. 3, Figs. 8-10, the learning curves): a session of at most
  :data:`EXACT_TURNS` turns is drawn point by point, as recorded. A longer one has more
  points per line than a figure has pixels (a million turns across ~2,000 pixels), so
  its turns are cut into :data:`BINS` bins of equal width (:func:`bin_width`) and each
  series (a curve, or one reward's markers of a particle) keeps, per bin, its first and
  last point and its lowest and highest one (the "M4" reduction): at most ``4 * BINS``
  points per line, every extreme and every bin's ends kept, so the drawn line covers
  the pixels the full one covers. The points are computed :data:`CHUNK_TURNS` turns
  (whole bins) at a time, each chunk a query whose filter on the turn is pushed into
  the scan (:func:`chunks`, :func:`thin`): memory does not grow with the session.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Final

import msgspec
import polars as pl

from dalog import analysis as an
from dalog.analysis._base import collect
from dalog.analysis.curves import curves_lazy
from dalog.errors import DalogError

Tables = an.Tables

#: learner -> (block, action) of Fig. 3's right axis.
FIXED_PROCESS: Final[Mapping[str, tuple[str, str]]] = {
    "switching": ("process", "recall"), "stepwise": ("motion", "nod")}
#: learner -> the block whose actions Figs. 8-10 show by default.
CURVE_BLOCK: Final[Mapping[str, str]] = {"switching": "process", "stepwise": "motion"}
VARIANTS: Final = ("", "yes", "no")
REPLICATION_SCHEMA: Final[dict[str, pl.DataType]] = {
    "participant": pl.String(), "cell": pl.String(), "paper": pl.Float64(),
    "median": pl.Float64(), "lo": pl.Float64(), "hi": pl.Float64()}

_STR = pl.String()
#: Sessions of at most this many turns are drawn exactly; longer ones binned (above).
EXACT_TURNS: Final = 5000
#: Bins across a long session's turns: at most 4 points (first, min, max, last) each.
BINS: Final = 1000
#: A long session is queried this many turns (about; whole bins) at a time (measured at
#: 10^6 turns: 65,536 -> 309 MB, 16,384 -> 285 MB and twice the time, 4,096 -> 278 MB).
CHUNK_TURNS: Final = 1 << 14


def bin_width(turns: int) -> int:
    """Turns per bin of a session of ``turns`` turns: 1 (every point) up to
    :data:`EXACT_TURNS`, else ``ceil(turns / BINS)``."""
    return 1 if turns <= EXACT_TURNS else math.ceil(turns / BINS)


def binned_text(width: int, *, band: bool = False) -> str:
    """The caption's note of a binned figure (``""`` when every point is drawn)."""
    if width <= 1:
        return ""
    text = (f"drawn binned: {width:,} turns a bin (each line's first, lowest, highest and "
            "last point")
    return text + ("; the band: the bin's lowest and highest)" if band else ")")


def chunks(width: int, last_turn: int) -> list[tuple[int, int]]:
    """``[lo, hi)`` turn ranges of whole bins of ``width`` covering turns 0..``last_turn``,
    about :data:`CHUNK_TURNS` each (one range when ``width`` is 1: a short session)."""
    if width <= 1:
        return [(0, max(last_turn, 0) + 1)]
    step = max(1, CHUNK_TURNS // width) * width
    return [(lo, lo + step) for lo in range(0, max(last_turn, 0) + 1, step)]


def last_turn(tables: Tables, file: str | None = None) -> int:
    """The last turn of ``file`` (None: of any session) with a reward (0 when none): a
    scan of two columns."""
    r = tables.get("reward")
    if r is None:
        return 0
    rows = r.lazy() if file is None else r.lazy().filter(pl.col("file") == file)
    t = collect(rows.select(pl.col("turn").max(), pl.col("judged_turn").max()))
    return max((int(v) for v in t.row(0) if v is not None), default=0)


def thin(lf: pl.LazyFrame, by: Sequence[str], *, width: int, x: str = "turn",
         y: str = "p") -> pl.DataFrame:
    """``lf``'s points (columns ``by``, ``x``, ``y``) per series ``by``: all of them
    when ``width`` is 1, else per bin of ``width`` consecutive ``x`` the first, lowest,
    highest and last point (module docstring), sorted by ``by`` and ``x``.

    Computed by polars' streaming engine: its state is a row per series and bin."""
    keys = list(by)
    if width <= 1:
        return collect(lf.select(*keys, x, y))
    xs, ys = pl.col(x), pl.col(y)
    per_bin = collect(lf.select(*keys, x, y).with_columns(_bin=xs // width)
                      .group_by(*keys, "_bin")
                      .agg(xs.min().alias("_x0"), ys.get(xs.arg_min()).alias("_y0"),
                           xs.get(ys.arg_min()).alias("_x1"), ys.min().alias("_y1"),
                           xs.get(ys.arg_max()).alias("_x2"), ys.max().alias("_y2"),
                           xs.max().alias("_x3"), ys.get(xs.arg_max()).alias("_y3")))
    points = pl.concat([per_bin.select(*keys, pl.col(f"_x{i}").alias(x),
                                       pl.col(f"_y{i}").alias(y)) for i in range(4)])
    return points.unique(subset=[*keys, x], keep="first", maintain_order=True).sort(
        [*keys, x], maintain_order=True)


def variant_of(state: pl.Expr) -> pl.Expr:
    """A state key's variant: ``"yes"``/``"no"`` of a split child, ``""`` of a parent."""
    tail = state.str.extract(r"_(yes|no)$", 1)
    return tail.fill_null("")


def particle_of(state: pl.Expr) -> pl.Expr:
    """A state key's particle (``ka_no`` -> ``ka``)."""
    return state.str.replace(r"_(yes|no)$", "")


# --------------------------------------------------------------------------- sessions


def session_info(tables: Tables) -> pl.DataFrame:
    """One row per session: file, participant, learner, seed, teacher, params, turns.

    ``params`` is the session's parameters as one ``name=value`` string (sorted), for
    captions; ``teacher`` is the simulated teacher's persona or null.
    """
    start = tables.get("session_start")
    base = an.sessions(tables)
    turns = an.durations(tables).select("file", "turns")
    if start is None:
        return (base.join(turns, on="file", how="left")
                .with_columns(seed=pl.lit(None, dtype=pl.Int64()),
                              teacher=pl.lit(None, dtype=_STR),
                              params=pl.lit("", dtype=_STR)))
    # The export's fixed schema: params and metadata are JSON strings (dalog.tables.export).
    info = (start.lazy().select("file", "seed", "params", "metadata")
            .unique(subset="file", keep="first").collect()
            .with_columns(
                pl.col("metadata").str.json_path_match("$.teacher").alias("teacher"),
                pl.col("params").map_elements(_params_text, return_dtype=_STR))
            .select("file", "seed", "teacher", "params"))
    return (base.join(turns, on="file", how="left").join(info, on="file", how="left")
            .sort("participant", "file"))


def _params_text(params: str) -> str:
    """``{"alpha": 0.1, ...}`` (JSON) as ``alpha=0.1, ...`` (sorted, as in a caption)."""
    values = msgspec.json.decode(params) if params else {}
    return ", ".join(f"{k}={str(v).lower() if isinstance(v, bool) else v}"
                     for k, v in sorted(values.items()))


def one_session(tables: Tables, file: str | None = None) -> dict[str, object]:
    """The :func:`session_info` row of ``file`` (the only session when None) as a dict."""
    info = session_info(tables)
    if file is not None:
        info = info.filter(pl.col("file") == file)
    if info.height == 0:
        raise DalogError(f"{file or 'the tables'}: no session to draw")
    if info.height > 1:
        raise DalogError(f"{info.height} sessions given where one figure shows one session")
    return info.row(0, named=True)


def world_particles(tables: Tables) -> list[str]:
    """The particles of the sessions' worlds (world order), as :mod:`dalog.analysis`."""
    return an.particles_of(tables)


# --------------------------------------------------------------------------- Fig. 3


def walk(tables: Tables, *, file: str | None = None, width: int = 1) -> pl.DataFrame:
    """Fig. 3's dots: per session and particle, (turn, cumulative Yes−No, reward, label)
    (:func:`dalog.analysis.yes_no_walk`'s). Of one ``file``, binned by ``width`` turns
    per particle and reward value (:func:`thin`, without ``label``), from
    :func:`walk_of`: a narrow query of one session's rewards and utterances."""
    if file is None:
        return an.yes_no_walk(tables).select("file", "particle", "turn", "cum", "reward",
                                             "label")
    if width <= 1:
        return walk_of(tables, file)
    parts: list[pl.DataFrame] = []
    carry: dict[str, int] = {}
    for lo, hi in chunks(width, last_turn(tables, file)):
        w = walk_of(tables, file, turns=(lo, hi), start=carry)
        if w.is_empty():
            continue
        carry = carry | dict(w.group_by("particle").agg(pl.col("cum").last()).iter_rows())
        parts.append(thin(w.lazy(), ["file", "particle", "reward"], x="turn", y="cum",
                          width=width))
    if not parts:
        return walk_of(tables, file).drop("label")
    return pl.concat(parts)


_WALK_COLS: Final[dict[str, pl.DataType]] = {
    "file": _STR, "turn": pl.Int64(), "seq": pl.Int64(), "judged_turn": pl.Int64(),
    "value": pl.Int64(), "particle": _STR, "label": _STR}


def walk_of(tables: Tables, file: str, *, turns: tuple[int, int] | None = None,
            start: Mapping[str, int] | None = None) -> pl.DataFrame:
    """:func:`walk` of one session, computed on only the columns it needs (an answered
    turn's particle and label, as corrected, and its reward; :mod:`dalog.analysis.turns`'
    rules), in small dtypes: a few bytes per turn, not a turn table's hundred. Only the
    turns in ``[lo, hi)`` if given, each particle's walk starting at ``start[particle]``
    (default 0): the walk of a session a chunk of turns at a time.

    Columns file, particle, turn, cum, reward, label; by particle (world order), turn."""
    from dalog.analysis._base import frame_of
    from dalog.analysis.turns import latest_of

    here = pl.col("file") == file
    if turns is not None:
        lo, hi = turns
        judged = here & (pl.col("judged_turn") >= lo) & (pl.col("judged_turn") < hi)
        here &= (pl.col("turn") >= lo) & (pl.col("turn") < hi)
    else:
        judged = here
    rewards = (frame_of(tables, "reward", _WALK_COLS).filter(judged)
               .select(pl.col("judged_turn").alias("turn"),
                       pl.col("value").cast(pl.Int8()).alias("reward")))
    utterance = (frame_of(tables, "utterance", _WALK_COLS).filter(here)
                 .select("turn", pl.col("particle").cast(pl.Categorical()),
                         pl.col("label").cast(pl.Categorical()),
                         pl.col("seq").alias("_useq")))
    correction = (frame_of(tables, "correction", _WALK_COLS).filter(here).group_by("turn")
                  .agg(latest_of("particle").alias("_cparticle"),
                       latest_of("label").alias("_clabel"),
                       pl.col("seq").filter(pl.col("label").is_not_null()).max()
                       .alias("_clseq")))
    later_label = pl.col("_clabel").is_not_null() & (
        pl.col("_useq").is_null() | (pl.col("_clseq") > pl.col("_useq")))
    steps = collect(
        rewards.join(utterance, on="turn", how="left")
        .join(correction, on="turn", how="left")
        .select("turn", "reward",
                pl.coalesce(pl.col("_cparticle"), pl.col("particle").cast(_STR))
                .cast(pl.Categorical()).alias("particle"),
                pl.when(later_label).then(pl.col("_clabel"))
                .otherwise(pl.col("label").cast(_STR)).cast(pl.Categorical())
                .alias("label"))
        .filter(pl.col("particle").is_not_null() & pl.col("label").is_not_null()))
    ps = an.particles_of(tables)
    order = {p: i for i, p in enumerate(ps)}
    heard = steps["particle"].unique().cast(_STR).to_list()
    rank = {p: order.get(p, len(ps)) for p in heard}
    out = (steps.with_columns(_o=pl.col("particle").cast(_STR).replace_strict(
                rank, return_dtype=pl.Int32()))
           .sort("_o", "particle", "turn")
           .with_columns(cum=pl.when(pl.col("label") == "yes").then(1).otherwise(-1)
                         .cast(pl.Int32()).cum_sum().over("particle")))
    if start:
        out = out.with_columns(pl.col("cum") + pl.col("particle").cast(_STR).replace_strict(
            dict(start), default=0, return_dtype=pl.Int32()))
    return out.select(pl.lit(file, dtype=_STR).alias("file"),
                      pl.col("particle").cast(_STR), "turn", pl.col("cum").cast(pl.Int64()),
                      pl.col("reward").cast(pl.Int64()), pl.col("label").cast(_STR))


def fixed_process(tables: Tables, *, block: str, action: str, file: str | None = None,
                  width: int = 1) -> pl.DataFrame:
    """P(``action`` | state) of ``block`` by turn: file, particle, variant, state, turn, p
    (of ``file`` only if given; binned by ``width`` turns: :func:`thin`).

    Rows by file, particle, variant (parent first), turn.
    """
    rows = pl.col("action") == action
    if file is not None:
        rows &= pl.col("file") == file
    cols = ("file", particle_of(pl.col("state")).alias("particle"),
            variant_of(pl.col("state")).alias("variant"), "state", "turn", "p")
    out = _thin_curves(tables, block, rows, cols, ["file", "particle", "variant", "state"],
                       file=file, width=width)
    return out.sort("file", "particle", "variant", "turn", maintain_order=True)


def _thin_curves(tables: Tables, block: str, rows: pl.Expr, cols: Sequence[str | pl.Expr],
                 by: Sequence[str], *, file: str | None, width: int) -> pl.DataFrame:
    """The curves' ``rows`` of ``block`` as ``cols``, thinned per ``by`` (:func:`thin`),
    a chunk of turns at a time (:func:`chunks`) for a long session's ``file``."""
    if width <= 1 or file is None:
        return thin(curves_lazy(tables, [block], rows=rows).select(*cols), by, width=width)
    parts = []
    for lo, hi in chunks(width, last_turn(tables, file)):
        these = (pl.col("file") == file) & (pl.col("turn") >= lo) & (pl.col("turn") < hi)
        lf = curves_lazy(tables, [block], rows=rows, snapshots=these).select(*cols)
        parts.append(thin(lf, by, width=width))
    return pl.concat(parts)


def fixed_process_of(learner: str, override: str | None = None) -> tuple[str, str]:
    """``(block, action)`` of Fig. 3's right axis: ``override`` ("block.action") or the
    learner's default."""
    if override:
        block, dot, action = override.partition(".")
        if not dot or not block or not action:
            raise DalogError(f"--process {override!r}: expected BLOCK.ACTION, e.g. "
                             "process.recall")
        return block, action
    if learner not in FIXED_PROCESS:
        raise DalogError(f"learner '{learner}' has no default fixed process: "
                         "give --process BLOCK.ACTION")
    return FIXED_PROCESS[learner]


# --------------------------------------------------------------------------- Figs. 8-10


def state_curves(tables: Tables, *, block: str, particle: str, file: str | None = None,
                 width: int = 1) -> pl.DataFrame:
    """Figs. 8-10: P(action | state) of ``block`` for ``particle``'s states by turn (of
    ``file`` only if given; binned by ``width`` turns: :func:`thin`).

    Columns file, variant ("", "yes", "no"), state, action, turn, p; the parent's curve
    ends at its split turn, the children's start there. Sorted by action, variant, turn.
    """
    rows = particle_of(pl.col("state")) == particle
    if file is not None:
        rows &= pl.col("file") == file
    cols = ("file", variant_of(pl.col("state")).alias("variant"), "state", "action", "turn",
            "p")
    out = _thin_curves(tables, block, rows, cols, ["file", "variant", "state", "action"],
                       file=file, width=width)
    return out.sort("action", "variant", "turn", maintain_order=True)


def split_turns(tables: Tables, *, block: str) -> pl.DataFrame:
    """Split turn per (file, parent state) of ``block``."""
    t = tables.get("state_split")
    if t is None:
        return pl.DataFrame(schema={"file": _STR, "state": _STR, "turn": pl.Int64()})
    return (t.lazy().filter(pl.col("block") == block)
            .group_by("file", pl.col("parent").alias("state")).agg(pl.col("turn").min())
            .sort("file", "state").collect())


def block_actions(tables: Tables, block: str) -> list[str]:
    """The actions of ``block`` in the recordings, in snapshot order: those of the
    block's snapshots at its first turn (a learner's block has one set of actions for
    every state, children copying their parent's), found without reading the others."""
    snap = tables.get("q_snapshot")
    if snap is not None and "states" in snap.lazy().collect_schema().names():
        first = collect(snap.lazy().filter(pl.col("block") == block)
                        .select(pl.col("turn").min())).item()
        if first is None:
            return []
        at = pl.col("turn") == first
    else:
        at = None
    c = collect(curves_lazy(tables, [block], snapshots=at).select("action"))
    return c["action"].unique(maintain_order=True).to_list()


# --------------------------------------------------------------------------- Table II


def table2_cells(tables: Tables, *, at_turn: int | None = None) -> pl.DataFrame:
    """Table II as long rows: file, participant, learner, turns, cell, order, p.

    Switching: the paper's six cells (``yo.memorize`` ... ``ka.none``). Stepwise: the
    correct response's probability of each state the session has (``ka_yes.nod``,
    ``ka_no.shake``, ``ne.nee``...), in particle order. ``p`` is null where a session
    lacks a cell another session of its learner has.
    """
    long = an.outcomes(tables, at_turn=at_turn)
    keyed: list[pl.DataFrame] = []
    for learner in long["learner"].unique(maintain_order=True).to_list():
        sub = long.filter(pl.col("learner") == learner)
        if learner == "switching":
            spec = an.KEY_ACTIONS["switching"]
            wanted = pl.DataFrame(
                [(b, s, a, i) for i, (b, s, a) in enumerate(spec)],
                schema={"block": _STR, "state": _STR, "action": _STR, "order": pl.Int64()},
                orient="row")
            keyed.append(sub.join(wanted, on=["block", "state", "action"], how="inner")
                         .with_columns(cell=pl.col("state") + "." + pl.col("action")))
            continue
        correct = an.CORRECT_RESPONSES.get(learner, {})
        rows = []
        for block, state, action in sub.select("block", "state", "action").unique(
                maintain_order=True).iter_rows():
            if _correct_action(correct.get(block, {}), state) == action:
                rows.append((block, state, action))
        ps = an.particles_of(tables)
        order = sorted({(b, s) for b, s, _ in rows},
                       key=lambda bs: (an.state_sort_key(bs[1], ps), bs[0]))
        rank = {bs: i for i, bs in enumerate(order)}
        wanted = pl.DataFrame([(b, s, a, rank[(b, s)]) for b, s, a in rows],
                              schema={"block": _STR, "state": _STR, "action": _STR,
                                      "order": pl.Int64()}, orient="row")
        keyed.append(sub.join(wanted, on=["block", "state", "action"], how="inner")
                     .with_columns(cell=pl.col("state") + "." + pl.col("action")))
    schema = {"file": _STR, "participant": _STR, "learner": _STR, "turns": pl.Int64(),
              "cell": _STR, "order": pl.Int64(), "p": pl.Float64()}
    if not keyed:
        return pl.DataFrame(schema=schema)
    out = pl.concat(keyed, how="diagonal_relaxed").select(list(schema))
    return out.sort("learner", "participant", "file", "order")


def _correct_action(block_spec: Mapping[str, str], state: str) -> str | None:
    """The correct action of a recorded state (``ka``, ``ka_no``...) of one block."""
    if state.endswith(("_yes", "_no")):
        particle, _, label = state.rpartition("_")
        return correct_action_for(block_spec, particle, label)
    return block_spec.get(state, block_spec.get("*"))


# --------------------------------------------------------------------------- seeds


def correct_action_for(block_spec: Mapping[str, str], particle: str, label: str) -> str | None:
    """The correct action of ``block`` for an utterance with ``particle`` and ``label``."""
    child = f"{particle}_{label}"
    if child in block_spec:
        return block_spec[child]
    if any(k.startswith(f"{particle}_") for k in block_spec):
        return block_spec.get("*")
    return block_spec.get(particle, block_spec.get("*"))


# --------------------------------------------------------------------------- replication


#: The proper-score columns ``dalog replicate --table`` adds (kept when present).
REPLICATION_SCORES: Final = ("crps", "null_crps")


def replication_frame(data: pl.DataFrame) -> pl.DataFrame:
    """``data`` checked against :data:`REPLICATION_SCHEMA` (one row per Table II cell),
    cast, in input order; DalogError naming what is missing or wrong."""
    missing = [c for c in REPLICATION_SCHEMA if c not in data.columns]
    if missing:
        raise DalogError(f"replication table: missing column(s) {', '.join(missing)} "
                         f"(expected {', '.join(REPLICATION_SCHEMA)})")
    try:
        out = data.select([pl.col(c).cast(t) for c, t in REPLICATION_SCHEMA.items()])
    except pl.exceptions.PolarsError as exc:
        raise DalogError(f"replication table: {str(exc).splitlines()[0]}") from None
    if out.height == 0:
        raise DalogError("replication table: no rows")
    bad = out.filter((pl.col("lo") > pl.col("hi")) | (pl.col("median") < pl.col("lo"))
                     | (pl.col("median") > pl.col("hi")))
    if bad.height:
        r = bad.row(0, named=True)
        raise DalogError(f"replication table: {r['participant']} {r['cell']}: expected "
                         f"lo <= median <= hi, got {r['lo']}, {r['median']}, {r['hi']}")
    dup = out.group_by("participant", "cell").len().filter(pl.col("len") > 1)
    if dup.height:
        r = dup.row(0, named=True)
        raise DalogError(f"replication table: {r['participant']} {r['cell']} appears "
                         f"{r['len']} times")
    return out


def read_replication(path: str) -> pl.DataFrame:
    """A replication table from a parquet or CSV file (the output of ``dalog replicate``)."""
    from pathlib import Path

    p = Path(path)
    if not p.is_file():
        raise DalogError(f"{p}: no such file")
    try:
        if p.suffix == ".parquet":
            df = pl.read_parquet(p)
        elif p.suffix in (".csv", ".tsv"):
            df = pl.read_csv(p, separator="\t" if p.suffix == ".tsv" else ",")
        else:
            raise DalogError(f"{p}: expected a .parquet or .csv replication table")
    except (pl.exceptions.PolarsError, OSError) as exc:
        raise DalogError(f"{p}: {str(exc).splitlines()[0]}") from None
    out = replication_frame(df)
    scores = [c for c in REPLICATION_SCORES if c in df.columns]
    if len(scores) == len(REPLICATION_SCORES):  # the proper scores, when the table has them
        try:
            out = out.with_columns(df.select(pl.col(c).cast(pl.Float64) for c in scores))
        except pl.exceptions.PolarsError as exc:
            raise DalogError(f"{p}: {str(exc).splitlines()[0]}") from None
    return out
