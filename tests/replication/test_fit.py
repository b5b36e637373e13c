"""dalog fit: the search over declared unknowns chooses on the fit half, refuses what
contradicts the paper, flags edges, is reproducible; its saved result replays."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import msgspec
import pytest

from dalog.errors import ParameterError
from dalog.replication.fit import BANDS, FitFile, fit, plan, read_fit, resolve_values
from dalog.replication.report import markdown
from dalog.run.parallel import Serial, make_executor
from dalog.teachers.unknowns import Unknowns, builtin_unknowns

ENV = {**os.environ, "CI": "1", "COLUMNS": "200"}


def _small(tmp_path: Path, *unknowns: dict[str, object]) -> Path:
    p = tmp_path / "u.json"
    p.write_text(json.dumps({"about": "test", "unknowns": list(unknowns)}))
    return p


SPLIT = {"name": "e2.split_threshold", "experiment": 2, "kind": "learner",
         "param": "split_threshold", "range": [0.5, 0.95], "source": "test"}
REWARD = {"name": "e2.long.reward", "experiment": 2, "kind": "reward", "group": "long",
          "personas": ["S1", "S9"], "choices": ["lenient", "strict"], "source": "test"}


def test_the_best_is_the_highest_fit_half_score_that_was_not_refused(tmp_path: Path) -> None:
    res = fit(experiments=(2,), unknowns=_small(tmp_path, SPLIT, REWARD), trials=8, seeds=4,
              executor=Serial())
    (e,) = res.experiments
    scores = [t.score.fit for t in e.trials]
    assert e.best == scores.index(max(scores)) and not e.best_score().refused
    assert len(e.trials) == 8 and set(e.best_values()) == {"e2.split_threshold",
                                                          "e2.long.reward"}
    # the sensitivity row of every unknown, with the best's value marked
    names = [(n, v) for n, v, _, _ in e.sensitivity]
    assert ("e2.long.reward", "lenient") in names and ("e2.long.reward", "strict") in names
    assert sum(mark for n, _, _, mark in e.sensitivity if n == "e2.long.reward") == 1
    text = res.markdown()
    assert "held-out" in text and "Sensitivity" in text and "trial" in text


def test_strict_for_s1_is_refused_it_removes_the_documented_tightening(
        tmp_path: Path) -> None:
    """Under 'strict' S1 cannot reward no motion with nee first: that removes the
    tightening the paper describes, and the candidate is refused (the tightening count,
    which the robot moves too, is not binding)."""
    res = fit(experiments=(2,), unknowns=_small(tmp_path, REWARD), trials=6, seeds=6,
              executor=Serial())
    (e,) = res.experiments
    by = {v: sc for n, v, sc, _ in e.sensitivity}
    assert "S1-documented-tightening" in by["strict"].refused
    assert "S1-four-tightenings" not in by["strict"].refused
    assert not by["lenient"].refused and e.best_values()["e2.long.reward"] == "lenient"


def test_a_fit_is_the_same_whatever_the_executor(tmp_path: Path) -> None:
    u = _small(tmp_path, SPLIT)
    args = {"experiments": (2,), "unknowns": u, "trials": 5, "seeds": 3}
    ex = make_executor(2)
    try:
        a = fit(**args, executor=ex)  # type: ignore[arg-type]
    finally:
        ex.close()
    b = fit(**args, executor=Serial())  # type: ignore[arg-type]
    assert a.markdown() == b.markdown() and a.values() == b.values()


def test_an_optimum_on_the_edge_of_its_range_is_flagged(tmp_path: Path) -> None:
    """A range of two whole numbers: whichever wins lies on an end; a choice never does."""
    after = {"name": "e2.long.tightening_after", "experiment": 2, "kind": "tightening_after",
             "group": "long", "personas": ["S1"], "documented": 1, "range": [2, 3],
             "integer": True, "source": "test"}
    res = fit(experiments=(2,), unknowns=_small(tmp_path, after, REWARD), trials=4, seeds=2,
              executor=Serial())
    (e,) = res.experiments
    v = e.best_values()["e2.long.tightening_after"]
    assert e.edges() == [("e2.long.tightening_after", v, "low" if v == 2 else "high")]
    assert "On the edge of its range: e2.long.tightening_after" in res.markdown()


def test_experiment_1_maximises_the_skill_of_the_fit_half(tmp_path: Path) -> None:
    u = _small(tmp_path, {"name": "e1.q_init", "experiment": 1, "kind": "learner",
                          "param": "q_init", "range": [-1, 1], "source": "test"})
    res = fit(experiments=(1,), unknowns=u, trials=4, seeds=4, executor=Serial())
    (e,) = res.experiments
    assert all(t.score.detail.startswith("skill fit ") for t in e.trials)
    assert e.best_score().fit == max(t.score.fit for t in e.trials)


def test_the_saved_fit_replays_under_replicate(tmp_path: Path) -> None:
    u = builtin_unknowns().by_name()
    ff = FitFile(label="t", seeds=2, first_seed=1000, trials=1,
                 values={"e2.split_threshold": 0.7, "e2.long.reward": "lenient"})
    path = tmp_path / "fit.json"
    path.write_bytes(msgspec.json.encode(ff))
    got, values = read_fit(path)
    assert got == ff and values == {u["e2.split_threshold"]: 0.7, u["e2.long.reward"]:
                                    "lenient"}
    proc = subprocess.run([sys.executable, "-m", "dalog", "replicate", "--fit", str(path),
                           "-e", "2", "--seeds", "2", "--jobs", "1"], capture_output=True,
                          text=True, env=ENV, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert f"Replication under the fit in {path} (t)" in proc.stdout
    assert "split_threshold=0.7" in proc.stdout


@pytest.mark.parametrize(("values", "message"), [
    ({"e2.nothing": 1}, "field 'values.e2.nothing' names no declared unknown"),
    ({"e2.long.reward": "kind"}, "not one of lenient"),
    ({"e2.split_threshold": 1.5}, "outside [0.5, 0.95]"),
    ({"e1.alpha": 0.5}, "outside [0.08, 0.12]"),
])
def test_bad_fit_values_are_refused(values: dict[str, object], message: str) -> None:
    with pytest.raises(ParameterError, match=message.replace("[", r"\[")):
        resolve_values(values, where="f.json")  # type: ignore[arg-type]


def test_bad_plans_are_refused_before_any_work(tmp_path: Path) -> None:
    table = builtin_unknowns()
    with pytest.raises(ParameterError, match="--trials must be in"):
        plan((1,), table, 0, 50, 1000, False)
    empty = msgspec.convert({"about": "t", "unknowns": [SPLIT]}, type=Unknowns)
    with pytest.raises(ParameterError, match="experiment 1: the unknowns declare nothing"):
        plan((1,), empty, 5, 5, 0, False)
    alpha = msgspec.convert({"about": "t", "unknowns": [
        {**SPLIT, "name": "a", "param": "alpha", "range": [0.05, 0.2]}]}, type=Unknowns)
    with pytest.raises(ParameterError, match="stays at the paper's value"):
        plan((2,), alpha, 5, 5, 0, False)
    with pytest.raises(ParameterError, match="session-turns"):
        plan((1,), table, 100_000, 100_000, 0, False)
    with pytest.raises(ParameterError, match="unknown experiment 3"):
        plan((3,), table, 5, 5, 0, False)
    spaces = plan((1, 2), table, 5, 5, 0, True)
    assert {u.param for u in spaces[2] if u.param in BANDS} == {"alpha", "tau"}
    assert BANDS == {"alpha": (0.08, 0.12), "tau": (0.128, 0.192)}


def test_the_report_of_a_fitted_replication_names_the_fit(tmp_path: Path) -> None:
    from dalog.replication.replicate import replicate

    res = fit(experiments=(2,), unknowns=_small(tmp_path, SPLIT), trials=2, seeds=2,
              executor=Serial())
    rep = replicate(seeds=2, experiments=(2,), values=resolve_values(res.values()),
                    executor=Serial(), label="the fit")
    assert markdown(rep).startswith("## Replication under the fit")
    assert rep.params["stepwise"]["split_threshold"] == res.values()["e2.split_threshold"]


def test_a_search_aimed_at_a_claim_reports_what_its_best_setting_gives() -> None:
    """Re-simulating the best setting on the search's own seeds gives the same statistic
    (the search reports what it simulated); on other seeds it is simulated afresh."""
    from dalog.replication.claims import CLAIMS
    from dalog.replication.reach import confirm, reach, space_for

    by = {c.key: c for c in CLAIMS}
    u = builtin_unknowns().by_name()
    space = (u["e2.long.ka_share"], u["e2.middle.ka_share"])
    assert space_for([by["S9-ka-105"]], space) == (u["e2.long.ka_share"],)
    (one, both) = reach([[by["S9-ka-105"]], [by["S1-ka-94"], by["S9-ka-105"]]], space,
                        trials=4, seeds=3, first_seed=1000, executor=Serial())
    assert set(one.values) == {"e2.long.ka_share"} and len(both.stats) == 2
    assert one.holds == (one.stats[0] >= 0.9)
    same = confirm([one], space, seeds=3, first_seed=1000, executor=Serial())[0]
    assert same.fresh is not None and same.fresh[0] == one.stats
    other = confirm([both], space, seeds=3, first_seed=0, executor=Serial())[0]
    assert other.fresh_seeds == "seeds 0..2" and "the same setting on seeds 0..2" in \
        other.line()
    assert both.key == "S1-ka-94 + S9-ka-105"
