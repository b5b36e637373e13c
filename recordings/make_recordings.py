"""Regenerate the example recordings in this folder: one per persona and learner.

Usage: ``make recordings`` (or ``.venv/bin/python recordings/make_recordings.py``).

Every file is a *simulated* session (``dalog simulate``): a built-in teacher persona
(after the paper's participant groups) with the switching or the stepwise learner, with
the default parameters and a fixed seed, so the files are byte-for-byte reproducible. They
are not human data. Old ``*.mcap`` files here are removed first.
"""

from __future__ import annotations

from pathlib import Path

from dalog.learners import names as learner_names
from dalog.replication.simulation_files import simulate_files
from dalog.teachers import example_personas

HERE = Path(__file__).resolve().parent
SEED = 1


def main() -> None:
    for old in HERE.glob("*.mcap"):
        old.unlink()
    for persona in example_personas():
        for learner in learner_names():
            out = HERE / f"{persona}-{learner}.mcap"
            simulate_files(out, persona=persona, learner=learner, turns=None, seed=SEED,
                           runs=None, params=[], persona_overrides=[], overwrite=True)
            print(f"{out.relative_to(HERE.parent)}  {out.stat().st_size / 1024:.0f} KiB")


if __name__ == "__main__":
    main()
