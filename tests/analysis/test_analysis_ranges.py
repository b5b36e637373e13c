"""The per-turn tables of a long session computed a turn range at a time (utterances,
tightening, stages; :func:`dalog.analysis.batches.across_ranges`) are those of the whole
session at once: what bounds ``dalog table``'s memory on a 10^6-turn recording."""

from __future__ import annotations

from collections.abc import Callable, Iterator

import polars as pl
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from polars.testing import assert_frame_equal
from test_analysis import (
    empty_session,
    other_sessions,
    short_session,
    short_session_with_undos,
    unrewarded_session,
)

from dalog import analysis as an
from dalog.analysis import batches as by
from dalog.errors import ParameterError
from dalog.replication.simulate import simulate
from dalog.tables.export import concat_tables, tables

Fn = Callable[..., pl.DataFrame]
KINDS: dict[str, tuple[Fn, Fn]] = {
    "utterances": (an.utterance_table, an.utterance_table_of_ranges),
    "tightening": (an.tightening, an.tightening_of_ranges),
    "stages": (an.stages, an.stages_of_ranges),
}


@pytest.fixture(scope="module")
def batch() -> dict[str, pl.DataFrame]:
    """Short hand-built sessions (corrections, undos, no rewards) and a simulated one of
    150 turns with many tightenings, with the particles of them all."""
    per = [short_session().tables("short.mcap"), *other_sessions(), empty_session(),
           short_session_with_undos().tables("undos.mcap"), unrewarded_session(),
           tables(simulate("tightening", "stepwise", seed=3, turns=150), file="long.mcap")]
    out = concat_tables(per)
    out["_particles"] = pl.DataFrame({"particle": an.particles_of(out)})
    return out


@pytest.mark.parametrize("part_turns", [3, 25, 10**6])
@pytest.mark.parametrize("kind", KINDS)
def test_a_table_of_turn_ranges_is_the_table_of_the_whole_session(
        batch: dict[str, pl.DataFrame], kind: str, part_turns: int) -> None:
    fn, of_ranges = KINDS[kind]
    given_ranges: list[int] = []

    def counted(ranges: Iterator[an.Tables]) -> pl.DataFrame:
        listed = list(ranges)
        given_ranges.append(len(listed))
        return of_ranges(iter(listed))

    whole = by.across(fn, [batch])
    got = by.across_ranges(fn, counted, [batch], part_turns)
    assert_frame_equal(got, whole)
    assert whole.height > 0
    # Every session whose rewards span more than part_turns turns, by file, in ranges.
    spans = (batch["reward"].group_by("file").agg(lo=pl.col("turn").min(),
                                                  hi=pl.col("turn").max()).sort("file")
             .filter(pl.col("hi") - pl.col("lo") >= part_turns))
    assert given_ranges == [-(-(hi - lo + 1) // part_turns) for lo, hi in
                            spans.select("lo", "hi").iter_rows()]
    assert len(given_ranges) == {3: 3, 25: 1, 10**6: 0}[part_turns]
    if kind == "tightening" and part_turns == 3:  # pairs of runs over range boundaries
        assert (whole["minus_turn"] - whole["first_plus_turn"] >= part_turns).any()


SITUATION = st.tuples(st.sampled_from(["yes", "no"]), st.sampled_from(["yo", "ne"]),
                      st.sampled_from(["nod", "shake"]), st.just("none"))


@settings(max_examples=100, deadline=None)
@given(turns=st.lists(st.tuples(SITUATION, st.sampled_from([1, -1])), min_size=1,
                      max_size=60),
       part_turns=st.integers(1, 12), min_plus=st.integers(1, 3), min_minus=st.integers(1, 3))
def test_tightening_carried_across_any_ranges_is_that_of_the_whole(
        turns: list[tuple[tuple[str, str, str, str], int]], part_turns: int, min_plus: int,
        min_minus: int) -> None:
    """The runs carried from range to range (the last two of each situation) give the
    tightenings of the session at once, for any split into ranges and run lengths."""
    df = pl.DataFrame(
        [{"file": "f", "participant": "p", "learner": "stepwise", "turn": t + 1,
          "object": None, "word": None, "particle": p, "label": lab, "motion": m,
          "speech": s, "belief": None, "reward": r, "corrected": False}
         for t, ((lab, p, m, s), r) in enumerate(turns)], schema=an.TURN_SCHEMA)
    ranges = [{"turns": df.filter((pl.col("turn") > lo) & (pl.col("turn") <= lo + part_turns))}
              for lo in range(0, len(turns), part_turns)]
    want = an.tightening({"turns": df}, min_plus=min_plus, min_minus=min_minus)
    got = an.tightening_of_ranges(ranges, min_plus=min_plus, min_minus=min_minus)
    assert_frame_equal(got, want)


def test_stages_refuse_a_sequence_over_the_limit_naming_session_and_particle(
        batch: dict[str, pl.DataFrame]) -> None:
    """The exact segmentation is quadratic: over ``max_utterances`` utterances of one
    particle in one session is one error before any segmentation, in ranges too."""
    long = {k: v.filter(pl.col("file") == "long.mcap") if "file" in v.columns else v
            for k, v in batch.items()}
    most = an.turns(long).group_by("particle").len()["len"].max()
    assert isinstance(most, int) and most > 10
    assert an.stages(long, max_utterances=most).height > 0
    with pytest.raises(ParameterError, match=r"long\.mcap: more than .* utterances with '"):
        an.stages(long, max_utterances=most - 1)
    with pytest.raises(ParameterError, match=r"long\.mcap"):
        by.across_ranges(lambda t: an.stages(t, max_utterances=most - 1),
                         lambda r: an.stages_of_ranges(r, max_utterances=most - 1),
                         [long], 10)
    assert an.stages(long, max_utterances=None).equals(an.stages(long))
