"""dalog.view and ``dalog view``: the saved .rrd read back against the event log.

Never opens a window or a socket: CI=1 (no analytics), no spawn, no serve.
"""

from __future__ import annotations

import os
import subprocess
import sys
from collections import defaultdict
from pathlib import Path
from typing import Any

import msgspec
import pytest

os.environ.setdefault("CI", "1")

import typer
from rerun.chunk import RrdReader
from typer.testing import CliRunner

from dalog import events as ev
from dalog import view
from dalog.errors import DalogError, OutputExistsError
from dalog.learners import make_start

T0 = 1_700_000_000 * 10**9
S = 10**9

Series = dict[str, list[tuple[int, float]]]


# ------------------------------------------------------------------------------ helpers


def read_series(path: Path, store: Any = None) -> tuple[Series, list[tuple[int, str, str]]]:
    """Every scalar series (entity -> [(turn, value)]) and the log [(turn, level, text)]."""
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
        if "TextLog:text" in names:
            levels = rb.column("TextLog:level").to_pylist()
            for turn, text, level in zip(turns, rb.column("TextLog:text").to_pylist(), levels,
                                         strict=True):
                log.append((turn, level[0], text[0]))
    for v in series.values():
        v.sort(key=lambda tv: tv[0])
    log.sort(key=lambda x: x[0])
    return dict(series), log


def blueprint_strings(path: Path) -> list[str]:
    reader = RrdReader(path)
    out: list[str] = []
    for bp in reader.blueprints():
        for chunk in reader.stream(store=bp):
            rb = chunk.to_record_batch()
            for name in rb.schema.names:
                if name.endswith((":query", ":class_identifier", ":display_name", ":space_origin")):
                    out += [str(x) for x in rb.column(name).to_pylist()]
    return out


def split_session() -> list[tuple[ev.Event, int]]:
    """A hand-built stepwise session of 4 turns; motion 'ka' splits at turn 3."""
    start = make_start("stepwise", None, seed=1, world=None, participant="H1",
                       metadata={"teacher": "hand"})
    msgs: list[tuple[ev.Event, int]] = [(start, T0)]
    seq = 1

    def add(e: ev.Event, t: int) -> None:
        nonlocal seq
        msgs.append((msgspec.structs.replace(e, seq=seq), t))
        seq += 1

    def av(p: float) -> ev.ActionValue:
        return ev.ActionValue(q=p - 0.5, p=p)

    for turn in range(1, 5):
        t = T0 + turn * 10 * S
        label: ev.Label = "yes" if turn != 3 else "no"
        obj = "apple" if label == "yes" else "banana"
        add(ev.Perception(seq=0, turn=turn, object=obj, source="simulated"), t)
        add(ev.Utterance(seq=0, turn=turn, text="ringo da ka", word="apple", particle="ka",
                         label=label), t + S)
        state = "ka" if turn <= 3 else "ka_yes"
        nod = 0.5 + 0.1 * turn
        add(ev.Decision(seq=0, turn=turn, object=obj, word="apple", particle="ka", blocks={
            "motion": ev.BlockChoice(state=state, action="nod",
                                     probabilities={"nod": nod, "shake": 1 - nod}, draw=0.1)},
            motion="nod", speech="none", belief="yes"), t + S)
        add(ev.Reward(seq=0, turn=turn, value=1 if turn != 3 else -1, judged_turn=turn),
            t + 2 * S)
        if turn == 3:
            add(ev.StateSplit(seq=0, turn=3, block="motion", parent="ka",
                              children=("ka_yes", "ka_no"), action="nod", probability=0.8),
                t + 2 * S)
            add(ev.PolicyChange(seq=0, turn=3, policy="memorization", old="always_consistent",
                                new="reward_driven"), t + 2 * S)
        states = {"ka": {"nod": av(nod), "shake": av(1 - nod)}}
        if turn >= 3:
            states["ka_yes"] = {"nod": av(0.7 + 0.05 * turn), "shake": av(0.3 - 0.05 * turn)}
            states["ka_no"] = {"nod": av(0.7), "shake": av(0.3)}
        add(ev.QSnapshot(seq=0, turn=turn, block="motion", states=states), t + 2 * S)
        add(ev.QSnapshot(seq=0, turn=turn, block="memory", states={
            "apple_apple": {"consistent": av(0.6), "inconsistent": av(0.4)}}), t + 2 * S)
    add(ev.SessionEnd(seq=0, turn=4, reason="completed", turns=4), T0 + 60 * S)
    return msgs


@pytest.fixture(scope="module")
def simulated() -> list[tuple[ev.Event, int]]:
    from dalog.simulate import simulate

    return simulate("tightening", "stepwise", seed=3, turns=150)


@pytest.fixture(scope="module")
def saved(tmp_path_factory: pytest.TempPathFactory,
          simulated: list[tuple[ev.Event, int]]) -> Path:
    out = tmp_path_factory.mktemp("view") / "sim.rrd"
    return view.save([view.SessionInput("sim.mcap", simulated)], out)


def final_turn_values(msgs: list[tuple[ev.Event, int]]) -> dict[str, Any]:
    """What the plots must end with, computed from the events alone."""
    cum: dict[str, int] = defaultdict(int)
    last: dict[str, tuple[int, int]] = {}
    particle: str | None = None
    label: str | None = None
    snaps: dict[str, ev.QSnapshot] = {}
    ka_points = 0
    for e, _ in msgs:
        if isinstance(e, ev.Utterance):
            particle, label = e.particle, e.label
        elif isinstance(e, ev.Correction) and e.target == "utterance":
            particle = e.particle or particle
            label = e.label or label
        elif isinstance(e, ev.Correction) and e.label is not None:
            label = e.label
        elif isinstance(e, ev.Reward) and particle is not None:
            cum[particle] += 1 if label == "yes" else -1
            last[particle] = (e.judged_turn, cum[particle])
            ka_points += particle == "ka"
        elif isinstance(e, ev.QSnapshot):
            snaps[e.block] = e
    return {"last": last, "snaps": snaps, "ka_points": ka_points}


# ------------------------------------------------------------------------------ tests


def test_saved_rrd_paths_points_and_values(saved: Path,
                                           simulated: list[tuple[ev.Event, int]]) -> None:
    series, log = read_series(saved)
    expect = final_turn_values(simulated)
    for path in ("/probabilities/motion/yo/nod", "/probabilities/speech/ne/nee",
                 "/utterances/ka/cumulative", "/utterances/ka/chosen", "/memory/apple_banana",
                 "/q/motion/ka/nod", "/q/memory/apple_banana/consistent"):
        assert path in series, path
    # Fig. 3: one point per ka utterance, ending at the Yes-No count of the last one.
    assert len(series["/utterances/ka/cumulative"]) == expect["ka_points"]
    assert series["/utterances/ka/cumulative"][-1] == pytest.approx(expect["last"]["ka"])
    # Every probability series, point for point, against the snapshots (a split parent's
    # series stops at its split turn).
    split_at = {(e.block, e.parent): e.turn for e, _ in simulated
                if isinstance(e, ev.StateSplit)}
    want: Series = defaultdict(list)
    for e, _ in simulated:
        if isinstance(e, ev.QSnapshot) and e.block != "memory":
            for state, actions in e.states.items():
                if split_at.get((e.block, state), e.turn) >= e.turn:
                    for action, value in actions.items():
                        want[f"/probabilities/{e.block}/{state}/{action}"].append(
                            (e.turn, value.p))
    got = {k: v for k, v in series.items() if k.startswith("/probabilities/")}
    assert got.keys() == want.keys()
    for k, v in want.items():
        assert got[k] == [(t, pytest.approx(p)) for t, p in v], k
    # Figs. 8-10: the final probability of nod for ka (split or not) and of each pair.
    motion = expect["snaps"]["motion"]
    ka = "ka_yes" if "ka_yes" in motion.states else "ka"
    assert series[f"/probabilities/motion/{ka}/nod"][-1] == (
        motion.turn, pytest.approx(motion.states[ka]["nod"].p))
    memory = expect["snaps"]["memory"]
    assert series["/memory/apple_banana"][-1][1] == pytest.approx(
        memory.states["apple_banana"]["consistent"].p)
    assert series["/q/motion/yo/nod"][-1][1] == pytest.approx(motion.states["yo"]["nod"].q)
    turns = {t for t, level, _ in log if level == "INFO"}
    assert set(range(1, 151)) <= turns
    reader = RrdReader(saved)
    (rec,) = reader.recordings()
    assert rec.application_id == "dalog"


def test_rerun_verifies_the_file(saved: Path) -> None:
    proc = subprocess.run([sys.executable, "-m", "rerun", "rrd", "verify", str(saved)],
                          capture_output=True, text=True, env={**os.environ, "CI": "1"},
                          timeout=60, check=False)
    assert proc.returncode == 0, proc.stderr[-2000:]


def test_blueprint_is_inside_the_file(saved: Path) -> None:
    reader = RrdReader(saved)
    (bp,) = reader.blueprints()
    assert bp.application_id == "dalog"
    strings = " ".join(blueprint_strings(saved))
    for needle in ("/probabilities/motion/ka_yes/**", "/utterances/ka/cumulative", "/log",
                   "/memory/**", "TimeSeries", "TextLog", "TextDocument"):
        assert needle in strings, needle


def test_split_series_start_at_the_split_turn(tmp_path: Path) -> None:
    msgs = split_session()
    out = view.save([view.SessionInput("hand.mcap", msgs)], tmp_path / "hand.rrd")
    series, log = read_series(out)
    assert [t for t, _ in series["/probabilities/motion/ka/nod"]] == [1, 2, 3]
    assert [t for t, _ in series["/probabilities/motion/ka_yes/nod"]] == [3, 4]
    assert [t for t, _ in series["/probabilities/motion/ka_no/shake"]] == [3, 4]
    assert series["/probabilities/motion/ka_yes/nod"][-1][1] == pytest.approx(0.9)
    assert series["/splits/motion/ka"] == [(3, pytest.approx(0.8))]
    # memory states of the stepwise learner: one P(consistent) series per pair
    assert series["/memory/apple_apple"][0] == (1, pytest.approx(0.6))
    # Yes, Yes, No, Yes -> 1, 2, 1, 2
    assert [v for _, v in series["/utterances/ka/cumulative"]] == [1, 2, 1, 2]
    levels = {(t, level) for t, level, _ in log}
    assert {(3, "SPLIT"), (3, "POLICY"), (1, "INFO"), (4, "INFO")} <= levels
    split_line = next(text for t, level, text in log if level == "SPLIT")
    assert "ka_yes, ka_no" in split_line and "motion" in split_line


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
    b_series, b_log = read_series(batch)
    l_series, l_log = read_series(live_path)
    assert b_series == l_series
    assert b_log == l_log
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


def test_several_sessions_in_one_file(tmp_path: Path,
                                      simulated: list[tuple[ev.Event, int]]) -> None:
    out = view.save([view.SessionInput("sim.mcap", simulated),
                     view.SessionInput("hand.mcap", split_session())], tmp_path / "two.rrd")
    reader = RrdReader(out)
    recs = reader.recordings()
    assert len(recs) == 2 and len(reader.blueprints()) == 1
    counts = sorted(len(read_series(out, store=r)[0]["/utterances/ka/cumulative"])
                    for r in recs)
    assert counts == [4, final_turn_values(simulated)["ka_points"]]


def test_text_the_viewer_cannot_draw_is_replaced() -> None:
    assert view.safe_text("ringo da yo · −1 ●") == "ringo da yo · −1 ●"
    assert view.safe_text("りんごだよ") == "?????"


def test_kana_utterances_show_in_the_log_as_the_romaji_of_their_parse() -> None:
    assert view._utterance_text("りんごだよ", "apple", "yo") == "ringo da yo [kana]"
    assert view._utterance_text("ringo da yo", "apple", "yo") == "ringo da yo"
    assert view._utterance_text("りんごだよ") == "(non-Latin text)"


# ------------------------------------------------------------------------------ command


@pytest.fixture()
def cli(tmp_path: Path) -> tuple[typer.Typer, Path]:
    from dalog.commands import view as view_cmd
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
