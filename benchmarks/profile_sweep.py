"""Where a sweep kernel's nanoseconds per step go (step = rewarded turn x parameter set).

Run: ``.venv/bin/python benchmarks/profile_sweep.py [--turns 200] [--sets 10000]``.
Prints a markdown table per learner.

Each variant runs in a fresh child process with its own numba cache folder (the patched
kernels are compiled there and never reach the package's cache):

* ``kernel``: the batch kernel as shipped;
* ``no exp``: :func:`dalog.learners.batch.vexp.vexp` replaced by one multiply-add;
* ``no exp, no division``: also every division of the softmax replaced by a multiply;
* ``no softmax``: the softmax returns its inputs (what is left: loads, stores, eq. (1),
  divergences, detection, criterion, the loop).

It also prints the vectorised loops of a turn's passes (stepwise ``decide``, ``learn``;
switching also ``memory3``) as compiled here, summed: instructions per set, divisions
per set and bytes loaded and stored per set (from
the loop's vector instructions), and ``libm exp`` / ``vexp`` / ``numpy exp`` in ns per
call. Timings are process CPU time, best of ``--repeat``.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

VARIANTS = ("kernel", "no exp", "no exp, no division", "no softmax")

_CHILD = r'''
import json, math, re, sys, time
sys.path.insert(0, sys.argv[1])
variant, learner = sys.argv[2], sys.argv[3]
turns, sets, repeat = int(sys.argv[4]), int(sys.argv[5]), int(sys.argv[6])
import numba
import numpy as np
from dalog.learners.batch import _jit as jit, _stepwise_loops as S, _switching_loops as W
if variant != "kernel":
    @jit.inlined
    def cheap_exp(x):
        return 1.0 + x * 0.001
    S.vexp = W.vexp = cheap_exp
if variant in ("no exp, no division", "no softmax"):
    @jit.inlined
    def soft2(q0, q1, tau):
        if variant == "no softmax":
            return q0, q1
        e = cheap_exp((q1 - q0) * tau)
        rs = (1.0 + e) * 0.5
        return rs, e * rs
    @jit.inlined
    def soft3(q0, q1, q2, tau):
        if variant == "no softmax":
            return q0, q1, q2
        m = max(max(q0, q1), q2)
        e0, e1, e2 = cheap_exp((q0 - m) * tau), cheap_exp((q1 - m) * tau), cheap_exp((q2 - m) * tau)
        rs = (e0 + e1 + e2) * 0.5
        return e0 * rs, e1 * rs, e2 * rs
    S.soft2 = W.soft2 = soft2
    S.soft3 = soft3
from bench_sweep import PERSONAS, param_sets
from dalog.learners.batch import compile_recording, run
from dalog.replication.simulate import events_of, simulate
prog = compile_recording(events_of(simulate(PERSONAS[learner], learner, seed=1, turns=turns)))
ps = param_sets(learner, dict(prog.params), sets)
run(prog, ps.slice(0, 2), decisions=False)
best = float("inf")
for _ in range(repeat):
    t0 = time.process_time()
    run(prog, ps, decisions=False)
    best = min(best, time.process_time() - t0)
out = {"ns": best / (prog.rewards * sets) * 1e9}
if variant == "kernel":
    mod = S if learner == "stepwise" else W
    passes = ("decide", "learn") if learner == "stepwise" else ("decide", "learn", "memory3")
    tot = {"instructions": 0.0, "divisions": 0.0, "load_bytes": 0.0, "store_bytes": 0.0}
    for name in passes:  # each pass's vectorised loop (its block with most vector registers)
        asm = "\n".join(getattr(mod, name).inspect_asm().values())
        blocks = re.split(r"\n(?=\.LBB\d+_\d+:)", asm)
        body = max(blocks, key=lambda b: len(re.findall(r"ymm|zmm", b)))
        ins = [ln.strip() for ln in body.splitlines()[1:]
               if ln.strip() and not ln.strip().startswith(".")]
        width = 8 if "zmm" in body else 4
        mem_ops = [i for i in ins if "(" in i and re.search(r"[yz]mm", i)]
        stores = [i for i in mem_ops if re.match(r"vmov\w*\s+%[yz]mm\d+, ", i)]
        tot["instructions"] += len(ins) / width
        tot["divisions"] += sum(i.startswith("vdiv") for i in ins) * 1.0
        tot["load_bytes"] += (len(mem_ops) - len(stores)) * 8.0
        tot["store_bytes"] += len(stores) * 8.0
    out |= {"width": width, **tot}
    @numba.njit
    def libm(x, o):
        for j in range(x.shape[0]):
            o[j] = math.exp(x[j])
    @numba.njit
    def ours(x, o):
        for j in range(x.shape[0]):
            o[j] = S.vexp(x[j])
    x = -np.random.default_rng(0).random(8192) * 20
    o = np.empty_like(x)
    for name, f in (("libm_exp", lambda: libm(x, o)), ("vexp", lambda: ours(x, o)),
                    ("numpy_exp", lambda: np.exp(x, out=o))):
        f()
        t0 = time.process_time()
        for _ in range(2000):
            f()
        out[name] = (time.process_time() - t0) / 2000 / x.shape[0] * 1e9
print(json.dumps(out))
'''


def child(variant: str, learner: str, turns: int, sets: int, repeat: int) -> dict[str, float]:
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache)
        script = Path(cache) / "variant.py"  # a file, so that numba can cache its loops
        script.write_text(_CHILD)
        proc = subprocess.run([sys.executable, str(script), str(Path(__file__).parent),
                               variant, learner, str(turns), str(sets), str(repeat)],
                              capture_output=True, text=True, env=env)
    if proc.returncode:
        raise SystemExit(f"{variant} {learner}: {proc.stderr.strip().splitlines()[-1]}")
    got: dict[str, float] = json.loads(proc.stdout.strip().splitlines()[-1])
    return got


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--turns", type=int, default=200)
    ap.add_argument("--sets", type=int, default=10_000)
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()
    print(f"## Sweep kernel profile ({args.turns}-turn recording, P = {args.sets:,}, CPU ns "
          f"per step, best of {args.repeat})\n")
    for learner in ("stepwise", "switching"):
        got = {v: child(v, learner, args.turns, args.sets, args.repeat) for v in VARIANTS}
        k = got["kernel"]
        print(f"### {learner}\n")
        print("| variant | ns/step | difference |")
        print("|---|---:|---|")
        prev = None
        for v in VARIANTS:
            ns = got[v]["ns"]
            diff = "" if prev is None else f"{prev - ns:+.1f} ns"
            print(f"| {v} | {ns:.1f} | {diff} |")
            prev = ns
        print(f"\nVectorised loops of a turn's passes ({k['width']:.0f} sets per instruction): "
              f"{k['instructions']:.0f} instructions, {k['divisions']:.2f} divisions, "
              f"{k['load_bytes']:.0f} B loaded and {k['store_bytes']:.0f} B stored per set. "
              f"exp per call: libm {k['libm_exp']:.2f} ns, vexp {k['vexp']:.2f} ns, numpy "
              f"{k['numpy_exp']:.2f} ns.\n")


if __name__ == "__main__":
    main()
