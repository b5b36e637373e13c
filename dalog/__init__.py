"""dalog: experiment logger and analyser for robots learning dialogue acts from people.

``dalog.Session`` records a live session (see :mod:`dalog.record.session`); ``dalog.load`` gives
the tables of many sessions as polars LazyFrames (see :mod:`dalog.tables.load`). Both are
imported lazily so that ``import dalog`` stays light.

The modules of dalog 0.1 that sat at the root of the package moved into the packages of
the flow of the data (docs/ARCHITECTURE.md). They were never documented as import paths,
but a script may use one: for this release the old path still imports, as a module that
forwards every name to the new one, with a DeprecationWarning naming it
(:data:`MOVED`); the next release drops them.
"""

from __future__ import annotations

import importlib
import importlib.abc
import importlib.machinery
import sys
import types
import warnings
from collections.abc import Sequence
from importlib.metadata import PackageNotFoundError, version
from typing import TYPE_CHECKING, Any, Final

try:
    __version__ = version("dalog")
except PackageNotFoundError:  # running from a source tree that was never installed
    __version__ = "0.0.0+unknown"

if TYPE_CHECKING:
    from dalog.record.session import Session
    from dalog.tables.load import load

__all__ = ["Session", "__version__", "load"]


def __getattr__(name: str) -> Any:
    if name == "Session":
        from dalog.record.session import Session

        return Session
    if name == "load":
        from dalog.tables.load import load

        return load
    raise AttributeError(f"module 'dalog' has no attribute {name!r}")


#: Old module path (dalog 0.1) -> where its code is now.
MOVED: Final[dict[str, str]] = {
    "dalog.claims": "dalog.replication.claims",
    "dalog.cluster": "dalog.run.cluster",
    "dalog.codec": "dalog.events.codec",
    "dalog.compare": "dalog.reduce.compare",
    "dalog.data": "dalog.tables.load",
    "dalog.dataset": "dalog.tables.dataset",
    "dalog.dataset_chunks": "dalog.tables.dataset_chunks",
    "dalog.drivers": "dalog.record.drivers",
    "dalog.drivers.jsonl": "dalog.record.drivers.jsonl",
    "dalog.drivers.terminal": "dalog.record.drivers.terminal",
    "dalog.export": "dalog.tables.export",
    "dalog.fit": "dalog.replication.fit",
    "dalog.foxglove": "dalog.record.foxglove",
    "dalog.fsio": "dalog.run.fsio",
    "dalog.info": "dalog.present.info",
    "dalog.lexicon": "dalog.world.lexicon",
    "dalog.open_turn": "dalog.record.open_turn",
    "dalog.parallel": "dalog.run.parallel",
    "dalog.progress": "dalog.run.progress",
    "dalog.protocol": "dalog.world.protocol",
    "dalog.recording": "dalog.present.info",
    "dalog.render": "dalog.present.render",
    "dalog.replicate": "dalog.replication.replicate",
    "dalog.replicate_from": "dalog.replication.from_dataset",
    "dalog.replicate_report": "dalog.replication.replicate",
    "dalog.rng": "dalog.learners.rng",
    "dalog.schemas_io": "dalog.events.schemas",
    "dalog.session": "dalog.record.session",
    "dalog.session_core": "dalog.record.core",
    "dalog.signals": "dalog.run.signals",
    "dalog.simulate": "dalog.replication.simulate",
    "dalog.simulation_files": "dalog.replication.simulation_files",
    "dalog.stats": "dalog.analysis.stats",
    "dalog.sweep": "dalog.replay.sweep",
    "dalog.sweep_output": "dalog.replay._sweep_output",
    "dalog.table_files": "dalog.tables.files",
    "dalog.table_kinds": "dalog.tables",
    "dalog.tables_of": "dalog.tables.kinds",
    "dalog.tasks": "dalog.tables.tasks",
    "dalog.upcast": "dalog.events.upcast",
    "dalog.validate_stream": "dalog.reduce.check",
}


class _Forward(types.ModuleType):
    """An old module path: every attribute is the new module's."""

    def __getattr__(self, name: str) -> Any:
        return getattr(importlib.import_module(self.__dict__["_target"]), name)

    def __dir__(self) -> list[str]:
        return dir(importlib.import_module(self.__dict__["_target"]))


class _MovedLoader(importlib.abc.Loader):
    def create_module(self, spec: importlib.machinery.ModuleSpec) -> types.ModuleType:
        module = _Forward(spec.name)
        module.__dict__["_target"] = MOVED[spec.name]
        return module

    def exec_module(self, module: types.ModuleType) -> None:
        target = importlib.import_module(MOVED[module.__name__])
        if hasattr(target, "__path__"):
            module.__path__ = []  # a moved package: its old submodules resolve here too
        warnings.warn(f"{module.__name__} moved to {target.__name__}; import it from there "
                      "(the old path goes in the next release)", DeprecationWarning,
                      stacklevel=2)


class _MovedFinder(importlib.abc.MetaPathFinder):
    def find_spec(self, fullname: str, path: Sequence[str] | None,
                  target: types.ModuleType | None = None
                  ) -> importlib.machinery.ModuleSpec | None:
        if fullname not in MOVED:
            return None
        return importlib.machinery.ModuleSpec(fullname, _MovedLoader())


# first: ``dalog.data`` would otherwise be found as the namespace package of the data folder
if not any(isinstance(f, _MovedFinder) for f in sys.meta_path):
    sys.meta_path.insert(0, _MovedFinder())
