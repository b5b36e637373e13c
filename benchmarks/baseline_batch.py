"""The sweep kernel as it was before the rewrite (dalog 0.1, ``dalog/batch.py``), kept as
the baseline of ``bench_sweep.py``: copied, not imported, so that it stays what it was.

``run_baseline(program, params, threshold)`` steps every parameter set through a
:class:`dalog.learners.batch.Program` with numpy passes over the parameter axis (about
58 numpy calls and 79 indexing operations per turn) and returns its outcomes as a dict.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any, Final

import numpy as np
import numpy.typing as npt

from dalog.analysis import CORRECT_RESPONSES
from dalog.learners.rng import V1, uniforms_array
from dalog.learners.stepwise import CONSISTENCY, MOTION, pair_keys, state_keys
from dalog.learners.switching import PROCESS, SPEECH

F64 = npt.NDArray[np.float64]
I64 = npt.NDArray[np.int64]
Bool = npt.NDArray[np.bool_]
BatchResult = dict
BatchHistory = dict
Program = Any
ParamSets = Any

DRAW_BLOCKS: Final[Mapping[str, tuple[str, ...]]] = {
    "switching": ("process", "speech"), "stepwise": ("memory", "motion", "speech")}
DIVERGENCE_BLOCKS: Final[Mapping[str, tuple[str, ...]]] = {
    "switching": ("process", "speech", "motion"), "stepwise": ("memory", "motion", "speech")}
SPLIT_BLOCKS: Final[Mapping[str, tuple[str, ...]]] = {
    "switching": (), "stepwise": ("motion", "speech")}
CRITERION_BLOCKS: Final[Mapping[str, tuple[str, ...]]] = {
    "switching": ("process", "speech"), "stepwise": ("motion", "speech")}
SPLIT_REQUIRED: Final[frozenset[tuple[str, str, str]]] = frozenset(
    {("stepwise", "motion", "ka")})

_NOD: Final = 0
_SHAKE: Final = 1
_OTHER: Final = 2
_RECALL: Final = 1
_MEMORIZE: Final = 0


def draws(program: Program, seeds: Sequence[int]) -> F64:
    """The draws of every decision and draw block, shape ``(D, blocks, len(seeds))``."""
    blocks = DRAW_BLOCKS[program.learner]
    turns = program.turn.astype(np.uint64)
    if program.rng == V1:  # no vectorised form: one hash per distinct (turn, seed)
        out = np.empty((program.decisions, len(blocks), len(seeds)))
        cache: dict[int, F64] = {}
        for d, t in enumerate(program.turn.tolist()):
            row = cache.get(t)
            if row is None:
                row = cache[t] = uniforms_array(np.asarray(seeds, dtype=np.uint64),
                                                np.uint64(t), blocks, V1)
            out[d] = row
        return out
    got = uniforms_array(np.asarray(seeds, dtype=np.uint64)[None, :], turns[:, None],
                         blocks, program.rng)  # (blocks, D, seeds)
    return np.ascontiguousarray(got.transpose(1, 0, 2))


def _softmax(q: F64, tau: F64) -> F64:
    """Eq. (2) over axis 0 of ``q`` (actions, P), in the scalar learner's order."""
    m = np.maximum(q[0], q[1])
    for k in range(2, q.shape[0]):
        m = np.maximum(m, q[k])
    e: F64 = q - m
    e /= tau
    np.exp(e, out=e)
    s = e[0] + e[1]
    for k in range(2, e.shape[0]):
        s += e[k]
    e /= s
    return e


def _last_nonzero(p: F64) -> I64:
    return np.asarray(p.shape[0] - 1 - np.argmax(p[::-1] > 0.0, axis=0), dtype=np.int64)


def _own(p: F64, d: F64) -> I64:
    """The sampled action: the first whose cumulative probability exceeds the draw (the
    cumulative sums added left to right, as ``dalog.learners.base.sample``)."""
    cum = p[0]
    own = np.asarray(cum <= d, dtype=np.int64)
    for k in range(1, p.shape[0]):
        cum = cum + p[k]
        own += cum <= d
    over = own == p.shape[0]
    if over.any():  # rounding left the total below the draw: the last non-zero action
        own = np.where(over, _last_nonzero(p), own)
    return own


def _diverges(p: F64, d: F64, a: int) -> Bool:
    """Whether the sampled action under ``p`` and draw ``d`` is not ``a`` (as ``_own``)."""
    lo = p[0] if a > 0 else None
    for k in range(1, a):
        assert lo is not None
        lo = lo + p[k]
    hi = p[0] if lo is None else lo + p[a]
    same = d < hi
    if lo is not None:
        same &= lo <= d
    total = hi
    for k in range(a + 1, p.shape[0]):
        total = total + p[k]
    over = d >= total
    if over.any():  # rounding left the total below the draw: the last non-zero action
        same = np.where(over, _last_nonzero(p) == a, same)
    return np.asarray(~same, dtype=np.bool_)


def _argmax(p: F64) -> I64:
    return np.asarray(np.argmax(p, axis=0), dtype=np.int64)


def _correct_table(learner: str, block: str, keys: Sequence[str],
                   actions: Sequence[str]) -> list[int]:
    table = CORRECT_RESPONSES.get(learner, {}).get(block, {})
    out = []
    for k in keys:
        a = table.get(k, table.get("*"))
        out.append(actions.index(a) if a is not None and a in actions else -1)
    return out


class _Criterion:
    """Running turns-to-criterion of one block, per particle and parameter set."""

    def __init__(self, learner: str, block: str, particles: tuple[str, ...],
                 keys: Sequence[str], actions: Sequence[str], size: int,
                 threshold: float, splits: bool) -> None:
        n = len(particles)
        self.correct = _correct_table(learner, block, keys, actions)
        self.threshold = threshold
        self.n = n
        self.splits = splits
        self.required = [(learner, block, p) in SPLIT_REQUIRED for p in particles]
        defined = []
        for i in range(n):
            ok = self.required[i] or self.correct[i] >= 0
            if splits:
                ok = ok and self.correct[n + 2 * i] >= 0 and self.correct[n + 2 * i + 1] >= 0
            defined.append(ok)
        self.defined = np.array(defined, dtype=np.bool_)
        self.cond = np.zeros((n, size), dtype=np.bool_)
        self.since = np.full((n, size), -1, dtype=np.int64)

    def update(self, i: int, turn: int, p: F64, split: Bool | None, n_split: int) -> None:
        if not self.defined[i]:
            return
        th = self.threshold
        size = self.cond.shape[1]
        if self.required[i] or n_split == size:
            parent: Bool = np.zeros(size, dtype=np.bool_)
        else:
            parent = p[i, self.correct[i]] > th
        if split is None or n_split == 0:
            new = parent
        else:
            n = self.n
            kids = ((p[n + 2 * i, self.correct[n + 2 * i]] > th)
                    & (p[n + 2 * i + 1, self.correct[n + 2 * i + 1]] > th))
            new = kids if n_split == size else np.where(split, kids, parent)
        became = new & ~self.cond[i]
        if became.any():
            self.since[i][became] = turn
        self.cond[i] = new

    def result(self) -> I64:
        return np.asarray(np.where(self.cond, self.since, -1), dtype=np.int64)


class _SplitTable:
    """A stepwise motion/speech table for P sets: rows = particles, then their children."""

    def __init__(self, n: int, actions: int, q0: F64, tau: F64) -> None:
        size = q0.shape[0]
        self.n = n
        self.q = np.empty((3 * n, actions, size))
        self.q[:] = q0
        self.p = np.empty_like(self.q)
        self.p[:] = _softmax(np.broadcast_to(q0, (actions, size)).copy(), tau)
        self.p_zero = _softmax(np.zeros((actions, size)), tau)
        self.split = np.zeros((n, size), dtype=np.bool_)
        self.n_split = [0] * n
        self.size = size

    def mode(self, i: int) -> int:
        """0: particle ``i`` unsplit in every set; 2: split in every set; 1: mixed."""
        k = self.n_split[i]
        return 0 if k == 0 else 2 if k == self.size else 1

    def rows(self, i: int, belief: int) -> tuple[int, int]:
        return i, self.n + 2 * i + belief

    def get(self, t: F64, i: int, c: int, mode: int) -> F64:
        row: F64 = t[c] if mode == 2 else t[i]
        if mode == 1:
            row = np.where(self.split[i], t[c], t[i])
        return row

    def put(self, i: int, c: int, mode: int, q: F64, p: F64) -> None:
        if mode == 0:
            self.q[i] = q
            self.p[i] = p
        elif mode == 2:
            self.q[c] = q
            self.p[c] = p
        else:
            s = self.split[i]
            np.copyto(self.q[i], q, where=~s)
            np.copyto(self.p[i], p, where=~s)
            np.copyto(self.q[c], q, where=s)
            np.copyto(self.p[c], p, where=s)

    def do_split(self, i: int, det: Bool, q: F64, p: F64, zero: Bool) -> None:
        if zero.any():
            q = np.where(zero, 0.0, q)
            p = np.where(zero, self.p_zero, p)
        for c in (self.n + 2 * i, self.n + 2 * i + 1):
            np.copyto(self.q[c], q, where=det)
            np.copyto(self.p[c], p, where=det)
        self.split[i] |= det
        self.n_split[i] = int(self.split[i].sum())

    def visible(self) -> Bool:
        """(3n, P): the rows a QSnapshot shows (every particle, the split ones' children)."""
        v = np.zeros((3 * self.n, self.size), dtype=np.bool_)
        v[: self.n] = True
        v[self.n::2] = self.split
        v[self.n + 1::2] = self.split
        return v


def _bits(div: Bool) -> npt.NDArray[np.uint8]:
    """(D, blocks, P) flags -> (P, D) bit flags."""
    out = np.zeros(div.shape[::2], dtype=np.uint8)
    for b in range(div.shape[1]):
        out |= div[:, b].astype(np.uint8) << np.uint8(b)
    return np.ascontiguousarray(out.T)


def _to_p_first(x: npt.NDArray[Any]) -> npt.NDArray[Any]:
    """(..., P) -> (P, ...)."""
    return np.ascontiguousarray(np.moveaxis(x, -1, 0))


# --------------------------------------------------------------------------- runners


def _run_stepwise(prog: Program, ps: ParamSets, dr: F64, threshold: float,
                  history: bool) -> BatchResult:
    world = prog.world
    particles = world.particles
    n, n_words = len(particles), len(world.words)
    size = ps.size
    alpha, tau, q0 = ps.floats("alpha"), ps.floats("tau"), ps.floats("q_init")
    thr = ps.floats("split_threshold")
    zero = ps.option_is("split_init", "zero")
    greedy = ps.option_is("consistency", "greedy")
    any_greedy = bool(greedy.any())
    both = ps.option_is("memory_update", "both")
    any_both = bool(both.any())
    keys = state_keys(world)
    pairs = pair_keys(world)
    mem_q = np.empty((len(pairs), 2, size))
    mem_q[:] = q0
    mem_p = np.empty_like(mem_q)
    mem_p[:] = _softmax(np.broadcast_to(q0, (2, size)).copy(), tau)
    motion = _SplitTable(n, len(MOTION), q0, tau)
    speech = _SplitTable(n, len(SPEECH), q0, tau)
    tables = (motion, speech)
    n_dec, n_rew = prog.decisions, prog.rewards
    div = np.zeros((n_dec, 3, size), dtype=np.bool_)
    split_turn = np.full((2, n, size), -1, dtype=np.int64)
    split_prob = np.full((2, n, size), np.nan)
    rd = np.zeros(size, dtype=np.bool_)
    any_rd = False
    policy = np.full(size, -1, dtype=np.int64)
    crit = [_Criterion("stepwise", b, particles, keys, acts, size, threshold, True)
            for b, acts in (("motion", MOTION), ("speech", SPEECH))]
    if history:
        h_dp = {"memory": np.empty((n_dec, 2, size)), "motion": np.empty((n_dec, 3, size)),
                "speech": np.empty((n_dec, 2, size))}
        h_ds = {"memory": np.empty((n_dec, size), dtype=np.int64),
                "motion": np.empty((n_dec, size), dtype=np.int64),
                "speech": np.empty((n_dec, size), dtype=np.int64)}
        h_q = {"memory": np.empty((n_rew, *mem_q.shape)),
               "motion": np.empty((n_rew, *motion.q.shape)),
               "speech": np.empty((n_rew, *speech.q.shape))}
        h_p = {k: np.empty_like(v) for k, v in h_q.items()}
        h_v = {"memory": np.ones((n_rew, len(pairs), size), dtype=np.bool_),
               "motion": np.empty((n_rew, 3 * n, size), dtype=np.bool_),
               "speech": np.empty((n_rew, 3 * n, size), dtype=np.bool_)}
    obj_of, word_of = prog.obj.tolist(), prog.word.tolist()
    part_of, hid_of = prog.particle.tolist(), prog.hidden.tolist()
    mo_of, sp_of = prog.motion.tolist(), prog.speech.tolist()
    r_turn, r_val = prog.reward_turn.tolist(), prog.reward_value.tolist()
    # the open turn's last decision
    pair = i = belief = 0
    chosen: list[int] = [0, 0]
    rows: list[tuple[int, int, int]] = [(0, 0, 0), (0, 0, 0)]
    probs: list[F64] = [np.empty(0), np.empty(0)]
    for op in prog.ops:
        if op >= 0:
            d = op
            i, belief = part_of[d], hid_of[d]
            pair = obj_of[d] * n_words + word_of[d]
            chosen = [mo_of[d], sp_of[d]]
            mp = mem_p[pair]
            if any_greedy:
                div[d, 0] = np.where(greedy, _argmax(mp), _own(mp, dr[d, 0])) != belief
            else:
                div[d, 0] = _diverges(mp, dr[d, 0], belief)
            if history:
                h_dp["memory"][d] = mp
                h_ds["memory"][d] = pair
            for b, tab in enumerate(tables):
                pi, c = tab.rows(i, belief)
                mode = tab.mode(i)
                bp = tab.get(tab.p, pi, c, mode)
                a = chosen[b]
                div[d, 1 + b] = _diverges(bp, dr[d, 1 + b], a)
                probs[b] = bp[a].copy()
                rows[b] = (pi, c, mode)
                if history:
                    name = "motion" if b == 0 else "speech"
                    h_dp[name][d] = bp
                    h_ds[name][d] = np.where(tab.split[i], c, pi) if mode == 1 else (
                        c if mode == 2 else pi)
            continue
        k = -op - 1
        r, t = r_val[k], r_turn[k]
        for b, tab in enumerate(tables):
            pi, c, mode = rows[b]
            a = chosen[b]
            q = tab.get(tab.q, pi, c, mode)
            q = q.copy() if mode != 1 else q
            q[a] = q[a] + alpha * (r - q[a])
            p = _softmax(q, tau)
            tab.put(pi, c, mode, q, p)
            if r < 0 and mode != 2:
                det = probs[b] > thr
                if mode == 1:
                    det &= ~tab.split[i]
                if det.any():
                    tab.do_split(i, det, q, p, zero)
                    split_turn[b, i][det] = t
                    split_prob[b, i][det] = probs[b][det]
                    new = det & ~rd
                    if new.any():
                        policy[new] = t
                        rd |= new
                        any_rd = True
        # memorization policy (the new policy applies from the detecting turn on)
        row = mem_q[pair]
        c0, c1 = row[0], row[1]
        if not any_rd:
            row[0] = c0 + alpha * (1.0 - c0)
        else:
            r2 = -r if chosen[0] == _SHAKE else r
            up0 = c0 + alpha * (1.0 - c0)
            if r2 > 0:  # target consistent: everyone learns +1 on it
                new1 = np.where(rd & both, c1 + alpha * (-1.0 - c1), c1) if any_both else c1
                row[0] = up0
                row[1] = new1
            else:  # target inconsistent for the reward-driven sets
                down0 = np.where(both, c0 + alpha * (-1.0 - c0), c0) if any_both else c0
                new0 = np.where(rd, down0, up0)
                new1 = np.where(rd, c1 + alpha * (1.0 - c1), c1)
                row[0] = new0
                row[1] = new1
        mem_p[pair] = _softmax(row, tau)
        for b, tab in enumerate(tables):
            crit[b].update(i, t, tab.p, tab.split[i], tab.n_split[i])
        if history:
            h_q["memory"][k], h_p["memory"][k] = mem_q, mem_p
            for name, tab in (("motion", motion), ("speech", speech)):
                h_q[name][k], h_p[name][k] = tab.q, tab.p
                h_v[name][k] = tab.visible()
    hist = None
    if history:
        hist = BatchHistory(
            decision_probabilities={k: _to_p_first(v) for k, v in h_dp.items()},
            decision_state={k: _to_p_first(v) for k, v in h_ds.items()},
            q_after={k: _to_p_first(v) for k, v in h_q.items()},
            p_after={k: _to_p_first(v) for k, v in h_p.items()},
            visible_after={k: _to_p_first(v) for k, v in h_v.items()})
    return BatchResult(
        learner="stepwise", size=size, particles=particles,
        states={"memory": pairs, "motion": keys, "speech": keys},
        actions={"memory": CONSISTENCY, "motion": MOTION, "speech": SPEECH},
        q={"memory": _to_p_first(mem_q), "motion": _to_p_first(motion.q),
           "speech": _to_p_first(speech.q)},
        p={"memory": _to_p_first(mem_p), "motion": _to_p_first(motion.p),
           "speech": _to_p_first(speech.p)},
        visible={"memory": np.ones((size, len(pairs)), dtype=np.bool_),
                 "motion": _to_p_first(motion.visible()),
                 "speech": _to_p_first(speech.visible())},
        decision_turn=prog.turn, decision_attempt=prog.attempt,
        divergence_blocks=DIVERGENCE_BLOCKS["stepwise"], divergence_bits=_bits(div),
        recall_probability=np.zeros((size, 0)), verified=np.zeros((size, 0), dtype=np.bool_),
        split_blocks=SPLIT_BLOCKS["stepwise"], split_turn=_to_p_first(split_turn),
        split_probability=_to_p_first(split_prob), policy_turn=policy,
        reward_turn=prog.reward_turn, criterion_blocks=CRITERION_BLOCKS["stepwise"],
        criterion_turn=_to_p_first(np.stack([c.result() for c in crit])),
        criterion_defined=np.stack([c.defined for c in crit]), threshold=threshold,
        history=hist)


def _run_switching(prog: Program, ps: ParamSets, dr: F64, threshold: float,
                   history: bool) -> BatchResult:
    world = prog.world
    particles, objects, words = world.particles, world.objects, world.words
    n = len(particles)
    size = ps.size
    alpha, tau, q0 = ps.floats("alpha"), ps.floats("tau"), ps.floats("q_init")
    rthr = ps.floats("recall_threshold")
    always = ps.option_is("memory_update", "always")
    all_always = bool(always.all())

    def filled(rows: int, actions: int) -> tuple[F64, F64]:
        q = np.empty((rows, actions, size))
        q[:] = q0
        p = np.empty_like(q)
        p[:] = _softmax(np.broadcast_to(q0, (actions, size)).copy(), tau)
        return q, p

    proc_q, proc_p = filled(n, 2)
    sp_q, sp_p = filled(n, 2)
    mem_q, mem_p = filled(len(objects), len(words))
    n_dec, n_rew = prog.decisions, prog.rewards
    div = np.zeros((n_dec, 3, size), dtype=np.bool_)
    rp_all = np.full((n_dec, size), np.nan)
    ver_all = np.zeros((n_dec, size), dtype=np.bool_)
    crit = [_Criterion("switching", "process", particles, particles, PROCESS, size,
                       threshold, False),
            _Criterion("switching", "speech", particles, particles, SPEECH, size,
                       threshold, False)]
    if history:
        h_dp = {"process": np.empty((n_dec, 2, size)), "speech": np.empty((n_dec, 2, size))}
        h_ds = {"process": np.empty((n_dec, size), dtype=np.int64),
                "speech": np.empty((n_dec, size), dtype=np.int64)}
        h_q = {"process": np.empty((n_rew, *proc_q.shape)),
               "speech": np.empty((n_rew, *sp_q.shape)),
               "memory": np.empty((n_rew, *mem_q.shape))}
        h_p = {k: np.empty_like(v) for k, v in h_q.items()}
    obj_of, word_of = prog.obj.tolist(), prog.word.tolist()
    part_of, hid_of = prog.particle.tolist(), prog.hidden.tolist()
    mo_of, sp_of = prog.motion.tolist(), prog.speech.tolist()
    r_turn, r_val = prog.reward_turn.tolist(), prog.reward_value.tolist()
    i = o = w = proc = sp = mc = 0
    for op in prog.ops:
        if op >= 0:
            d = op
            i, o, w = part_of[d], obj_of[d], word_of[d]
            proc, sp, mc = hid_of[d], sp_of[d], mo_of[d]
            pp, spp = proc_p[i], sp_p[i]
            div[d, 0] = _diverges(pp, dr[d, 0], proc)
            div[d, 1] = _diverges(spp, dr[d, 1], sp)
            if proc == _RECALL:
                rp = mem_p[o, w]
                ver = rp > rthr
                rp_all[d] = rp
                ver_all[d] = ver
                div[d, 2] = np.where(ver, _NOD, _SHAKE) != mc
            else:
                div[d, 2] = mc != _NOD
            if history:
                h_dp["process"][d], h_dp["speech"][d] = pp, spp
                h_ds["process"][d] = i
                h_ds["speech"][d] = i
            continue
        k = -op - 1
        r, t = r_val[k], r_turn[k]
        for q_t, p_t, a in ((proc_q, proc_p, proc), (sp_q, sp_p, sp)):
            row = q_t[i]
            row[a] = row[a] + alpha * (r - row[a])
            p_t[i] = _softmax(row, tau)
        if all_always or proc == _MEMORIZE:
            row = mem_q[o]
            rm = -r if mc == _SHAKE else r
            row[w] = row[w] + alpha * (rm - row[w])
            mem_p[o] = _softmax(row, tau)
        else:
            rm = -r if mc == _SHAKE else r
            new = mem_q[o].copy()
            new[w] = new[w] + alpha * (rm - new[w])
            np.copyto(mem_q[o], new, where=always)
            np.copyto(mem_p[o], _softmax(new, tau), where=always)
        crit[0].update(i, t, proc_p, None, 0)
        crit[1].update(i, t, sp_p, None, 0)
        if history:
            h_q["process"][k], h_p["process"][k] = proc_q, proc_p
            h_q["speech"][k], h_p["speech"][k] = sp_q, sp_p
            h_q["memory"][k], h_p["memory"][k] = mem_q, mem_p
    hist = None
    if history:
        hist = BatchHistory(
            decision_probabilities={k: _to_p_first(v) for k, v in h_dp.items()},
            decision_state={k: _to_p_first(v) for k, v in h_ds.items()},
            q_after={k: _to_p_first(v) for k, v in h_q.items()},
            p_after={k: _to_p_first(v) for k, v in h_p.items()},
            visible_after={k: np.ones((size, n_rew, v.shape[1]), dtype=np.bool_)
                           for k, v in h_q.items()})
    return BatchResult(
        learner="switching", size=size, particles=particles,
        states={"process": particles, "speech": particles, "memory": objects},
        actions={"process": PROCESS, "speech": SPEECH, "memory": words},
        q={"process": _to_p_first(proc_q), "speech": _to_p_first(sp_q),
           "memory": _to_p_first(mem_q)},
        p={"process": _to_p_first(proc_p), "speech": _to_p_first(sp_p),
           "memory": _to_p_first(mem_p)},
        visible={"process": np.ones((size, n), dtype=np.bool_),
                 "speech": np.ones((size, n), dtype=np.bool_),
                 "memory": np.ones((size, len(objects)), dtype=np.bool_)},
        decision_turn=prog.turn, decision_attempt=prog.attempt,
        divergence_blocks=DIVERGENCE_BLOCKS["switching"], divergence_bits=_bits(div),
        recall_probability=_to_p_first(rp_all), verified=_to_p_first(ver_all),
        split_blocks=(), split_turn=np.full((size, 0, n), -1, dtype=np.int64),
        split_probability=np.full((size, 0, n), np.nan),
        policy_turn=np.full(size, -1, dtype=np.int64), reward_turn=prog.reward_turn,
        criterion_blocks=CRITERION_BLOCKS["switching"],
        criterion_turn=_to_p_first(np.stack([c.result() for c in crit])),
        criterion_defined=np.stack([c.defined for c in crit]), threshold=threshold,
        history=hist)



def run_baseline(program: Program, params: ParamSets, threshold: float = 0.9) -> dict[str, Any]:
    """The old ``dalog.batch.run`` with the recording's seed (no history)."""
    dr = draws(program, (program.seed,))
    if program.learner == "stepwise":
        return _run_stepwise(program, params, dr, threshold, False)
    return _run_switching(program, params, dr, threshold, False)
