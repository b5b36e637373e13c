"""dalog.view and ``dalog view``: the saved .rrd read back against the event log.

Every test reads what rerun wrote with ``rerun.chunk.RrdReader``: entity paths and values,
series names and colours, the blueprint's legends, axes and overrides, one recording per
session, the compare overlay. No window opens (CI=1, no spawn); the one server test binds
a free port on 127.0.0.1.
"""

from __future__ import annotations

import os
import subprocess
import sys
from collections import defaultdict
from pathlib import Path
from typing import Any

import pytest

os.environ.setdefault("CI", "1")

import typer
from rerun.chunk import RrdReader
from typer.testing import CliRunner

from dalog import events as ev
from dalog import view
from dalog.errors import DalogError, OutputExistsError
from dalog.view.style import PAPER_VARIANTS, TextMode, rgba, variant_color

from handmade import split_session

Series = dict[str, list[tuple[int, float]]]


# ------------------------------------------------------------------------------ readers


def read_series(path: Path, store: Any = None) -> tuple[Series, list[tuple[int, str, str]]]:
    """Every scalar series (entity -> [(turn, value)]) and the /log [(turn, level, text)]."""
    series: Series = defaultdict(list)
    log: list[tuple[int, str, str]] = []
    for chunk in RrdReader(path).stream(store=store):
        rb = chunk.to_record_batch()
        names = rb.schema.names
        if "turn" not in names:
            continue
        turns = rb.column("turn").to_pylist()
        if "Scalars:scalars" in names:
            for turn, vals in zip(turns, rb.column("Scalars:scalars").to_pylist(), strict=True):
                series[chunk.entity_path].append((turn, vals[0]))
        if "TextLog:text" in names and chunk.entity_path == "/log":
            levels = rb.column("TextLog:level").to_pylist()
            for turn, text, level in zip(turns, rb.column("TextLog:text").to_pylist(), levels,
                                         strict=True):
                log.append((turn, level[0], text[0]))
    for v in series.values():
        v.sort(key=lambda tv: tv[0])
    log.sort(key=lambda x: x[0])
    return dict(series), log


def read_styles(path: Path) -> dict[str, dict[str, Any]]:
    """Static components per entity: {path: {"SeriesLines:names": ..., ...}}."""
    out: dict[str, dict[str, Any]] = defaultdict(dict)
    for chunk in RrdReader(path).stream():
        rb = chunk.to_record_batch()
        if "turn" in rb.schema.names:
            continue
        for name in rb.schema.names:
            if name.startswith(("SeriesLines:", "SeriesPoints:", "TextDocument:")):
                out[chunk.entity_path][name] = rb.column(name).to_pylist()[-1]
    return dict(out)


def blueprint_views(path: Path) -> list[dict[str, Any]]:
    """The blueprint's views: name, class, contents, legend, y range, overrides."""
    reader = RrdReader(path)
    (bp,) = reader.blueprints()
    views: dict[str, dict[str, Any]] = defaultdict(lambda: {"overrides": defaultdict(dict)})
    for chunk in reader.stream(store=bp):
        parts = chunk.entity_path.strip("/").split("/")
        if parts[0] != "view":
            continue
        v = views[parts[1]]
        rb = chunk.to_record_batch()
        cols = {n: rb.column(n).to_pylist()[0] for n in rb.schema.names if ":" in n}
        if len(parts) == 2:
            v["name"] = cols.get("ViewBlueprint:display_name", [None])[0]
            v["class"] = cols.get("ViewBlueprint:class_identifier", [None])[0]
        elif parts[2:] == ["ViewContents"]:
            v["contents"] = cols.get("ViewContents:query", [])
        elif parts[2:] == ["PlotLegend"]:
            v["legend"] = (cols["PlotLegend:visible"][0],
                           (cols.get("PlotLegend:corner") or [None])[0])
        elif parts[2:] == ["ScalarAxis"]:
            v["range"] = tuple(cols["ScalarAxis:range"][0])
        elif "overrides" in parts and len(parts) > parts.index("visualizers") + 1:
            entity = "/" + "/".join(parts[parts.index("overrides") + 1:
                                          parts.index("visualizers")])
            v["overrides"][entity] |= {k: val[0] for k, val in cols.items()
                                       if k.startswith(("SeriesLines:", "SeriesPoints:"))}
    return list(views.values())


def views_named(views: list[dict[str, Any]], needle: str) -> list[dict[str, Any]]:
    return [v for v in views if needle in (v.get("name") or "")]


def walk_of(series: Series, particle: str) -> list[tuple[int, float]]:
    """Fig. 3's dots of ``particle`` (rewarded +1 and -1 together), by turn."""
    return sorted(series.get(f"/utterances/{particle}/positive", [])
                  + series.get(f"/utterances/{particle}/negative", []))


# ------------------------------------------------------------------------------ fixtures


@pytest.fixture(scope="module")
def simulated() -> list[tuple[ev.Event, int]]:
    from dalog.replication.simulate import simulate

    return simulate("tightening", "stepwise", seed=3, turns=150)


@pytest.fixture(scope="module")
def saved(tmp_path_factory: pytest.TempPathFactory,
          simulated: list[tuple[ev.Event, int]]) -> Path:
    out = tmp_path_factory.mktemp("view") / "sim.rrd"
    return view.save([view.SessionInput("sim.mcap", simulated)], out)


def final_walk(msgs: list[tuple[ev.Event, int]]) -> dict[str, list[tuple[int, int, int]]]:
    """Per particle [(turn, cumulative Yes−No, reward)], from the events alone."""
    cum: dict[str, int] = defaultdict(int)
    out: dict[str, list[tuple[int, int, int]]] = defaultdict(list)
    particle: str | None = None
    label: str | None = None
    for e, _ in msgs:
        if isinstance(e, ev.Utterance):
            particle, label = e.particle, e.label
        elif isinstance(e, ev.Correction):
            particle = e.particle or particle
            label = e.label or label
        elif isinstance(e, ev.Reward) and particle is not None:
            cum[particle] += 1 if label == "yes" else -1
            out[particle].append((e.judged_turn, cum[particle], e.value))
    return out


# ------------------------------------------------------------------------------ data


def test_every_series_matches_the_events(saved: Path,
                                         simulated: list[tuple[ev.Event, int]]) -> None:
    series, log = read_series(saved)
    for path in ("/probabilities/motion/yo/nod", "/probabilities/speech/ne/nee",
                 "/utterances/ka/positive", "/utterances/ka/fixed/ka", "/memory/apple_banana",
                 "/q/motion/ka/nod", "/q/memory/apple_banana/consistent"):
        assert path in series, path
    # Fig. 3: one dot per ka utterance at its cumulative Yes−No count, split by reward.
    walk = final_walk(simulated)["ka"]
    assert walk_of(series, "ka") == [(0, 0.0)] * 0 + [(t, float(c)) for t, c, _ in walk]
    assert [t for t, _ in series["/utterances/ka/negative"]] == [t for t, _, r in walk
                                                                 if r < 0]
    assert series["/utterances/ka/start"] == [(0, 0.0)]
    # Every probability series, point for point, against the snapshots (a split parent's
    # series stops at its split turn); the fixed process is P(nod) of the same states.
    split_at = {(e.block, e.parent): e.turn for e, _ in simulated
                if isinstance(e, ev.StateSplit)}
    want: Series = defaultdict(list)
    fixed: Series = defaultdict(list)
    for e, _ in simulated:
        if isinstance(e, ev.QSnapshot) and e.block != "memory":
            for state, actions in e.states.items():
                if split_at.get((e.block, state), e.turn) >= e.turn:
                    for action, value in actions.items():
                        want[f"/probabilities/{e.block}/{state}/{action}"].append(
                            (e.turn, value.p))
                    if e.block == "motion":
                        fixed[f"/utterances/{state.split('_')[0]}/fixed/{state}"].append(
                            (e.turn, actions["nod"].p))
    got = {k: v for k, v in series.items() if k.startswith("/probabilities/")}
    assert got.keys() == want.keys()
    for k, v in want.items():
        assert got[k] == [(t, pytest.approx(p)) for t, p in v], k
    got_fixed = {k: v for k, v in series.items() if "/fixed/" in k}
    assert got_fixed == {k: [(t, pytest.approx(p)) for t, p in v] for k, v in fixed.items()}
    turns = {t for t, level, _ in log if level == "INFO"}
    assert set(range(1, 151)) <= turns
    (rec,) = RrdReader(saved).recordings()
    assert rec.application_id == "dalog"


def test_turn_log_lines_carry_the_full_turn_number(saved: Path) -> None:
    _, log = read_series(saved)
    lines = {t: text for t, level, text in log if level == "INFO" and t > 0}
    assert lines[123].startswith("#123 ") and lines[150].startswith("#150 ")


def test_rerun_verifies_the_file(saved: Path) -> None:
    proc = subprocess.run([sys.executable, "-m", "rerun", "rrd", "verify", str(saved)],
                          capture_output=True, text=True, env={**os.environ, "CI": "1"},
                          timeout=60, check=False)
    assert proc.returncode == 0, proc.stderr[-2000:]


def test_split_series_start_at_the_split_turn(tmp_path: Path) -> None:
    out = view.save([view.SessionInput("hand.mcap", split_session())], tmp_path / "hand.rrd")
    series, log = read_series(out)
    assert [t for t, _ in series["/probabilities/motion/ka/nod"]] == [1, 2, 3]
    assert [t for t, _ in series["/probabilities/motion/ka_yes/nod"]] == [3, 4]
    assert [t for t, _ in series["/probabilities/motion/ka_no/shake"]] == [3, 4]
    assert series["/probabilities/motion/ka_yes/nod"][-1][1] == pytest.approx(0.9)
    assert series["/splits/motion/ka"] == [(3, pytest.approx(0.8))]
    assert series["/utterances/ka/fixed/ka"] == [(1, pytest.approx(0.6)),
                                                 (2, pytest.approx(0.7)),
                                                 (3, pytest.approx(0.8))]
    assert series["/utterances/ka/fixed/ka_yes"] == [(3, pytest.approx(0.85)),
                                                     (4, pytest.approx(0.9))]
    assert series["/memory/apple_apple"][0] == (1, pytest.approx(0.6))
    # Yes, Yes, No, Yes -> 1, 2, 1, 2; the No at turn 3 was rewarded -1
    assert walk_of(series, "ka") == [(1, 1.0), (2, 2.0), (3, 1.0), (4, 2.0)]
    assert series["/utterances/ka/negative"] == [(3, 1.0)]
    levels = {(t, level) for t, level, _ in log}
    assert {(3, "SPLIT"), (3, "POLICY"), (1, "INFO"), (4, "INFO")} <= levels
    split_line = next(text for t, level, text in log if level == "SPLIT")
    assert "ka_yes, ka_no" in split_line and "motion" in split_line


# ------------------------------------------------------------------------------ styles


def test_yes_and_no_states_have_their_own_colours_and_names(tmp_path: Path) -> None:
    out = view.save([view.SessionInput("hand.mcap", split_session())], tmp_path / "h.rrd")
    styles = read_styles(out)
    parent = styles["/probabilities/motion/ka/nod"]
    yes = styles["/probabilities/motion/ka_yes/nod"]
    no = styles["/probabilities/motion/ka_no/nod"]
    colors = {parent["SeriesLines:colors"][0], yes["SeriesLines:colors"][0],
              no["SeriesLines:colors"][0]}
    assert len(colors) == 3
    assert yes["SeriesLines:colors"][0] == rgba(variant_color("nod", "yes"))
    assert (parent["SeriesLines:names"], yes["SeriesLines:names"], no["SeriesLines:names"]) \
        == (["nod"], ["nod \u00b7 Yes-U"], ["nod \u00b7 No-U"])
    assert yes["SeriesPoints:markers"] != no["SeriesPoints:markers"]
    # Fig. 3: blue circles for +1, red triangles for -1, green fixed process
    pos, neg = styles["/utterances/ka/positive"], styles["/utterances/ka/negative"]
    assert pos["SeriesPoints:names"] == ["reward +1"] and neg["SeriesPoints:names"] == [
        "reward \u22121"]
    assert pos["SeriesPoints:markers"] != neg["SeriesPoints:markers"]
    assert styles["/utterances/ka/fixed/ka"]["SeriesLines:names"] == ["P(nod | ka)"]


def test_memory_q_has_one_legend_entry_per_line(tmp_path: Path) -> None:
    out = view.save([view.SessionInput("hand.mcap", split_session())], tmp_path / "h.rrd")
    styles = read_styles(out)
    names = [s["SeriesLines:names"][0] for p, s in styles.items() if p.startswith("/q/memory/")]
    assert len(names) == len(set(names)) == 2  # consistent, inconsistent of one pair
    mem = [s["SeriesLines:names"][0] for p, s in styles.items() if p.startswith("/memory/")]
    assert mem == ["apple ~ apple (true)"]


# ------------------------------------------------------------------------------ blueprint


def test_blueprint_legends_axes_and_paper_colours(saved: Path) -> None:
    views = blueprint_views(saved)
    plots = [v for v in views if v.get("class") == "TimeSeries"]
    assert plots and all("legend" in v and v.get("name") for v in plots)
    for v in plots:
        if "P(" in v["name"] or "memory: P" in v["name"]:
            assert v.get("range") == (0.0, 1.0), v["name"]
    # legends sit in a corner or are hidden, never over the middle of a plot
    assert all(v["legend"][0] is False or v["legend"][1] in (1, 2, 3, 4) for v in plots)
    (walk,) = views_named(views, "ka: Yes\u2212No count")
    assert walk["legend"][0] is True
    assert set(walk["contents"]) >= {"/utterances/ka/positive", "/utterances/ka/negative"}
    (fixed,) = views_named(views, "ka: P(nod) by turn")
    assert fixed["contents"][0] == "/utterances/ka/fixed/**"
    # Figs. 8-10: one plot per action with the paper's colours for the three states
    (fig,) = views_named(views, "ka: motion P(shake)")
    over = fig["overrides"]
    assert set(fig["contents"]) == {"/probabilities/motion/ka/shake",
                                    "/probabilities/motion/ka_yes/shake",
                                    "/probabilities/motion/ka_no/shake"}
    for variant, sfx in (("", ""), ("yes", "_yes"), ("no", "_no")):
        entry = over[f"/probabilities/motion/ka{sfx}/shake"]
        color, _, name = PAPER_VARIANTS[variant]
        assert entry["SeriesLines:colors"] == rgba(color)
        assert entry["SeriesLines:names"] == name
    # the turn log hides its truncating turn column
    assert any(v.get("class") == "TextLog" for v in views)


def test_live_view_shows_what_the_file_shows(tmp_path: Path) -> None:
    msgs = split_session()
    batch = view.save([view.SessionInput("hand.mcap", msgs)], tmp_path / "batch.rrd")
    rec = view.new_recording("live")
    live_path = tmp_path / "live.rrd"
    rec.save(live_path)
    live = view.LiveView(rec, file="hand.mcap")
    for e, t in msgs:
        live.on_event(e, t)
    live.close()
    rec.disconnect()
    assert read_series(batch) == read_series(live_path)
    assert RrdReader(live_path).blueprints()  # sent on the session start


def test_live_view_ignores_a_repeated_start(tmp_path: Path) -> None:
    msgs = split_session()
    rec = view.new_recording("live")
    rec.save(tmp_path / "live.rrd")
    live = view.LiveView(rec, start=msgs[0][0], start_time_ns=msgs[0][1])
    for e, t in msgs:  # the listener sees the start again
        live.on_event(e, t)
    live.close()
    rec.disconnect()
    _, log = read_series(tmp_path / "live.rrd")
    assert sum("session start" in text for _, _, text in log) == 1


# ------------------------------------------------------------------------------ sessions


def test_several_sessions_never_share_one_rrd(tmp_path: Path,
                                              simulated: list[tuple[ev.Event, int]]) -> None:
    with pytest.raises(DalogError, match="folder"):
        view.save([view.SessionInput("a.mcap", simulated),
                   view.SessionInput("b.mcap", split_session())], tmp_path / "two.rrd")
    assert not (tmp_path / "two.rrd").exists()


def test_save_each_writes_one_recording_per_session(tmp_path: Path) -> None:
    from dalog.mcap import write_recording

    srcs = []
    for name, text in (("a", "ringo da ka"), ("b", "banana desu ka")):
        p = tmp_path / f"{name}.mcap"
        write_recording(p, split_session(text))
        srcs.append(p)
    outs = view.save_each(srcs, tmp_path / "out")
    assert [o.name for o in outs] == ["a.rrd", "b.rrd"]
    ids = set()
    for o, text in zip(outs, ("ringo da ka", "banana desu ka"), strict=True):
        reader = RrdReader(o)
        (rec,) = reader.recordings()
        ids.add(rec.recording_id)
        _, log = read_series(o)
        assert any(text in line for _, _, line in log)
    assert len(ids) == 2
    with pytest.raises(OutputExistsError, match="--force"):
        view.save_each(srcs, tmp_path / "out")
    same = tmp_path / "sub"
    same.mkdir()
    (same / "a.mcap").write_bytes(srcs[0].read_bytes())
    with pytest.raises(DalogError, match="both be saved"):
        view.save_each([srcs[0], same / "a.mcap"], tmp_path / "other")


def test_compare_overlays_the_second_session_under_compare(tmp_path: Path) -> None:
    from dalog.mcap import write_recording

    orig = tmp_path / "orig.mcap"
    write_recording(orig, split_session())
    out = view.save([view.read_session(orig)], tmp_path / "cmp.rrd",
                    compare=view.SessionInput("replay.mcap", split_session("banana da ka")))
    series, _ = read_series(out)
    assert series["/compare/probabilities/motion/ka_yes/nod"] == \
        series["/probabilities/motion/ka_yes/nod"]
    assert "/compare/utterances/ka/positive" in series
    assert "/compare/utterances/ka/start" not in series  # one start, the original's
    styles = read_styles(out)
    mine, theirs = (styles[p + "/probabilities/motion/ka/nod"] for p in ("", "/compare"))
    assert theirs["SeriesLines:names"] == ["nod \u00b7 compare"]
    assert theirs["SeriesLines:widths"][0] < mine["SeriesLines:widths"][0]
    assert theirs["SeriesLines:colors"] != mine["SeriesLines:colors"]
    assert len(RrdReader(out).recordings()) == 1
    views = blueprint_views(out)
    (fig,) = views_named(views, "ka: motion P(nod)")
    assert "/compare/probabilities/motion/ka_yes/nod" in fig["contents"]
    assert fig["overrides"]["/compare/probabilities/motion/ka_yes/nod"][
        "SeriesLines:names"] == "Yes-utterances \u00b7 compare"
    assert views_named(views, "compare turns")


def test_a_replay_is_compared_as_a_replay(tmp_path: Path) -> None:
    import msgspec

    msgs = split_session()
    start = msgs[0][0]
    assert isinstance(start, ev.SessionStart)
    replayed = [(msgspec.structs.replace(start, metadata={"replay": {"source": "x"}}),
                 msgs[0][1]), *msgs[1:]]
    assert view.compare_role(view.SessionInput("r.mcap", replayed)) == "replay"
    assert view.compare_role(view.SessionInput("o.mcap", msgs)) == "compare"


# ------------------------------------------------------------------------------ text


def test_text_the_viewer_cannot_draw_is_replaced() -> None:
    assert view.safe_text("ringo da yo · −1 ●") == "ringo da yo · −1 ●"
    assert view.safe_text("りんごだよ") == "?????"


def test_kana_are_shown_as_recorded_with_romaji_beside() -> None:
    assert view.utterance_text("りんごだよ", "apple", "yo") == "りんごだよ (ringo da yo)"
    assert view.utterance_text("ringo da yo", "apple", "yo") == "ringo da yo"
    assert view.utterance_text("りんごだよ", "apple", "yo", TextMode.romaji) == \
        "ringo da yo [kana]"
    assert view.utterance_text("りんごだよ", mode=TextMode.romaji) == "(non-Latin text)"


def test_romaji_mode_writes_no_kana(tmp_path: Path) -> None:
    from dalog.world.lexicon import surface

    msgs = split_session("りんごだか")
    romaji_text = surface("apple", "ka")
    native = view.write_rrd(tmp_path / "n.rrd", view.SessionInput("k.mcap", msgs))
    romaji = view.write_rrd(tmp_path / "r.rrd", view.SessionInput("k.mcap", msgs),
                            mode=TextMode.romaji)
    _, nlog = read_series(native)
    _, rlog = read_series(romaji)
    assert any(f"りんごだか ({romaji_text})" in text for _, _, text in nlog)
    assert all(view.safe_text(text) == text for _, _, text in rlog)
    assert any(f"{romaji_text} [kana]" in text for _, _, text in rlog)


# ------------------------------------------------------------------------------ servers


def test_server_binds_loopback_by_default() -> None:
    import psutil

    from dalog.view.screenshot import _free_port

    port = _free_port()
    server = view.start_server(grpc_port=port)
    try:
        conns = psutil.Process(server.proc.pid).net_connections(kind="tcp")
        listening = {c.laddr.ip for c in conns if c.status == psutil.CONN_LISTEN}
        assert listening == {"127.0.0.1"}
        assert server.url == f"rerun+http://127.0.0.1:{port}/proxy"
    finally:
        server.stop()
    assert server.proc.poll() is not None


# ------------------------------------------------------------------------------ command


@pytest.fixture()
def cli(tmp_path: Path) -> tuple[typer.Typer, Path]:
    from dalog.commands import _view as view_cmd
    from dalog.mcap import write_recording

    app = typer.Typer()
    view_cmd.register(app)

    @app.callback()
    def _root() -> None:  # keep "view" a subcommand
        pass

    mcap = tmp_path / "hand.mcap"
    write_recording(mcap, split_session())
    return app, mcap


def test_command_saves_and_refuses_to_overwrite(cli: tuple[typer.Typer, Path]) -> None:
    app, mcap = cli
    out = mcap.with_suffix(".rrd")
    runner = CliRunner()
    first = runner.invoke(app, ["view", str(mcap), "--save", str(out)])
    assert first.exit_code == 0, first.output
    assert out.is_file() and "rerun " in first.output
    again = runner.invoke(app, ["view", str(mcap), "--save", str(out)])
    assert isinstance(again.exception, OutputExistsError)
    assert "--force" in str(again.exception)
    forced = runner.invoke(app, ["view", str(mcap), "--save", str(out), "--force"])
    assert forced.exit_code == 0, forced.output
    series, _ = read_series(out)
    assert "/probabilities/motion/ka_yes/nod" in series


def test_command_saves_many_files_into_a_folder_and_summarises(
        cli: tuple[typer.Typer, Path]) -> None:
    app, mcap = cli
    srcs = []
    for i in range(5):
        p = mcap.with_name(f"s{i}.mcap")
        p.write_bytes(mcap.read_bytes())
        srcs.append(str(p))
    out = mcap.parent / "views"
    result = CliRunner().invoke(app, ["view", *srcs, "--save", f"{out}/", "--quiet"])
    assert result.exit_code == 0, result.output
    assert sorted(p.name for p in out.iterdir()) == [f"s{i}.rrd" for i in range(5)]
    assert f"5 files in {mcap.parent}/" in result.output and "s3.mcap" not in result.output
    one = CliRunner().invoke(app, ["view", *srcs[:2], "--save", str(mcap.with_name("x.rrd"))])
    assert isinstance(one.exception, DalogError) and "--save x/" in str(one.exception)


def test_command_compare_needs_one_file(cli: tuple[typer.Typer, Path]) -> None:
    app, mcap = cli
    result = CliRunner().invoke(app, ["view", str(mcap), str(mcap), "--compare", str(mcap),
                                      "--save", str(mcap.with_name("c.rrd"))])
    assert isinstance(result.exception, DalogError) and "one recording" in str(
        result.exception)


def test_command_without_display_says_what_to_do(cli: tuple[typer.Typer, Path],
                                                 monkeypatch: pytest.MonkeyPatch) -> None:
    app, mcap = cli
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    result = CliRunner().invoke(app, ["view", str(mcap)])
    assert isinstance(result.exception, DalogError)
    msg = str(result.exception)
    assert "--save" in msg and "--web" in msg and "\n" not in msg


def test_command_bad_input_is_one_line(cli: tuple[typer.Typer, Path]) -> None:
    app, mcap = cli
    bad = mcap.with_name("bad.mcap")
    bad.write_bytes(b"not an mcap file")
    for arg in (str(mcap.with_name("missing.mcap")), str(bad)):
        result = CliRunner().invoke(app, ["view", arg, "--save", str(mcap.with_name("o.rrd"))])
        assert isinstance(result.exception, DalogError), result.exception
        assert "\n" not in str(result.exception)
    assert not mcap.with_name("o.rrd").exists()


# ------------------------------------------------------------------------------ undo


def test_an_undone_reward_leaves_the_plots_but_not_the_log(tmp_path: Path) -> None:
    from handmade import undo_session

    out = view.save([view.SessionInput("undo.mcap", undo_session())], tmp_path / "u.rrd")
    series, log = read_series(out)
    # the walk counts turn 2 once, with the kept +1: Yes, Yes, No, Yes -> 1, 2, 1, 2
    assert walk_of(series, "ka") == [(1, 1.0), (2, 2.0), (3, 1.0), (4, 2.0)]
    assert series["/utterances/ka/negative"] == [(3, 1.0)]
    # neither the undone update (0.1) nor the restored table (0.6) is drawn at turn 2
    assert [v for t, v in series["/probabilities/motion/ka/nod"] if t == 2] == [
        pytest.approx(0.7)]
    lines = [(t, level, text) for t, level, text in log if t == 2]
    assert [level for _, level, _ in lines] == ["INFO", "WARN", "INFO"]
    assert "reward -1" in lines[0][2] and "undone: mis-keyed" in lines[1][2]
    assert "reward +1" in lines[2][2]
    doc = read_styles(out)["/session"]["TextDocument:text"][0]
    assert "ka: Yes-U / No-U**: 3 / 1" in doc


def test_server_stops_when_its_parent_is_killed() -> None:
    import signal
    import time

    import psutil

    code = ("import sys; from dalog.view import start_server; "
            "from dalog.view.screenshot import _free_port; "
            "s = start_server(grpc_port=_free_port()); print(s.proc.pid, flush=True); "
            "import time; time.sleep(60)")
    parent = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE,
                              text=True, env={**os.environ, "CI": "1"})
    try:
        assert parent.stdout is not None
        pid = int(parent.stdout.readline())
        child = psutil.Process(pid)
        assert child.is_running()
        parent.send_signal(signal.SIGKILL)  # no atexit: only the death signal stops it
        parent.wait(timeout=10)
        deadline = time.monotonic() + 15
        while child.is_running() and child.status() != psutil.STATUS_ZOMBIE:
            assert time.monotonic() < deadline, "the server outlived its parent"
            time.sleep(0.2)
    finally:
        if parent.poll() is None:
            parent.kill()


@pytest.mark.filterwarnings("ignore:RRD file has no footer")  # a streamed .rrd has none
def test_streaming_many_files_sends_one_recording_each(tmp_path: Path) -> None:
    import time

    from dalog.mcap import write_recording
    from dalog.view._serve import RerunProcess
    from dalog.view.screenshot import _free_port

    srcs = []
    for name, text in (("a", "ringo da ka"), ("b", "banana desu ka")):
        p = tmp_path / f"{name}.mcap"
        write_recording(p, split_session(text))
        srcs.append(p)
    received = tmp_path / "received.rrd"
    sink = RerunProcess(["--save", str(received)], bind="127.0.0.1", port=_free_port())
    def logs() -> list[str] | None:
        """The text logs of each recording the sink has saved so far (None: not both yet,
        or the file not readable yet)."""
        try:
            reader = RrdReader(received)
            recs = reader.recordings()
            if len(recs) != 2 or not reader.blueprints():
                return None
            return [" ".join(t for _, _, t in read_series(received, store=r)[1])
                    for r in recs]
        except Exception:  # (a file the sink is still writing)
            return None

    try:
        sink.wait_ready()
        assert view.stream_into(sink.url, srcs, jobs=2) == 2
        # (the sink saves what it receives a little later: wait for it, not a fixed time)
        deadline = time.monotonic() + 30
        while ((got := logs()) is None or not any("banana desu ka" in t for t in got)) \
                and time.monotonic() < deadline:
            time.sleep(0.2)
    finally:
        sink.stop()
    got = logs()
    assert got is not None, "the sink saved fewer than two recordings"
    assert sorted("banana desu ka" in text for text in got) == [False, True]


def test_view_serve_binds_loopback_and_stops_on_ctrl_c(tmp_path: Path) -> None:
    import signal
    import time

    import psutil

    from dalog.mcap import write_recording
    from dalog.view.screenshot import _free_port

    mcap = tmp_path / "hand.mcap"
    write_recording(mcap, split_session())
    port = _free_port()
    proc = subprocess.Popen([sys.executable, "-m", "dalog", "view", str(mcap), "--serve",
                             "--grpc-port", str(port)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env={**os.environ, "CI": "1"})
    try:
        assert proc.stdout is not None
        out = "".join(proc.stdout.readline() for _ in range(2))
        assert f"rerun rerun+http://127.0.0.1:{port}/proxy" in out
        servers = psutil.Process(proc.pid).children(recursive=True)
        listening = {(c.laddr.ip, c.laddr.port) for s in servers
                     for c in s.net_connections(kind="tcp") if c.status == psutil.CONN_LISTEN}
        assert listening == {("127.0.0.1", port)}
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=30) == 0
        deadline = time.monotonic() + 15  # the pool's forkserver leaves on its own, later
        while any(s.is_running() and s.status() != psutil.STATUS_ZOMBIE for s in servers):
            assert time.monotonic() < deadline, [s.cmdline() for s in servers
                                                 if s.is_running()]
            time.sleep(0.2)
    finally:
        if proc.poll() is None:
            proc.kill()
