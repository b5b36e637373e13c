"""What the paper reports about the teachers themselves, checked on the personas.

These sentences describe what a participant did (how many No-utterances, when, how often
they tightened), not what the robot learned. A persona either does it by construction
(its script sets the count) or by its declared unknowns; either way the check says
whether the persona, as simulated, does what the paper reports, and it does **not**
count towards the model's score (:mod:`dalog.replication.claims`). A check is *binding*
on ``dalog fit`` (no candidate may move it further from the paper) unless it counts what
the teacher did in response to the robot (how many tightenings fired: a tightening fires
when the robot shows the response often enough, so the learner moves it too). The same
:class:`~dalog.replication.claims.Claim` type and rules, on the ``teacher.*`` measures
(:func:`dalog.replication.measures.teacher_measures`).
"""

from __future__ import annotations

from typing import Final

from dalog.replication.claims import LONG, MIDDLE, MIDDLE_FOUR, SHORT_YES, Claim, fractions, medians

TIGHTENED: Final = ("S1", "S3", "S4", "S7", "S11")
NOT_TIGHTENED: Final = ("S2", "S5", "S6", "S8", "S9", "S10", "S12")

PERSONA_CHECKS: Final[tuple[Claim, ...]] = (
    Claim("P2-fig3a-walk", "The first red triangle at (44, 15) represents that the first "
          "No-utterance with ne was issued here", "Sec. II-C, Fig. 3(a)", ("P2",),
          "P2's median ne walk (Yes-utterances with ne minus No-utterances with ne) over "
          "turns 1-43", medians("teacher.ne_walk@43"), lo=16.0, hi=16.0),
    Claim("P2-fig3a-no-ne-first", "The first red triangle at (44, 15) represents that the "
          "first No-utterance with ne was issued here", "Sec. II-C, Fig. 3(a)", ("P2",),
          "share of P2's sessions with a No-utterance with ne before turn 44",
          fractions("teacher.ne_no_before_44", "max"), hi=0.0),
    Claim("short-yes-only", "Four of them did not give any No-utterances.", "Sec. III-D-1",
          SHORT_YES, "highest participant median number of No-utterances",
          medians("teacher.no_total", "max"), hi=0.0),
    Claim("S6-one-no", "One of them, S1, gave only one No-utterance. (the fifth of the "
          "short group is S6)", "Sec. III-D-1", ("S6",), "S6's median number of "
          "No-utterances", medians("teacher.no_total"), lo=1.0, hi=1.0),
    Claim("S12-sixteen", "the number of No-utterances of the participant was 16",
          "Sec. III-D-2", ("S12",), "S12's median number of No-utterances",
          medians("teacher.no_total"), lo=16.0, hi=16.0),
    Claim("middle-fewer-than-S12", "the number of No-utterances of the participant was 16, "
          "which was the largest among the middle duration group.", "Sec. III-D-2",
          MIDDLE_FOUR, "highest median number of No-utterances of S3, S4, S5, S10",
          medians("teacher.no_total", "max"), hi=15.0),
    Claim("middle-no-from-beginning", "They gave No-utterances from the beginning.",
          "Sec. III-D-2", MIDDLE, "highest participant median of the first No-utterance's "
          "turn as a share of the session (within the first tenth: 'from the beginning')",
          medians("teacher.first_no_share", "max"), hi=0.1),
    Claim("long-no-from-beginning", "Although they also gave No-utterances from the "
          "beginning", "Sec. III-D-3", LONG, "highest participant median of the first "
          "No-utterance's turn as a share of the session (within the first tenth)",
          medians("teacher.first_no_share", "max"), hi=0.1),
    Claim("S1-S12-yes-early", "two of the three participants (Participants S1 and S12) "
          "used Yes-utterances frequently in the early stage", "Sec. III-C", ("S1", "S12"),
          "lowest participant median of the No-share after the first third minus the "
          "No-share in the first third", medians("teacher.late_minus_early"), lo=1e-9),
    Claim("tightening-seen", "The emergence of tightening was seen in 5 participants, S1, "
          "S3, S4, S7, and S11, out of 12 participants.", "Sec. III-C", TIGHTENED,
          "lowest share of their sessions with a tightening",
          fractions("teacher.tightenings"), lo=0.5, binding=False),
    Claim("tightening-not-others", "The emergence of tightening was seen in 5 "
          "participants, S1, S3, S4, S7, and S11, out of 12 participants.", "Sec. III-C",
          NOT_TIGHTENED, "highest share of the other participants' sessions with a "
          "tightening", fractions("teacher.tightenings", "max"), hi=0.0),
    Claim("S1-documented-tightening", "given a Yes-utterance with ka by S1, the robot "
          "responded with no action and a nee utterance six times. While S1 gave a positive "
          "reward on the first three occasions, gave a negative reward on the remaining "
          "three occasions", "Sec. III-C", ("S1",), "the + S1 gives to no motion with nee "
          "after a Yes-utterance with ka before it punishes it (-1: never rewarded)",
          medians("teacher.documented_after"), lo=3.0, hi=3.0),
    Claim("S1-four-tightenings", "For S1 who gave a large number of utterances, we "
          "observed the emergence of tightening four times.", "Sec. III-C", ("S1",),
          "S1's median number of situations tightened", medians("teacher.tightenings"),
          lo=4.0, hi=4.0, scale=4.0, binding=False),
)
