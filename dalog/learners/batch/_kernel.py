"""What a learner's batch kernel module provides (one module per learner)."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

from dalog.learners.batch._program import Program, ReadChoices
from dalog.learners.batch._result import BatchResult
from dalog.learners.batch.params import ParamSets

#: ``run(program, params, seeds, threshold, history, decisions)``: ``seeds`` one seed
#: shared by every set, or one per set (see :func:`.program.segments`).
Runner = Callable[[Program, ParamSets, Sequence[int], float, bool, bool], BatchResult]


@dataclass(frozen=True)
class Kernel:
    """A learner's batch form: which blocks draw, diverge, split and have a criterion
    (in the scalar learner's orders), how its recorded choices are read, and its run."""

    learner: str
    draw_blocks: tuple[str, ...]
    divergence_blocks: tuple[str, ...]
    split_blocks: tuple[str, ...]
    criterion_blocks: tuple[str, ...]
    read_choices: ReadChoices
    run: Runner
