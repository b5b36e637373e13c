"""Benchmark of dalog.analysis: every analysis table of many sessions vs a bare scan.

Simulates ``--sessions`` sessions (default 1,000) of ``--turns`` turns (default 200) with
:func:`dalog.replication.simulate.simulate` (the five built-in personas in turn, both learners in
turn; ``--source synthetic``, or when the simulator cannot be imported, a hand-made
stepwise-like generator), writes them as a session dataset (``dalog export --dataset``
layout: chunks of 32 sessions, one parquet file per stored table and chunk), then times

* baseline: ``pl.scan_parquet(f).collect()`` of every parquet file (all columns);
* analysis: :func:`dalog.analysis.all_tables` over ``dalog.load`` of the dataset
  (turns, Table I, durations, Table II, curves, criterion, Fig. 3 walk, stages,
  tightening), collected into memory,

best of ``--repeat`` runs each, interleaved in the same run, and prints a markdown table with
the ratio (target <= 3x) and the time of each analysis table.

Run: ``.venv/bin/python benchmarks/bench_analysis.py [--sessions N] [--turns T]
[--repeat R] [--cache DIR] [--quick]``. ``--cache`` keeps the dataset (re-used when it
exists), since simulating 1,000 sessions takes about a minute per core.
"""

from __future__ import annotations

import argparse
import math
import os
import random
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import msgspec
import polars as pl
from _timing import best

import dalog
from dalog import analysis as an
from dalog import events as ev
from dalog.tables.dataset import CHUNK_FILES, FORMAT, MARKER, STORED, VERSION
from dalog.tables.export import TableBuilder
from dalog.world import default_world

PERSONAS = ("yes-only", "no-from-start", "staged", "tightening", "patient")
LEARNERS = ("stepwise", "switching")
ACTIONS = {"memory": ("consistent", "inconsistent"), "motion": ("nod", "shake", "none"),
           "speech": ("nee", "none")}


def _softmax(q: list[float], tau: float = 0.16) -> list[float]:
    m = max(q)
    e = [math.exp((x - m) / tau) for x in q]
    return [x / sum(e) for x in e]


def synthetic(i: int, turns: int) -> list[tuple[ev.Event, int]]:
    """A stepwise-like session written by hand (the fallback without dalog.replication.simulate):
    every event kind, eq. (1)/(2) on the chosen states, splits of ka under No-utterances."""
    rnd = random.Random(i)
    world = default_world()
    pairs = [f"{o}_{w}" for o in world.objects for w in world.words]
    q: dict[str, dict[str, list[float]]] = {
        "memory": {p: [0.0, 0.0] for p in pairs},
        "motion": {p: [0.0, 0.0, 0.0] for p in world.particles},
        "speech": {p: [0.0, 0.0] for p in world.particles}}
    split: dict[str, set[str]] = {"motion": set(), "speech": set()}
    out: list[tuple[ev.Event, int]] = []
    clock = 1_600_000_000 * 10**9 + i * 10**12

    def add(e: ev.Event) -> None:
        out.append((e, clock))

    add(ev.SessionStart(rng="dalog.rng.v2",
        seq=0, turn=0, learner="stepwise", params={"alpha": 0.1, "tau": 0.16},
                        seed=i, world=world, participant=f"syn{i:05d}", dalog_version="bench"))
    no_ratio = rnd.choice([0.0, 0.2, 0.5])
    for t in range(1, turns + 1):
        clock += 5 * 10**9
        obj = rnd.choice(world.objects)
        particle = rnd.choice(world.particles)
        no = rnd.random() < (no_ratio if t > turns // 3 else 0.0)
        word = rnd.choice([w for w in world.words
                           if (w in (obj, "tasty")) != no])
        label = "no" if no else "yes"
        add(ev.Perception(seq=len(out), turn=t, object=obj, source="simulated"))
        add(ev.Utterance(seq=len(out), turn=t, text=f"{word} da {particle}", word=word,
                         particle=particle, label=label))  # type: ignore[arg-type]
        blocks, chosen = {}, {}
        belief = label if rnd.random() < 0.8 else ("yes" if no else "no")
        for b, acts in ACTIONS.items():
            s = (f"{obj}_{word}" if b == "memory" else
                 f"{particle}_{belief}" if particle in split[b] else particle)
            p = _softmax(q[b][s])
            u = rnd.random()
            j = next((k for k, c in enumerate(itertools_acc(p)) if u < c), len(p) - 1)
            chosen[b] = (s, j, p[j])
            blocks[b] = ev.BlockChoice(state=s, action=acts[j],
                                       probabilities=dict(zip(acts, p, strict=True)), draw=u)
        motion, speech = blocks["motion"].action, blocks["speech"].action
        add(ev.Decision(seq=len(out), turn=t, object=obj, word=word, particle=particle,
                        blocks=blocks, motion=motion, speech=speech, belief=belief))  # type: ignore[arg-type]
        good = (motion == "shake") if no else (motion == "nod")
        r = 1 if good or rnd.random() < 0.1 else -1
        add(ev.Reward(seq=len(out), turn=t, value=r, judged_turn=t, latency_s=0.8))  # type: ignore[arg-type]
        for b in ACTIONS:
            s, j, prob = chosen[b]
            q[b][s][j] += 0.1 * (r - q[b][s][j])
            if b != "memory" and r < 0 and prob > 0.8 and "_" not in s:
                split[b].add(s)
                for c in ("yes", "no"):
                    q[b][f"{s}_{c}"] = list(q[b][s])
                add(ev.StateSplit(seq=len(out), turn=t, block=b, parent=s,
                                  children=(f"{s}_yes", f"{s}_no"), action=ACTIONS[b][j],
                                  probability=prob))
        for b, acts in ACTIONS.items():
            add(ev.QSnapshot(seq=len(out), turn=t, block=b, states={
                s: {a: ev.ActionValue(q=v, p=p) for a, v, p in
                    zip(acts, row, _softmax(row), strict=True)}
                for s, row in q[b].items()}))
    add(ev.SessionEnd(seq=len(out), turn=turns, reason="completed", turns=turns))
    return out


def itertools_acc(p: list[float]) -> list[float]:
    acc, out = 0.0, []
    for x in p:
        acc += x
        out.append(acc)
    return out


def _chunk(args: tuple[int, int, int, str]) -> dict[str, bytes]:
    """One chunk of a dataset (its stored tables as parquet bytes), like an export's."""
    import io

    start, stop, turns, source = args
    build = TableBuilder()
    for i in range(start, stop):
        if source == "simulate":
            from dalog.replication.simulate import simulate

            persona = PERSONAS[i % len(PERSONAS)]
            learner = LEARNERS[(i // len(PERSONAS)) % 2]
            stream = simulate(persona, learner, seed=i, turns=turns,
                              participant=f"sim{i:05d}")
        else:
            stream = synthetic(i, turns)
        build.add(stream, file=f"s{i:05d}.mcap")
    out = {}
    for name, df in build.frames(STORED).items():
        buf = io.BytesIO()
        df.write_parquet(buf)
        out[name] = buf.getvalue()
    return out


def simulator_available() -> bool:
    try:
        import dalog.replication.simulate  # noqa: F401
    except ImportError:
        return False
    return True


def export(out: Path, sessions: int, turns: int, source: str) -> None:
    """Generate ``sessions`` sessions as a dataset in ``out`` (chunks of 32, as an export)."""
    step = CHUNK_FILES
    jobs = [(a, min(a + step, sessions), turns, source) for a in range(0, sessions, step)]
    part = out / "parts" / "000001"
    with ProcessPoolExecutor(max_workers=os.cpu_count()) as pool:
        for i, chunk in enumerate(pool.map(_chunk, jobs)):
            for name, data in chunk.items():
                (part / name).mkdir(parents=True, exist_ok=True)
                (part / name / f"{i:06d}.parquet").write_bytes(data)
    (out / MARKER).write_bytes(msgspec.json.encode({"format": FORMAT, "version": VERSION}))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sessions", type=int, default=1000)
    ap.add_argument("--turns", type=int, default=200)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--source", choices=("auto", "simulate", "synthetic"), default="auto",
                    help="dalog.replication.simulate, or the hand-made generator (auto: "
                         "simulate if "
                         "importable)")
    ap.add_argument("--cache", type=Path, default=None,
                    help="keep the exported parquet here (re-used if present)")
    ap.add_argument("--quick", action="store_true", help="100 sessions, 1 run")
    args = ap.parse_args()
    if args.quick:
        args.sessions, args.repeat = 100, 1

    tmp = None
    if args.cache is None:
        tmp = tempfile.TemporaryDirectory()
        folder = Path(tmp.name)
    else:
        folder = args.cache
    source = args.source
    if source == "auto":
        source = "simulate" if simulator_available() else "synthetic"
    t0 = time.perf_counter()
    if not (folder / MARKER).exists():
        export(folder, args.sessions, args.turns, source)
    gen_s = time.perf_counter() - t0
    files = sorted(folder.rglob("*.parquet"))

    def scan() -> None:
        for f in files:
            pl.scan_parquet(f).collect()

    def lazy_tables() -> dict[str, pl.LazyFrame]:
        return dict(dalog.load(folder))

    def analyse() -> dict[str, pl.DataFrame]:
        return an.all_tables(lazy_tables())

    # Interleaved (scan, analysis, scan, ...) so that load from elsewhere hits both alike.
    scan_times, all_times = [], []
    for _ in range(args.repeat):
        scan_times.append(best(scan, 1))
        all_times.append(best(analyse, 1))
    scan_s, all_s = min(scan_times), min(all_times)
    result = analyse()
    prepared = an.with_turns(lazy_tables())
    parts = {
        "turns": lambda: an.turns(lazy_tables()),
        "utterances (Table I)": lambda: an.utterance_table(prepared),
        "durations": lambda: an.durations(prepared),
        "outcomes (Table II)": lambda: an.outcome_table(prepared),
        "curves": lambda: an.curves(prepared),
        "turns to criterion": lambda: an.turns_to_criterion(prepared),
        "walk (Fig. 3)": lambda: an.yes_no_walk(prepared),
        "stages": lambda: an.stages(prepared),
        "tightening": lambda: an.tightening(prepared),
    }
    n_sessions = result["utterances"].height
    q_rows = dalog.load(folder).q_values.select(pl.len()).collect().item()
    size = sum(f.stat().st_size for f in files)
    print(f"{n_sessions} sessions x {args.turns} turns; {q_rows:,} q_values rows; "
          f"{size / 1e6:.1f} MB of parquet in {len(files)} files "
          f"(sessions from {source}; generate + export: {gen_s:.1f} s); polars {pl.__version__}, "
          f"{os.cpu_count()} cores; best of {args.repeat}\n")
    print("| measure | seconds | x scan |")
    print("|---|---:|---:|")
    print(f"| scan every parquet file (baseline) | {scan_s:.3f} | 1.00 |")
    print(f"| **all analysis tables** | **{all_s:.3f}** | **{all_s / scan_s:.2f}** |")
    for name, fn in parts.items():
        s = best(fn, args.repeat)
        print(f"| {name} | {s:.3f} | {s / scan_s:.2f} |")
    print(f"\ntarget <= 3x: {'met' if all_s <= 3 * scan_s else 'NOT met'}")
    if tmp is not None:
        tmp.cleanup()


if __name__ == "__main__":
    main()
