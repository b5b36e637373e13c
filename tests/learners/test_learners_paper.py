"""The paper's expected behaviour: scripted closed-loop teachers, docs/MODEL.md defaults.

Finding (stepwise, Yes-only teacher, 30 turns): the criterion "P(nod | yo) and
P(nod | ka) > 0.8 by turn 30" holds in 94% of sessions (283 of seeds 0..299). It fails
where the random teacher used a particle only 4-5 times in 30 turns (seeds 2 and 6 among
0..9, so 8 of seeds 0..9). The test therefore measures the rate over 100 seeds (>= 90%)
rather than on ten hand-picked ones; the teacher is not tuned.
"""

from __future__ import annotations

from dalog.events import Event, QSnapshot

from scripted import NoWithYoTeacher, YesOnlyNodTeacher, run_closed_loop


def last_snapshot(events: list[Event], block: str) -> dict[str, dict[str, float]]:
    snap = [e for e in events if isinstance(e, QSnapshot) and e.block == block][-1]
    return {k: {a: v.p for a, v in row.items()} for k, row in snap.states.items()}


def p_nod_for_yes(motion: dict[str, dict[str, float]], particle: str) -> float:
    """P(nod) of the state a Yes-belief uses for ``particle``."""
    key = f"{particle}_yes" if f"{particle}_yes" in motion else particle
    return motion[key]["nod"]


def test_stepwise_yes_only_teacher_gets_nods_to_yo_and_ka_by_turn_30() -> None:
    """Sec. III-D: with Yes-utterances only, nods to yo and ka are learned quickly."""
    passed = []
    for seed in range(100):
        events, _ = run_closed_loop("stepwise", YesOnlyNodTeacher(), seed, 30)
        motion = last_snapshot(events, "motion")
        passed.append(p_nod_for_yes(motion, "yo") > 0.8 and p_nod_for_yes(motion, "ka") > 0.8)
    assert sum(passed) >= 90, f"only {sum(passed)} of 100 seeds"
    assert sum(passed[:10]) >= 8  # the first ten seeds: 8 (see the module docstring)


def test_switching_many_no_utterances_with_yo_make_recall_win_for_yo() -> None:
    """Table II: teachers giving many No-utterances with yo -> recall wins for yo."""
    wins = 0
    for seed in range(20):
        events, _ = run_closed_loop("switching", NoWithYoTeacher(no_rate=0.5), seed, 100)
        process = last_snapshot(events, "process")
        wins += process["yo"]["recall"] > process["yo"]["memorize"]
    assert wins >= 18, f"recall won for yo in {wins} of 20 seeds"


def test_switching_yes_only_teacher_makes_memorize_win_even_for_ka() -> None:
    """Table II: Yes-only teachers -> memorize wins even for questions (ka)."""
    wins = 0
    for seed in range(20):
        events, _ = run_closed_loop("switching", YesOnlyNodTeacher(), seed, 100)
        process = last_snapshot(events, "process")
        wins += all(process[p]["memorize"] > process[p]["recall"] for p in ("yo", "ne", "ka"))
    assert wins >= 18, f"memorize won for every particle in {wins} of 20 seeds"


def test_switching_contrast_no_utterances_with_yo_do_not_make_recall_win_for_ka() -> None:
    """The recall preference is particle-specific: ka (Yes-only) keeps memorize."""
    wins = 0
    for seed in range(20):
        events, _ = run_closed_loop("switching", NoWithYoTeacher(no_rate=0.5), seed, 100)
        process = last_snapshot(events, "process")
        wins += process["ka"]["memorize"] > process["ka"]["recall"]
    assert wins >= 18
