"""Learner 2, ``stepwise`` (Experiment 2, Figs. 6-7 of the paper; docs/MODEL.md "Learner 2").

Blocks:

* ``memory``: state = (object, word) pair, key ``apple_banana``; actions ``consistent``,
  ``inconsistent``. Every pair of the world exists from the start at ``q_init``.
* ``motion``: actions ``nod``, ``shake``, ``none``; ``speech``: actions ``nee``, ``none``.
  Their states start as the particles; a state splits on its own into
  ``<particle>_yes``/``<particle>_no``.

Turn: the consistency check chooses ``consistent``/``inconsistent`` for the pair (draw
``uniform(seed, turn, "memory")``; under ``consistency = greedy`` the argmax, ties to the
first action, with the draw still recorded) -> belief yes/no. Motion and speech use the
particle's state, or ``<particle>_<belief>`` once that particle is split in that block.

On reward r: motion and speech learn r (eq. (1)); then scaffolding detection per block
(motion, then speech): r < 0, the chosen action's probability at decision time
*strictly* above ``split_threshold`` and the state used unsplit -> StateSplit. Then the
memorization policy: before the first detection anywhere ``memory(pair, consistent)``
learns +1 whatever the reward; after it r' = -r if the motion was ``shake`` else r, and
``consistent`` (r' > 0) or ``inconsistent`` (r' < 0) learns +1 (``memory_update = both``:
the other action also learns -1).

Decisions where docs/MODEL.md is silent:

* Split children start as copies of the parent's Q *after* this turn's update
  (``split_init = copy``), or at 0.0 (``zero``; not ``q_init``).
* The parent state is kept, frozen, in every later QSnapshot of its block (it is never
  used or updated again), so plots can end its curve at the split turn. Snapshot states
  are ordered by the world's particles, each split parent followed by its children:
  ``yo, ne, ne_yes, ne_no, ka``.
* The first detection switches the policy once (PolicyChange policy ``memorization``,
  ``always_consistent`` -> ``reward_driven``), and the new policy already applies to that
  same turn's memory update. Detection and splitting happen in the same step, so every
  split is a detection and vice versa (a split state can never detect again).
* Output order of a reward: StateSplit (motion, then speech), PolicyChange, then one
  QSnapshot per block in the order memory, motion, speech (whole tables).
* Teacher-forced mode keeps the recorded belief (``belief``, else
  ``blocks["memory"].action``, else sampled), ``motion`` and ``speech``; the state keys
  and all probabilities are re-derived (with this run's split status).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import ClassVar, Final

import msgspec

from dalog.errors import ParameterError
from dalog.events import (
    BlockChoice,
    Correction,
    Decision,
    DerivedEvent,
    Event,
    PolicyChange,
    QSnapshot,
    Reward,
    SessionStart,
    StateSplit,
    Utterance,
    World,
)
from dalog.learners.base import (
    Learner,
    QTable,
    TurnState,
    argmax,
    block_divergence,
    check_forced,
    forced_action,
    replace_at,
    sample,
    update,
)
from dalog.learners.params import CommonParams, StepwiseParams, params_of
from dalog.learners.rng import uniforms
from dalog.world.protocol import TurnCursor

NAME: Final = "stepwise"
CONSISTENCY: Final = ("consistent", "inconsistent")
MOTION: Final = ("nod", "shake", "none")
SPEECH: Final = ("nee", "none")
CONSISTENT: Final = 0
INCONSISTENT: Final = 1
SHAKE: Final = 1
BLOCKS: Final = ("memory", "motion", "speech")
BELIEFS: Final = ("yes", "no")
POLICY: Final = "memorization"
POLICY_OLD: Final = "always_consistent"
POLICY_NEW: Final = "reward_driven"
_DRAWN: Final = ("memory", "motion", "speech")  # the blocks drawn for


def recorded_belief(forced: Decision, event: Event) -> int | None:
    """The consistency belief a recorded decision shows (0 yes/consistent, 1 no), from
    ``belief`` or else the memory block's action; None when it shows neither (a
    recording of another learner)."""
    if forced.belief is not None:
        return BELIEFS.index(forced.belief)
    if "memory" in forced.blocks:
        return forced_action(event, "memory", CONSISTENCY, forced.blocks["memory"].action)
    return None


def state_keys(world: World) -> tuple[str, ...]:
    """Keys of the motion/speech rows: the particles, then ``p_yes``, ``p_no`` per particle.

    Row of particle ``i`` unsplit: ``i``; split: ``P + 2i`` (yes), ``P + 2i + 1`` (no).
    """
    ps = world.particles
    return ps + tuple(f"{p}_{b}" for p in ps for b in BELIEFS)


def pair_keys(world: World) -> tuple[str, ...]:
    """Keys of the memory rows, ``object_word``, objects outer (row ``o * W + w``)."""
    return tuple(f"{o}_{w}" for o in world.objects for w in world.words)


def _visible(split: tuple[bool, ...]) -> tuple[int, ...]:
    n = len(split)
    out: list[int] = []
    for i, s in enumerate(split):
        out.append(i)
        if s:
            out.extend((n + 2 * i, n + 2 * i + 1))
    return tuple(out)


class StepwiseState(TurnState, frozen=True, kw_only=True):
    """State of the stepwise learner: tables, splits, policy, the open turn.

    ``motion``/``speech`` have ``3 * P`` rows laid out as :func:`state_keys` (rows of
    unsplit children are placeholders, never shown); ``*_rows`` are the rows in use or
    frozen (what a QSnapshot shows), ``*_split[i]`` whether particle ``i`` is split.
    """

    params: StepwiseParams
    keys: tuple[str, ...]
    pairs: tuple[str, ...]
    memory: QTable
    motion: QTable
    speech: QTable
    motion_split: tuple[bool, ...]
    speech_split: tuple[bool, ...]
    motion_rows: tuple[int, ...]
    speech_rows: tuple[int, ...]
    reward_driven: bool = False
    # the open turn's last decision
    motion_row: int = -1
    chosen_motion: int = -1
    motion_prob: float = 0.0
    speech_row: int = -1
    chosen_speech: int = -1
    speech_prob: float = 0.0


def _route(split: tuple[bool, ...], particle: int, belief: int) -> int:
    return len(split) + 2 * particle + belief if split[particle] else particle


class Stepwise(Learner[StepwiseState]):
    """The stepwise learner (scaffolding detection, state-space reconstruction)."""

    name: ClassVar[str] = NAME
    params_type: ClassVar[type[CommonParams]] = StepwiseParams
    decision_blocks: ClassVar[tuple[str, ...]] = BLOCKS
    blocks: ClassVar[tuple[str, ...]] = BLOCKS

    def actions_of(self, state: StepwiseState, block: str) -> tuple[str, ...]:
        return _actions(block)

    def init(self, start: SessionStart) -> StepwiseState:
        if start.learner != NAME:
            raise ParameterError(f"session start is for learner '{start.learner}', not '{NAME}'")
        params = params_of(StepwiseParams, start.params)
        world = start.world
        q0 = params.q_init
        tau = params.tau
        n = len(world.particles)
        unsplit = (False,) * n
        return StepwiseState(
            seed=start.seed, rng=start.rng, world=world, params=params,
            keys=state_keys(world), pairs=pair_keys(world),
            memory=QTable.filled(len(world.objects) * len(world.words), CONSISTENCY,
                                 q0, tau),
            motion=QTable.filled(3 * n, MOTION, q0, tau),
            speech=QTable.filled(3 * n, SPEECH, q0, tau),
            motion_split=unsplit, speech_split=unsplit,
            motion_rows=tuple(range(n)), speech_rows=tuple(range(n)),
        )

    def params_of(self, state: StepwiseState) -> CommonParams:
        return state.params

    # ------------------------------------------------------------------ decision

    def _decide(self, state: StepwiseState, event: Utterance | Correction,
                cursor: TurnCursor, forced: Decision | None
                ) -> tuple[StepwiseState, tuple[DerivedEvent, ...]]:
        obj, word, particle = cursor.obj, cursor.word, cursor.particle
        world = state.world
        turn = event.turn
        o_name, w_name, p_name = world.objects[obj], world.words[word], world.particles[particle]
        pair = obj * len(world.words) + word
        mem_p = state.memory.p[pair]
        d_mem, d_motion, d_speech = uniforms(state.seed, turn, _DRAWN, state.rng)
        if forced is None:
            belief = (argmax(mem_p) if state.params.consistency == "greedy"
                      else sample(mem_p, d_mem))
        else:
            if (forced.turn != turn or forced.object != o_name or forced.word != w_name
                    or forced.particle != p_name):
                check_forced(forced, event, o_name, w_name, p_name)  # raises
            recorded = recorded_belief(forced, event)
            if recorded is not None:
                belief = recorded
            else:
                belief = (argmax(mem_p) if state.params.consistency == "greedy"
                          else sample(mem_p, d_mem))
        motion_row = _route(state.motion_split, particle, belief)
        speech_row = _route(state.speech_split, particle, belief)
        motion_p = state.motion.p[motion_row]
        speech_p = state.speech.p[speech_row]
        if forced is None:
            mo = sample(motion_p, d_motion)
            sp = sample(speech_p, d_speech)
        else:
            mo = forced_action(event, "motion", MOTION, forced.motion)
            sp = forced_action(event, "speech", SPEECH, forced.speech)
        keys = state.keys
        motion, speech = MOTION[mo], SPEECH[sp]
        # rows have the length of their block's actions by construction
        decision = Decision(
            seq=event.seq + 1, turn=turn, object=o_name, word=w_name, particle=p_name,
            blocks={
                "memory": BlockChoice(state.pairs[pair], CONSISTENCY[belief],
                                      dict(zip(CONSISTENCY, mem_p, strict=False)), d_mem),
                "motion": BlockChoice(keys[motion_row], motion,
                                      dict(zip(MOTION, motion_p, strict=False)), d_motion),
                "speech": BlockChoice(keys[speech_row], speech,
                                      dict(zip(SPEECH, speech_p, strict=False)), d_speech),
            },
            motion=motion, speech=speech, belief=BELIEFS[belief],
            recall_probability=None, verified=None, attempt=cursor.attempt,
        )
        new = msgspec.structs.replace(
            state, cursor=cursor, motion_row=motion_row, chosen_motion=mo,
            motion_prob=motion_p[mo],
            speech_row=speech_row, chosen_speech=sp, speech_prob=speech_p[sp])
        return new, (decision,)

    # ------------------------------------------------------------------ reward

    def _reward(self, state: StepwiseState, event: Reward, cursor: TurnCursor
                ) -> tuple[StepwiseState, tuple[DerivedEvent, ...]]:
        params = state.params
        alpha = params.alpha
        tau = params.tau
        r = float(event.value)
        seq = event.seq
        turn = event.turn
        keys = state.keys
        out: list[DerivedEvent] = []

        # motion and speech learn r, then scaffolding detection per block
        motion, motion_split, motion_rows, did_split = _learn(
            state.motion, state.motion_split, state.motion_rows, state.motion_row,
            state.chosen_motion, state.motion_prob, r, params)
        if did_split:
            out.append(_split_event(seq + 1 + len(out), turn, "motion", keys, state.motion_row,
                                    MOTION[state.chosen_motion], state.motion_prob))
        speech, speech_split, speech_rows, did_split = _learn(
            state.speech, state.speech_split, state.speech_rows, state.speech_row,
            state.chosen_speech, state.speech_prob, r, params)
        if did_split:
            out.append(_split_event(seq + 1 + len(out), turn, "speech", keys, state.speech_row,
                                    SPEECH[state.chosen_speech], state.speech_prob))

        reward_driven = state.reward_driven
        if out and not reward_driven:
            reward_driven = True
            first = out[0]
            assert isinstance(first, StateSplit)
            out.append(PolicyChange(
                seq=seq + 1 + len(out), turn=turn, policy=POLICY, old=POLICY_OLD,
                new=POLICY_NEW,
                reason=f"first scaffolding detection: {first.block} state '{first.parent}'"))

        # memorization policy (the new policy applies from the detecting turn on)
        pair = cursor.obj * len(state.world.words) + cursor.word
        memory = state.memory
        if not reward_driven:
            memory = memory.with_learned(pair, CONSISTENT, 1.0, alpha, tau)
        else:
            r2 = -r if state.chosen_motion == SHAKE else r
            target = CONSISTENT if r2 > 0 else INCONSISTENT
            if params.memory_update == "both":
                row = memory.q[pair]
                other = 1 - target
                row = replace_at(row, target, update(row[target], 1.0, alpha))
                row = replace_at(row, other, update(row[other], -1.0, alpha))
                memory = memory.with_row(pair, row, tau)
            else:
                memory = memory.with_learned(pair, target, 1.0, alpha, tau)

        n = len(out)
        out.append(QSnapshot(seq=seq + 1 + n, turn=turn, block="memory", states=memory.snapshot(
            state.pairs, range(len(state.pairs)))))
        out.append(QSnapshot(seq=seq + 2 + n, turn=turn, block="motion", states=motion.snapshot(
            keys, motion_rows)))
        out.append(QSnapshot(seq=seq + 3 + n, turn=turn, block="speech", states=speech.snapshot(
            keys, speech_rows)))
        new = msgspec.structs.replace(
            state, cursor=cursor, memory=memory, motion=motion, motion_split=motion_split,
            motion_rows=motion_rows, speech=speech, speech_split=speech_split,
            speech_rows=speech_rows, reward_driven=reward_driven)
        return new, tuple(out)

    # ------------------------------------------------------------------ analysis

    def divergences(self, decision: Decision, params: CommonParams | None = None
                    ) -> tuple[str, ...]:
        """``memory`` (its own draw, or argmax under ``consistency = greedy``), ``motion``
        and ``speech`` whose own choice would differ from the recorded action."""
        greedy = isinstance(params, StepwiseParams) and params.consistency == "greedy"
        out: list[str] = []
        if block_divergence(decision, "memory", CONSISTENCY, greedy=greedy):
            out.append("memory")
        if block_divergence(decision, "motion", MOTION):
            out.append("motion")
        if block_divergence(decision, "speech", SPEECH):
            out.append("speech")
        return tuple(out)

    def _layout(self, state: StepwiseState, block: str
                ) -> tuple[tuple[str, ...], tuple[int, ...], QTable]:
        if block == "memory":
            return state.pairs, tuple(range(len(state.pairs))), state.memory
        if block == "motion":
            return state.keys, state.motion_rows, state.motion
        if block == "speech":
            return state.keys, state.speech_rows, state.speech
        raise ParameterError(f"stepwise has no block '{block}' (blocks: {', '.join(BLOCKS)})")

    def q_table(self, state: StepwiseState, block: str) -> dict[str, dict[str, float]]:
        keys, rows, t = self._layout(state, block)
        return t.as_dict(keys, rows)

    def probabilities(self, state: StepwiseState, block: str) -> dict[str, dict[str, float]]:
        keys, rows, t = self._layout(state, block)
        return t.as_dict(keys, rows, probabilities=True)

    def with_q(self, state: StepwiseState, block: str, key: str,
               values: Mapping[str, float]) -> StepwiseState:
        keys, rows, t = self._layout(state, block)
        in_use = [keys[i] for i in rows]
        if key not in in_use:
            raise ParameterError(f"stepwise block '{block}' has no state '{key}' in use "
                                 f"(states: {', '.join(in_use)})")
        i = keys.index(key)
        actions = _actions(block)
        row = list(t.q[i])
        for a, v in values.items():
            if a not in actions:
                raise ParameterError(f"stepwise block '{block}' has no action '{a}' "
                                     f"(actions: {', '.join(actions)})")
            row[actions.index(a)] = float(v)
        new_t = t.with_row(i, tuple(row), state.params.tau)
        return msgspec.structs.replace(state, **{block: new_t})

    def is_split(self, state: StepwiseState, block: str, particle: str) -> bool:
        """Whether ``particle``'s state of ``block`` (motion or speech) has split."""
        split = {"motion": state.motion_split, "speech": state.speech_split}.get(block)
        if split is None:
            raise ParameterError(f"stepwise block '{block}' does not split (motion, speech)")
        return split[state.world.particles.index(particle)]


def _actions(block: str) -> tuple[str, ...]:
    if block == "memory":
        return CONSISTENCY
    if block == "motion":
        return MOTION
    if block == "speech":
        return SPEECH
    raise ParameterError(f"stepwise has no block '{block}' (blocks: {', '.join(BLOCKS)})")


def _learn(t: QTable, split: tuple[bool, ...], rows: tuple[int, ...], i: int, a: int,
           prob: float, r: float, params: StepwiseParams
           ) -> tuple[QTable, tuple[bool, ...], tuple[int, ...], bool]:
    """Eq. (1) on row ``i`` action ``a``, then the scaffolding detection of the block."""
    t = t.with_learned(i, a, r, params.alpha, params.tau)
    n = len(split)
    if r < 0 and prob > params.split_threshold and i < n:  # i < n: an unsplit state
        yes, no = n + 2 * i, n + 2 * i + 1
        if params.split_init == "copy":
            t = t.with_copies(i, (yes, no))
        else:
            zero = (0.0,) * len(t.q[i])
            t = t.with_row(yes, zero, params.tau).with_row(no, zero, params.tau)
        split = (*split[:i], True, *split[i + 1:])
        return t, split, _visible(split), True
    return t, split, rows, False


def _split_event(seq: int, turn: int, block: str, keys: tuple[str, ...], row: int,
                 action: str, prob: float) -> StateSplit:
    parent = keys[row]
    n = len(keys) // 3
    return StateSplit(seq=seq, turn=turn, block=block, parent=parent,
                      children=(keys[n + 2 * row], keys[n + 2 * row + 1]), action=action,
                      probability=prob)


STEPWISE: Final = Stepwise()
