"""The paper's learners as pure reducers, and their registry.

>>> from dalog.learners import get, make_start
>>> learner = get("stepwise")
>>> state = learner.init(make_start("stepwise", None, seed=1, world=None, participant="p1"))

``get(name)`` returns the learner, ``names()`` the registered names. ``make_start`` builds
the SessionStart event of a session (seq 0, turn 0, every parameter spelled out).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, Final

import dalog
from dalog.errors import ParameterError
from dalog.events import MAX_SAFE_INT, SessionStart, World
from dalog.learners import rng
from dalog.learners.base import Learner as Learner
from dalog.learners.params import CommonParams as CommonParams
from dalog.learners.params import StepwiseParams as StepwiseParams
from dalog.learners.params import SwitchingParams as SwitchingParams
from dalog.learners.params import params_from_mapping as params_from_mapping
from dalog.learners.params import params_of as params_of
from dalog.learners.params import parse_set as parse_set
from dalog.learners.params import to_dict as to_dict
from dalog.learners.stepwise import STEPWISE as STEPWISE
from dalog.learners.stepwise import Stepwise as Stepwise
from dalog.learners.stepwise import StepwiseState as StepwiseState
from dalog.learners.switching import SWITCHING as SWITCHING
from dalog.learners.switching import Switching as Switching
from dalog.learners.switching import SwitchingState as SwitchingState
from dalog.world import default_world

_REGISTRY: Final[dict[str, Learner[Any]]] = {
    SWITCHING.name: SWITCHING,
    STEPWISE.name: STEPWISE,
}


def names() -> tuple[str, ...]:
    """Names of the registered learners."""
    return tuple(_REGISTRY)


def get(name: str) -> Learner[Any]:
    """The learner registered as ``name``; ParameterError listing the valid names."""
    try:
        return _REGISTRY[name]
    except KeyError:
        raise ParameterError(
            f"unknown learner '{name}': valid learners are {', '.join(_REGISTRY)}"
        ) from None


def check_seed(seed: object, what: str = "seed") -> int:
    """``seed`` if it is an integer in [0, 2**53), else a ParameterError saying why.

    2**53 is where JSON readers in JavaScript (Foxglove) start to round integers, so a
    larger seed would be shown as another number than the one that reproduces the session.
    """
    if not isinstance(seed, int) or isinstance(seed, bool) or not 0 <= seed <= MAX_SAFE_INT:
        raise ParameterError(
            f"{what} = {seed!r} is out of range: allowed integers in [0, 2**53) (JSON readers "
            "such as Foxglove round larger integers)")
    return seed


def make_start(learner: str, params: CommonParams | Mapping[str, object] | None, seed: int,
               world: World | None, participant: str, **kw: Any) -> SessionStart:
    """The SessionStart of a session: seq 0, turn 0, every parameter of ``learner``.

    ``params``: a params Struct of that learner, a mapping of overrides (str values are
    converted), or None for the defaults. ``world``: None for the default world. ``kw``:
    the other SessionStart fields (experiment, operator, lexicon, metadata).
    """
    ptype = get(learner).params_type
    if params is None:
        p: CommonParams = ptype()
    elif isinstance(params, CommonParams):
        if type(params) is not ptype:
            raise ParameterError(
                f"parameters {type(params).__name__} are not those of learner '{learner}' "
                f"({ptype.__name__})")
        p = params
    else:
        p = params_of(ptype, params)
    check_seed(seed)
    kw.setdefault("rng", rng.DEFAULT)
    return SessionStart(
        seq=0, turn=0, learner=learner, params=p.to_dict(), seed=seed,
        world=default_world() if world is None else world, participant=participant,
        dalog_version=dalog.__version__, **kw)


__all__ = [
    # the registry (defined here)
    "check_seed",
    "get",
    "make_start",
    "names",
    # what every learner is (base)
    "Learner",
    # Typed, frozen, validated parameters of the learners (params)
    "CommonParams",
    "StepwiseParams",
    "SwitchingParams",
    "params_from_mapping",
    "params_of",
    "parse_set",
    "to_dict",
    # Learner 2, ``stepwise`` (stepwise)
    "STEPWISE",
    "Stepwise",
    "StepwiseState",
    # Learner 1, ``switching`` (switching)
    "SWITCHING",
    "Switching",
    "SwitchingState",
]
