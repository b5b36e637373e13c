"""Learner 1, ``switching`` (Experiment 1, Fig. 2 of the paper; docs/MODEL.md "Learner 1").

Blocks (each a Q table with softmax, eqs. (1) and (2)):

* ``process``: state = heard particle; actions ``memorize``, ``recall``.
* ``speech``: state = heard particle; actions ``nee``, ``none``.
* ``memory``: state = object seen; actions = the world's content words.

Turn: sample ``process`` and ``speech`` (draws ``uniform(seed, turn, "process")`` and
``"speech"``). ``memorize`` -> motion ``nod``. ``recall`` -> ``recall_probability`` =
P(word heard | object) of the memory softmax; verified iff it *exceeds* (strictly)
``recall_threshold`` -> ``nod``, else ``shake``. On reward r: ``process`` and ``speech``
of the particle learn r; ``memory(object, word)`` learns r, or -r when the motion was
``shake``; under ``memory_update = memorize_only`` the memory learns only after memorize.

Decisions where docs/MODEL.md is silent:

* Decision.blocks holds ``process`` and ``speech`` (the memory block is not sampled);
  ``recall_probability`` and ``verified`` are None after memorize; ``belief`` is None.
* On every reward one QSnapshot per block, in the order process, speech, memory, each
  holding the whole table (every particle, every object). No StateSplit/PolicyChange.
* Teacher-forced mode keeps the recorded ``process`` (from ``blocks["process"]``; sampled
  if the recording has none), the recorded ``speech`` and the recorded ``motion`` (any
  motion name is accepted: only ``shake`` changes the memory update). Probabilities, the
  recall probability and ``verified`` are re-derived, so ``verified`` may disagree with
  the kept motion: :meth:`Switching.divergences` then reports ``"motion"``.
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
    QSnapshot,
    Reward,
    SessionStart,
    Utterance,
)
from dalog.learners.base import (
    Learner,
    QTable,
    TurnState,
    block_divergence,
    check_forced,
    forced_action,
    sample,
)
from dalog.learners.params import CommonParams, SwitchingParams, params_of
from dalog.learners.rng import uniforms
from dalog.world.protocol import TurnCursor

NAME: Final = "switching"
PROCESS: Final = ("memorize", "recall")
SPEECH: Final = ("nee", "none")
MEMORIZE: Final = 0
RECALL: Final = 1
NOD: Final = "nod"
SHAKE: Final = "shake"
BLOCKS: Final = ("process", "speech", "memory")
_DRAWN: Final = ("process", "speech")  # the blocks drawn for


class SwitchingState(TurnState, frozen=True, kw_only=True):
    """State of the switching learner: its three tables and the open turn.

    Rows of ``process``/``speech`` follow ``world.particles``; rows of ``memory`` follow
    ``world.objects`` and its columns ``world.words``.
    """

    params: SwitchingParams
    process: QTable
    speech: QTable
    memory: QTable
    chosen_process: int = -1  # of the open turn's last decision
    chosen_speech: int = -1
    shook: bool = False  # the last decision's motion was a shake


class Switching(Learner[SwitchingState]):
    """The switching learner (process selection by particle, recall & comparison)."""

    name: ClassVar[str] = NAME
    params_type: ClassVar[type[CommonParams]] = SwitchingParams
    decision_blocks: ClassVar[tuple[str, ...]] = ("process", "speech")
    blocks: ClassVar[tuple[str, ...]] = BLOCKS

    def actions_of(self, state: SwitchingState, block: str) -> tuple[str, ...]:
        """Actions of ``block`` (the memory block's are the world's words)."""
        return self._layout(state, block)[1]

    def init(self, start: SessionStart) -> SwitchingState:
        if start.learner != NAME:
            raise ParameterError(f"session start is for learner '{start.learner}', not '{NAME}'")
        params = params_of(SwitchingParams, start.params)
        world = start.world
        q0, tau = params.q_init, params.tau
        n = len(world.particles)
        return SwitchingState(
            seed=start.seed, rng=start.rng, world=world, params=params,
            process=QTable.filled(n, PROCESS, q0, tau),
            speech=QTable.filled(n, SPEECH, q0, tau),
            memory=QTable.filled(len(world.objects), world.words, q0, tau),
        )

    def params_of(self, state: SwitchingState) -> CommonParams:
        return state.params

    # ------------------------------------------------------------------ decision

    def _decide(self, state: SwitchingState, event: Utterance | Correction,
                cursor: TurnCursor, forced: Decision | None
                ) -> tuple[SwitchingState, tuple[DerivedEvent, ...]]:
        obj, word, particle = cursor.obj, cursor.word, cursor.particle
        world = state.world
        seed = state.seed
        turn = event.turn
        pname = world.particles[particle]
        proc_p = state.process.p[particle]
        speech_p = state.speech.p[particle]
        d_proc, d_speech = uniforms(seed, turn, _DRAWN, state.rng)
        recall_probability: float | None = None
        verified: bool | None = None
        if forced is None:
            proc = sample(proc_p, d_proc)
            sp = sample(speech_p, d_speech)
            if proc == RECALL:
                recall_probability = state.memory.p[obj][word]
                verified = recall_probability > state.params.recall_threshold
                motion = NOD if verified else SHAKE
            else:
                motion = NOD
        else:
            o_name, w_name = world.objects[obj], world.words[word]
            if (forced.turn != turn or forced.object != o_name or forced.word != w_name
                    or forced.particle != pname):
                check_forced(forced, event, o_name, w_name, pname)  # raises
            bc = forced.blocks.get("process")
            proc = sample(proc_p, d_proc) if bc is None else forced_action(
                event, "process", PROCESS, bc.action)
            sp = forced_action(event, "speech", SPEECH, forced.speech)
            if proc == RECALL:
                recall_probability = state.memory.p[obj][word]
                verified = recall_probability > state.params.recall_threshold
            motion = forced.motion
        decision = Decision(
            seq=event.seq + 1, turn=turn,
            object=world.objects[obj], word=world.words[word], particle=pname,
            blocks={
                "process": BlockChoice(state=pname, action=PROCESS[proc],
                                       probabilities=dict(zip(PROCESS, proc_p, strict=False)),
                                       draw=d_proc),
                "speech": BlockChoice(state=pname, action=SPEECH[sp],
                                      probabilities=dict(zip(SPEECH, speech_p, strict=False)),
                                      draw=d_speech),
            },
            motion=motion, speech=SPEECH[sp], belief=None,
            recall_probability=recall_probability, verified=verified, attempt=cursor.attempt,
        )
        new = msgspec.structs.replace(
            state, cursor=cursor, chosen_process=proc, chosen_speech=sp, shook=motion == SHAKE)
        return new, (decision,)

    # ------------------------------------------------------------------ reward

    def _reward(self, state: SwitchingState, event: Reward, cursor: TurnCursor
                ) -> tuple[SwitchingState, tuple[DerivedEvent, ...]]:
        params = state.params
        alpha, tau = params.alpha, params.tau
        r = float(event.value)
        i = cursor.particle
        process = state.process.with_learned(i, state.chosen_process, r, alpha, tau)
        speech = state.speech.with_learned(i, state.chosen_speech, r, alpha, tau)
        memory = state.memory
        if params.memory_update == "always" or state.chosen_process == MEMORIZE:
            memory = memory.with_learned(cursor.obj, cursor.word, -r if state.shook else r,
                                         alpha, tau)
        new = msgspec.structs.replace(state, cursor=cursor, process=process, speech=speech,
                                      memory=memory)
        world = state.world
        seq, turn = event.seq, event.turn
        particles = world.particles
        out: tuple[DerivedEvent, ...] = (
            QSnapshot(seq=seq + 1, turn=turn, block="process",
                      states=process.snapshot(particles, range(len(particles)))),
            QSnapshot(seq=seq + 2, turn=turn, block="speech",
                      states=speech.snapshot(particles, range(len(particles)))),
            QSnapshot(seq=seq + 3, turn=turn, block="memory",
                      states=memory.snapshot(world.objects, range(len(world.objects)))),
        )
        return new, out

    # ------------------------------------------------------------------ analysis

    def divergences(self, decision: Decision, params: CommonParams | None = None
                    ) -> tuple[str, ...]:
        """``process``/``speech`` whose own draw would differ, and ``motion`` when the
        recorded motion is not what the decision's process and ``verified`` give."""
        out = [b for b in ("process", "speech")
               if block_divergence(decision, b, PROCESS if b == "process" else SPEECH)]
        bc = decision.blocks.get("process")
        if bc is not None:
            if bc.action == "recall":
                expected = None if decision.verified is None else (
                    NOD if decision.verified else SHAKE)
            else:
                expected = NOD
            if expected is not None and decision.motion != expected:
                out.append("motion")
        return tuple(out)

    def _layout(self, state: SwitchingState, block: str
                ) -> tuple[tuple[str, ...], tuple[str, ...], QTable]:
        if block == "process":
            return state.world.particles, PROCESS, state.process
        if block == "speech":
            return state.world.particles, SPEECH, state.speech
        if block == "memory":
            return state.world.objects, state.world.words, state.memory
        raise ParameterError(f"switching has no block '{block}' (blocks: {', '.join(BLOCKS)})")

    def q_table(self, state: SwitchingState, block: str) -> dict[str, dict[str, float]]:
        keys, _, t = self._layout(state, block)
        return t.as_dict(keys, range(len(keys)))

    def probabilities(self, state: SwitchingState, block: str) -> dict[str, dict[str, float]]:
        keys, _, t = self._layout(state, block)
        return t.as_dict(keys, range(len(keys)), probabilities=True)

    def with_q(self, state: SwitchingState, block: str, key: str,
               values: Mapping[str, float]) -> SwitchingState:
        keys, actions, t = self._layout(state, block)
        if key not in keys:
            raise ParameterError(f"switching block '{block}' has no state '{key}' "
                                 f"(states: {', '.join(keys)})")
        i = keys.index(key)
        row = list(t.q[i])
        for a, v in values.items():
            if a not in actions:
                raise ParameterError(f"switching block '{block}' has no action '{a}' "
                                     f"(actions: {', '.join(actions)})")
            row[actions.index(a)] = float(v)
        new_t = t.with_row(i, tuple(row), state.params.tau)
        return msgspec.structs.replace(state, **{block: new_t})


SWITCHING: Final = Switching()
