"""What a learner's batch kernel module provides (one module per learner)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from dalog.learners.batch.params import ParamSets
from dalog.learners.batch.program import Program, ReadChoices
from dalog.learners.batch.result import BatchResult

F64 = npt.NDArray[np.float64]

#: ``run(program, params, draws, threshold, history, decisions)``: draws of shape
#: ``(D, len(draw_blocks), 1 or P)``.
Runner = Callable[[Program, ParamSets, F64, float, bool, bool], BatchResult]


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
