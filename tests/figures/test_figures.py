"""dalog.figures and ``dalog figure``: each figure's structure against the events.

Structure, not pixels: the axes, each line's data, markers and colours, labels, legend
entries and the caption, for figures built from a hand-made session whose values are
known (``handmade``), simulated sessions and a replication frame built here.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import msgspec
import numpy as np
import polars as pl
import pytest
from matplotlib.colors import to_hex
from matplotlib.figure import Figure

from dalog import events as ev
from dalog import figures as fg
from dalog.errors import DalogError, OutputExistsError
from dalog.figures import bands, data
from dalog.figures._style import NEGATIVE, POSITIVE, PROCESS, VARIANT_STYLE
from dalog.tables.export import concat_tables, tables

from handmade import split_session

ROOT = Path(__file__).resolve().parents[2]


def lines_by_label(fig: Figure) -> dict[str, list[object]]:
    out: dict[str, list[object]] = {}
    for ax in fig.axes:
        for line in ax.get_lines():
            out.setdefault(str(line.get_label()), []).append(line)
    return out


def legend_labels(fig: Figure) -> list[str]:
    (leg,) = fig.legends
    return [t.get_text() for t in leg.get_texts()]


def xy(line: object) -> list[tuple[float, float]]:
    x, y = line.get_data()  # type: ignore[attr-defined]
    return [(float(a), float(b)) for a, b in zip(x, y, strict=True)]


@pytest.fixture(scope="module")
def hand() -> dict[str, pl.DataFrame]:
    return tables(split_session(), file="hand.mcap")


@pytest.fixture(scope="module")
def switching() -> dict[str, pl.DataFrame]:
    from dalog.replication.simulate import simulate

    return tables(simulate("staged", "switching", seed=2, turns=80), file="staged.mcap")


@pytest.fixture(scope="module")
def seeds() -> dict[str, pl.DataFrame]:
    from dalog.replication.simulate import simulate

    return concat_tables(tables(simulate(p, "stepwise", seed=s, turns=40),
                                file=f"{p}-{s}.mcap")
                         for p in ("tightening", "patient") for s in (1, 2, 3, 4))


# ------------------------------------------------------------------------------ Fig. 3


def test_fig3_draws_the_walk_rewards_and_the_fixed_process(
        hand: dict[str, pl.DataFrame]) -> None:
    fig = fg.fig3(hand)
    assert len(fig.axes) == 2  # one particle heard (ka): its axes and the right axis
    left, right = fig.axes
    lines = lines_by_label(fig)
    (pos,) = lines["reward +1"]
    (neg,) = lines["reward −1"]
    # Yes, Yes, No, Yes rewarded +, +, -, +: 1, 2, 1, 2
    assert xy(pos) == [(1, 1), (2, 2), (4, 2)] and xy(neg) == [(3, 1)]
    assert pos.get_marker() == "o" and neg.get_marker() == "^"
    assert to_hex(pos.get_color()) == POSITIVE and to_hex(neg.get_color()) == NEGATIVE
    # the fixed process (stepwise: motion nod) before the split and in the Yes state
    (p_ka,) = lines["P(nod) (right axis)"]
    assert xy(p_ka) == [(1, pytest.approx(0.6)), (2, pytest.approx(0.7)),
                        (3, pytest.approx(0.8))]
    (p_yes,) = lines["P(nod), Yes-state after split"]
    assert xy(p_yes) == [(3, pytest.approx(0.85)), (4, pytest.approx(0.9))]
    assert to_hex(p_ka.get_color()) == PROCESS and p_ka.axes is right
    assert right.get_ylim() == (0.0, 1.02)
    assert left.get_xlabel() == "utterances (turn)"
    assert left.get_ylabel() == "Yes − No utterances with ka"
    assert "P(nod)" in right.get_ylabel()
    assert legend_labels(fig)[:2] == ["reward +1", "reward −1"]
    cap = fg.caption_of(fig)
    assert "hand.mcap" in cap and "H1" in cap and "stepwise" in cap and "alpha=0.1" in cap


def test_fig3_of_switching_plots_p_recall_not_the_chosen_action(
        switching: dict[str, pl.DataFrame]) -> None:
    fig = fg.fig3(switching)
    assert len(fig.axes) == 6  # three particles, two y axes each
    recall = data.fixed_process(switching, block="process", action="recall")
    lines = lines_by_label(fig)["P(recall) (right axis)"]
    for line, particle in zip(lines, ("yo", "ne", "ka"), strict=True):
        want = recall.filter(pl.col("particle") == particle)
        assert xy(line) == [(t, pytest.approx(p))
                            for t, p in want.select("turn", "p").iter_rows()]
    titles = [t for t in (ax.get_title(loc="left") for ax in fig.axes) if t]
    assert titles == ["(a) yo", "(b) ne", "(c) ka"]


def test_fig3_refuses_a_particle_the_world_lacks(hand: dict[str, pl.DataFrame]) -> None:
    with pytest.raises(DalogError, match="--particle zo"):
        fg.fig3(hand, particles=["zo"])
    with pytest.raises(DalogError, match=r"BLOCK\.ACTION"):
        fg.fig3(hand, process="recall")


# ------------------------------------------------------------------------------ Figs. 8-10


def test_curves_one_panel_per_action_with_the_papers_markers(
        hand: dict[str, pl.DataFrame]) -> None:
    fig = fg.fig_curves(hand)
    assert [ax.get_title(loc="left") for ax in fig.axes] == ["(a) a nod", "(b) a head shake"]
    nod = fig.axes[0]
    by = {str(line.get_label()): line for line in nod.get_lines()}
    for variant, label in (("", "before split"), ("yes", "Yes-utterances"),
                           ("no", "No-utterances")):
        st = VARIANT_STYLE[variant]
        assert by[label].get_marker() == st["marker"]
        assert to_hex(by[label].get_color()) == st["color"]
    assert xy(by["before split"]) == [(1, pytest.approx(0.6)), (2, pytest.approx(0.7)),
                                      (3, pytest.approx(0.8))]
    assert xy(by["No-utterances"]) == [(3, pytest.approx(0.7)), (4, pytest.approx(0.7))]
    assert xy(by["state split"])[0][0] == 3  # the dotted line at the split turn
    assert len({to_hex(by[k].get_color()) for k in ("before split", "Yes-utterances",
                                                     "No-utterances")}) == 3
    assert nod.get_ylim() == (-0.02, 1.02) and nod.get_xlabel() == "utterances (turn)"
    assert legend_labels(fig) == ["before split", "Yes-utterances", "No-utterances",
                                  "state split"]
    assert "split at turn 3" in fg.caption_of(fig)


def test_curves_of_chosen_actions_and_bad_names(hand: dict[str, pl.DataFrame]) -> None:
    fig = fg.fig_curves(hand, actions=["shake"], particle="ka")
    assert len(fig.axes) == 1 and fig.get_figwidth() == fg.SINGLE
    with pytest.raises(DalogError, match="not an action"):
        fg.fig_curves(hand, actions=["wave"])
    with pytest.raises(DalogError, match="no snapshots"):
        fg.fig_curves(hand, block="process")


# ------------------------------------------------------------------------------ Table II


def test_table2_heat_map_has_the_papers_cells_and_values() -> None:
    from dalog import analysis as an
    from dalog.tables.load import read_tables

    files = sorted((ROOT / "recordings").glob("*.mcap"))
    tabs = read_tables(files)
    fig = fg.table2(tabs)
    axes = [ax for ax in fig.axes if ax.images]
    assert len(axes) == 2  # switching (the paper's Table II) first, then stepwise
    sw = axes[0]
    assert [t.get_text() for t in sw.get_xticklabels()] == [
        "yo\nmemorize", "yo\nnone", "ne\nrecall", "ne\nnee", "ka\nrecall", "ka\nnone"]
    want = an.outcome_table(an.of_learner(tabs, "switching"))
    grid = np.asarray(sw.images[0].get_array())
    assert grid.shape == (want.height, 6)
    cols = ["yo.memorize", "yo.none", "ne.recall", "ne.nee", "ka.recall", "ka.none"]
    np.testing.assert_allclose(grid, want.select(cols).to_numpy())
    texts = {t.get_text() for t in sw.texts}
    assert f"{want['ne.nee'][0]:.3f}" in texts
    rows = [t.get_text() for t in sw.get_yticklabels()]
    assert rows == [f"{p} ({n} U.)" for p, n in want.select("participant", "turns").rows()]
    bar = [ax for ax in fig.axes if not ax.images]
    assert bar and bar[0].get_ylabel() == "selection probability"
    assert "10 sessions" in fg.caption_of(fig)


# ------------------------------------------------------------------------------ seeds


def test_learning_curves_show_median_and_band_per_turn(
        seeds: dict[str, pl.DataFrame]) -> None:
    fig = fg.learning_curves(seeds)
    assert len(fig.axes) == 2 * 3  # two personas, three particles
    curves = bands.correct_curves(seeds, block="motion")
    groups = bands.session_groups(seeds)
    patient = groups.filter(pl.col("file") == "patient-1.mcap")["group"][0]
    first = curves["group"].unique(maintain_order=True).sort()[0]  # rows in group order
    ka_yes = curves.filter((pl.col("group") == patient) & (pl.col("particle") == "ka")
                           & (pl.col("label") == "yes") & (pl.col("turn") == 30))
    assert ka_yes.height == 4  # one value per seed
    ax = fig.axes[2 if patient == first else 5]  # the patient persona's ka panel
    (median,) = [ln for ln in ax.get_lines() if ln.get_label() == "Yes-utterances: median"]
    got = dict(xy(median))
    assert got[30] == pytest.approx(float(np.median(ka_yes["p"].to_numpy())))
    (band,) = [c for c in ax.collections if c.get_label() == "Yes-utterances: 5–95 % band"]
    assert band.get_paths()
    assert "Yes-utterances: median" in legend_labels(fig)
    assert "sessions per group: 4" in fg.caption_of(fig)


def test_correct_response_uses_the_split_child_from_the_split_turn(
        hand: dict[str, pl.DataFrame]) -> None:
    c = bands.correct_curves(hand, block="motion", particles=["ka"])
    yes = c.filter(pl.col("label") == "yes").select("turn", "state", "action", "p").rows()
    assert yes == [(1, "ka", "nod", pytest.approx(0.6)), (2, "ka", "nod", pytest.approx(0.7)),
                   (3, "ka_yes", "nod", pytest.approx(0.85)),
                   (4, "ka_yes", "nod", pytest.approx(0.9))]
    no = c.filter(pl.col("label") == "no").select("turn", "state", "action").rows()
    assert no == [(1, "ka", "shake"), (2, "ka", "shake"), (3, "ka_no", "shake"),
                  (4, "ka_no", "shake")]


# ------------------------------------------------------------------------------ replication


def replication_frame() -> pl.DataFrame:
    return pl.DataFrame({
        "participant": ["P1", "P1", "P2", "P2"],
        "cell": ["yo.memorize", "ne.nee", "yo.memorize", "ne.nee"],
        "paper": [0.003, 0.947, 0.133, 0.004],
        "median": [0.05, 0.9, 0.5, 0.1], "lo": [0.0, 0.8, 0.3, 0.01],
        "hi": [0.2, 0.99, 0.7, 0.3]})


def test_replication_panel_per_cell_with_paper_and_interval() -> None:
    fig = fg.replication(replication_frame(), source="rep.parquet")
    visible = [ax for ax in fig.axes if ax.get_visible()]
    assert len(visible) == 2
    titles = [ax.get_title(loc="left") for ax in visible]
    assert titles == ["yo.memorize (1/2 inside, 1 sharp)", "ne.nee (1/2 inside, 1 sharp)"]
    paper = [ln for ln in visible[0].get_lines() if ln.get_label() == "paper (Table II)"]
    assert xy(paper[0]) == [(0, pytest.approx(0.003)), (1, pytest.approx(0.133))]
    assert [t.get_text() for t in visible[0].get_xticklabels()] == ["P1", "P2"]
    assert legend_labels(fig) == ["paper (Table II)", "simulated: median, 5-95 % interval"]
    assert "2 of 4 cells inside the interval (2 sharp" in fg.caption_of(fig)


def test_replication_shows_wide_intervals_apart_and_the_skill() -> None:
    """A [0, 1] interval holds the paper's value but is drawn grey and counted wide; with
    the proper-score columns the titles and caption give the CRPS skill."""
    frame = replication_frame().with_columns(
        lo=pl.Series([0.0, 0.8, 0.0, 0.01]), hi=pl.Series([0.2, 0.99, 1.0, 0.3]),
        crps=pl.Series([0.02, 0.03, 0.3, 0.1]), null_crps=pl.Series([0.2, 0.4, 0.3, 0.2]))
    fig = fg.replication(frame)
    visible = [ax for ax in fig.axes if ax.get_visible()]
    assert visible[0].get_title(loc="left") == "yo.memorize (2/2 inside, 1 sharp; skill 0.36)"
    assert "simulated, interval wider than 0.5" in legend_labels(fig)
    assert "1 wide: wider than 0.5, in grey" in fg.caption_of(fig)
    assert "CRPS skill against the mismatched-participant null 0.591" in fg.caption_of(fig)


def test_replication_table_is_checked() -> None:
    bad = replication_frame().drop("hi")
    with pytest.raises(DalogError, match="missing column"):
        fg.replication(bad)
    inverted = replication_frame().with_columns(lo=pl.lit(0.95))
    with pytest.raises(DalogError, match="lo <= median <= hi"):
        fg.replication(inverted)


# ------------------------------------------------------------------------------ files


def test_save_writes_vector_formats_atomically(tmp_path: Path,
                                               hand: dict[str, pl.DataFrame]) -> None:
    fig = fg.fig_curves(hand)
    targets = fg.outputs(tmp_path / "fig9", None)
    assert [p.name for p in targets] == ["fig9.png", "fig9.svg", "fig9.pdf"]
    fg.save(fig, targets)
    assert (tmp_path / "fig9.pdf").read_bytes().startswith(b"%PDF")
    svg = (tmp_path / "fig9.svg").read_text()
    assert "<svg" in svg and "<text" in svg and "a head shake" in svg  # text stays text
    assert (tmp_path / "fig9.png").read_bytes()[:4] == b"\x89PNG"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["fig9.pdf", "fig9.png", "fig9.svg"]
    assert [p.name for p in fg.outputs(tmp_path / "x.pdf", None)] == ["x.pdf"]
    with pytest.raises(OutputExistsError, match="--force"):
        fg.check_outputs(targets, overwrite=False)


def test_figure_command_writes_and_refuses(tmp_path: Path) -> None:
    rec = ROOT / "recordings" / "tightening-stepwise.mcap"
    cmd = [sys.executable, "-m", "dalog", "figure", "curves", str(rec), "-o",
           str(tmp_path / "fig9"), "--format", "png,pdf"]
    first = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert first.returncode == 0, first.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["fig9.pdf", "fig9.png"]
    again = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert again.returncode != 0 and again.stderr.count("\n") == 1
    assert "exists" in again.stderr and "Traceback" not in again.stderr
    wrong = subprocess.run([*cmd[:-4], "--at-turn", "3", "-o", str(tmp_path / "y")],
                           capture_output=True, text=True, timeout=120)
    assert wrong.returncode != 0 and "--at-turn" in wrong.stderr
    assert not (tmp_path / "y.png").exists()


def test_fixed_process_is_the_views(tmp_path: Path) -> None:
    from dalog.view.layout import FIXED_PROCESS

    assert dict(data.FIXED_PROCESS) == FIXED_PROCESS


def test_analysis_figures_script_writes_every_figure(tmp_path: Path) -> None:
    out = tmp_path / "out"
    out.mkdir()
    replication_frame().write_parquet(out / "replication.parquet")
    proc = subprocess.run([sys.executable, str(ROOT / "analysis" / "figures.py"),
                           str(ROOT / "recordings"), "--out-dir", str(out),
                           "--learning-seeds", "2", "--turns", "30"],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    for name in ("fig3", "fig8", "fig9", "fig10", "table2", "learning", "replication"):
        for suffix in ("pdf", "png"):
            assert (out / f"{name}.{suffix}").stat().st_size > 1000, (name, suffix)
    assert not (out / "replication_fitted.png").exists()


# ------------------------------------------------------------------------------ long sessions


def test_thin_keeps_every_bins_ends_and_extremes_and_nothing_new() -> None:
    rng = np.random.default_rng(7)
    n = 3_000
    df = pl.DataFrame({"s": rng.choice(["a", "b"], n), "turn": np.arange(n),
                       "p": rng.random(n)})
    assert data.thin(df.lazy(), ["s"], width=1).equals(df)  # width 1: every point as is
    width = 37
    got = data.thin(df.lazy(), ["s"], width=width)
    assert got.join(df, on=["s", "turn", "p"], how="anti").is_empty()  # only real points
    for (s, b), part in df.with_columns(b=pl.col("turn") // width).group_by(
            "s", "b", maintain_order=True):
        kept = got.filter((pl.col("s") == s) & (pl.col("turn") // width == b))
        assert kept.height <= 4
        want = {part.row(0), part.row(-1), part.row(int(part["p"].arg_min() or 0)),
                part.row(int(part["p"].arg_max() or 0))}
        assert {r[:3] for r in want} <= set(kept.rows())
    assert got.equals(got.sort("s", "turn"))  # each series in turn order


def _line_points(fig: Figure) -> dict[str, list[list[tuple[float, float]]]]:
    return {k: [xy(line) for line in v] for k, v in lines_by_label(fig).items()}


def test_long_sessions_are_drawn_binned_short_ones_point_by_point(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """A session longer than EXACT_TURNS has at most 4 * BINS points per line (fig3 and
    curves), each line keeping its first and last point and its extremes, computed a
    chunk of turns at a time (the walk carried across chunks); one within EXACT_TURNS
    keeps every point (the constants made small here: same rule)."""
    from dalog.replication.simulate import simulate

    long = tables(simulate("tightening", "stepwise", seed=3, turns=600), file="long.mcap")
    exact3, exactc = _line_points(fg.fig3(long)), _line_points(fg.fig_curves(long))
    assert "binned" not in fg.caption_of(fg.fig3(long))
    full = data.walk(long).filter(pl.col("reward") == 1)
    assert sorted(p for line in exact3["reward +1"] for p in line) == sorted(
        full.select("turn", "cum").iter_rows())  # 600 <= EXACT_TURNS: every dot
    monkeypatch.setattr(data, "EXACT_TURNS", 100)
    monkeypatch.setattr(data, "BINS", 20)
    monkeypatch.setattr(data, "CHUNK_TURNS", 64)  # 60 turns (2 bins) a query: 10 chunks
    binned3, binnedc = _line_points(fg.fig3(long)), _line_points(fg.fig_curves(long))
    for fig in (fg.fig3(long), fg.fig_curves(long)):  # the caption says so
        assert "drawn binned: 30 turns a bin" in fg.caption_of(fig)
    for exact, binned in ((exact3, binned3), (exactc, binnedc)):
        assert exact.keys() == binned.keys()
        assert max(len(p) for lines in exact.values() for p in lines) > 4 * 20
        for label in exact:
            for all_points, few in zip(exact[label], binned[label], strict=True):
                assert len(few) <= min(4 * 20, len(all_points))
                assert set(few) <= set(all_points)
                assert few[0] == all_points[0] and few[-1] == all_points[-1]
                ys, fys = [y for _, y in all_points], [y for _, y in few]
                assert (min(fys), max(fys)) == (min(ys), max(ys))


def test_learning_bands_of_long_sessions_are_binned_and_cover_the_exact_band(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """Over a session longer than EXACT_TURNS the learning figure's bands are computed a
    chunk of turns at a time and binned: per series and bin, the median keeps real points
    including the bin's first, last, lowest and highest; lo/hi are the bin's lowest lo
    and highest hi, n its fewest sessions. Within EXACT_TURNS: every turn, exactly."""
    from dalog.replication.simulate import simulate

    two = concat_tables([tables(simulate("tightening", "stepwise", seed=s, turns=n),
                                file=f"s{s}.mcap") for s, n in ((3, 600), (4, 350))])
    ps = data.world_particles(two)
    exact = bands.bands(bands.correct_curves(two, block="motion", particles=ps))
    assert bands.learning_bands(two, block="motion", particles=ps).equals(exact)
    monkeypatch.setattr(data, "EXACT_TURNS", 100)
    monkeypatch.setattr(data, "BINS", 20)
    monkeypatch.setattr(data, "CHUNK_TURNS", 64)  # 2 bins of 30 turns a query
    width = data.bin_width(600)
    got = bands.learning_bands(two, block="motion", particles=ps)
    keys = ["group", "learner", "particle", "label"]
    assert got.select(keys).unique().sort(keys).equals(exact.select(keys).unique().sort(keys))
    assert got.join(exact, on=[*keys, "turn", "median"], how="anti").is_empty()
    assert got.height < exact.height and got.equals(got.sort([*keys, "turn"]))
    binned = exact.with_columns(_bin=pl.col("turn") // width)
    for key, part in binned.group_by(*keys, "_bin"):
        same = [pl.col(c) == v for c, v in zip(keys, key[:4], strict=True)]
        kept = got.filter(pl.all_horizontal(same) & (pl.col("turn") // width == key[-1]))
        assert 1 <= kept.height <= 4
        assert {part["turn"].min(), part["turn"].max()} <= set(kept["turn"])
        assert (kept["median"].min(), kept["median"].max()) == (part["median"].min(),
                                                                part["median"].max())
        assert set(kept["lo"]) == {part["lo"].min()} and set(kept["hi"]) == {part["hi"].max()}
        assert set(kept["n"]) == {part["n"].min()}
    fig = fg.learning_curves(two)
    medians = [ln for ax in fig.axes for ln in ax.get_lines()
               if str(ln.get_label()).endswith("median")]
    assert medians and max(len(xy(ln)) for ln in medians) <= 4 * 20
    assert "drawn binned: 30 turns a bin" in fg.caption_of(fig)
    assert "the band: the bin's lowest and highest" in fg.caption_of(fig)


def test_walk_of_one_session_is_the_analysis_walk() -> None:
    """data.walk_of (the narrow query fig3 draws) equals dalog.analysis.yes_no_walk, with
    utterance and perception corrections and an undone reward."""
    from dalog import analysis as an

    from handmade import undo_session

    msgs = split_session()
    at = next(i for i, (e, _) in enumerate(msgs) if isinstance(e, ev.Utterance)
              and e.turn == 2)
    t = msgs[at][1]
    fixes: list[tuple[ev.Event, int]] = [
        (ev.Correction(seq=0, turn=2, target="utterance", text="ringo da ne", word="apple",
                       particle="ne", label="no"), t)]
    at4 = next(i for i, (e, _) in enumerate(msgs) if isinstance(e, ev.Utterance)
               and e.turn == 4)
    msgs = [*msgs[:at + 1], *fixes, *msgs[at + 1:at4 + 1],
            (ev.Correction(seq=0, turn=4, target="perception", object="banana", label="no"),
             msgs[at4][1]), *msgs[at4 + 1:]]
    corrected = [(msgspec.structs.replace(e, seq=i), t) for i, (e, t) in enumerate(msgs)]
    for name, events in (("fixed.mcap", corrected), ("undo.mcap", undo_session())):
        tabs = tables(events, file=name)
        want = an.yes_no_walk(tabs).select("file", "particle", "turn", "cum", "reward",
                                           "label")
        got = data.walk_of(tabs, name)
        assert got.equals(want), (got, want)
    fixed = data.walk_of(tables(corrected, file="c.mcap"), "c.mcap")
    assert fixed.filter(pl.col("particle") == "ne").rows() == [
        ("c.mcap", "ne", 2, -1, 1, "no")]


def test_a_replication_table_file_keeps_its_proper_scores(tmp_path: Path) -> None:
    from dalog.figures.data import read_replication

    frame = replication_frame().with_columns(crps=pl.lit(0.1), null_crps=pl.lit(0.2))
    frame.write_parquet(tmp_path / "r.parquet")
    got = read_replication(str(tmp_path / "r.parquet"))
    assert got["crps"].to_list() == [0.1] * 4 and "null_crps" in got.columns
    replication_frame().write_parquet(tmp_path / "plain.parquet")
    assert "crps" not in read_replication(str(tmp_path / "plain.parquet")).columns
