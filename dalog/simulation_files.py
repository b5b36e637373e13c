"""Simulated sessions written as bulk recordings (the file side of :mod:`dalog.simulate`).

Everything is validated before the first file is written (learner parameters, persona
fields, outputs), so bad input writes nothing. ``--runs N`` writes
``<persona>-<learner>-s<seed>.mcap`` for seeds ``seed .. seed+N-1`` into a directory.
"""

from __future__ import annotations

import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import msgspec

from dalog.errors import OutputExistsError, ParameterError
from dalog.learners import params_from_mapping, parse_set
from dalog.simulate import simulate
from dalog.teachers import load_persona


def parse_persona_overrides(items: Sequence[str]) -> dict[str, Any]:
    """``NAME=VALUE`` items; a VALUE that is JSON (``150``, ``0.1``, ``[4, 6]``) is decoded."""
    out: dict[str, Any] = {}
    for name, raw in parse_set(items).items():
        try:
            out[name] = msgspec.json.decode(raw)
        except msgspec.DecodeError:
            out[name] = raw
    return out


def run_file_name(persona: str, learner: str, seed: int) -> str:
    return f"{Path(persona).stem}-{learner}-s{seed}.mcap"


def simulate_files(
    out: str | Path, *, persona: str, learner: str, turns: int | None, seed: int,
    runs: int | None, params: Sequence[str], persona_overrides: Sequence[str],
    overwrite: bool = False, progress: bool = False,
) -> list[Path]:
    """Simulate one session into ``out``, or ``runs`` sessions into the directory ``out``."""
    from dalog.mcap import write_recording

    overrides = parse_persona_overrides(persona_overrides)
    per = load_persona(persona, overrides or None)  # validates the persona and overrides
    learner_params = params_from_mapping(learner, parse_set(params))
    out_p = Path(out)
    if runs is None:
        targets = [(seed, out_p)]
    else:
        if out_p.exists() and not out_p.is_dir():
            raise OutputExistsError(f"{out_p}: exists and is not a directory (--runs writes "
                                    "a directory)")
        targets = [(s, out_p / run_file_name(persona, learner, s))
                   for s in range(seed, seed + runs)]
    if not overwrite:
        taken = next((p for _, p in targets if p.exists()), None)
        if taken is not None:
            raise OutputExistsError(f"{taken}: already exists (use --force to overwrite)")
    if turns is not None and turns < 1:
        raise ParameterError(f"--turns must be at least 1, not {turns}")
    if runs is not None:
        out_p.mkdir(parents=True, exist_ok=True)
    written: list[Path] = []
    bar = _progress(len(targets)) if progress else None
    try:
        for s, path in targets:
            stream = simulate(per, learner, params=learner_params, seed=s, turns=turns)
            write_recording(path, stream, mode="bulk", overwrite=overwrite)
            written.append(path)
            if bar is not None:
                bar[0].advance(bar[1])
    finally:
        if bar is not None:
            bar[0].stop()
    return written


def _progress(total: int) -> Any:
    from rich.console import Console
    from rich.progress import Progress

    p = Progress(console=Console(stderr=True), transient=not sys.stderr.isatty())
    p.start()
    return p, p.add_task("simulating", total=total)
