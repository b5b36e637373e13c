"""dalog: experiment logger and analyser for robots learning dialogue acts from people.

``dalog.Session`` records a live session (see :mod:`dalog.session`); ``dalog.load`` gives
the tables of many sessions as polars LazyFrames (see :mod:`dalog.data`). Both are
imported lazily so that ``import dalog`` stays light.
"""

from __future__ import annotations

from importlib.metadata import PackageNotFoundError, version
from typing import TYPE_CHECKING, Any

try:
    __version__ = version("dalog")
except PackageNotFoundError:  # running from a source tree that was never installed
    __version__ = "0.0.0+unknown"

if TYPE_CHECKING:
    from dalog.data import load
    from dalog.session import Session

__all__ = ["Session", "__version__", "load"]


def __getattr__(name: str) -> Any:
    if name == "Session":
        from dalog.session import Session

        return Session
    if name == "load":
        from dalog.data import load

        return load
    raise AttributeError(f"module 'dalog' has no attribute {name!r}")
