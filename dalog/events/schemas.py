"""Write and check ``schemas/``: one JSON Schema file per event type, from the Structs."""

from __future__ import annotations

from pathlib import Path

import msgspec

from dalog import events as ev
from dalog.events.codec import SchemaDriftError, schema_bytes, schema_filename
from dalog.events.side import DALOG_SIDE_TYPES

SCHEMA_GLOB = "dalog.*.schema.json"


def expected_schema_files() -> dict[str, bytes]:
    """Every file ``schemas/`` must hold, by name: the events' and dalog's side streams'
    (:mod:`dalog.events.side`)."""
    types: tuple[type[msgspec.Struct], ...] = (*ev.EVENT_TYPES, *DALOG_SIDE_TYPES)
    return {schema_filename(t): schema_bytes(t) for t in types}


def default_schema_dir() -> Path:
    """``schemas/`` at the top of the source tree this package lives in."""
    return Path(__file__).resolve().parents[2] / "schemas"


def drift(directory: Path) -> list[str]:
    """What differs between ``directory`` and the Structs, one line each (empty: none)."""
    expected = expected_schema_files()
    problems = []
    for name, data in expected.items():
        path = directory / name
        if not path.exists():
            problems.append(f"{path}: missing")
        elif path.read_bytes() != data:
            problems.append(f"{path}: out of date")
    for path in sorted(directory.glob(SCHEMA_GLOB)):
        if path.name not in expected:
            problems.append(f"{path}: no event type has this schema any more")
    return problems


def check(directory: Path) -> None:
    """Raise :class:`SchemaDriftError` naming the first problem when ``directory`` drifted."""
    problems = drift(directory)
    if problems:
        more = f" (and {len(problems) - 1} more)" if len(problems) > 1 else ""
        raise SchemaDriftError(
            f"{problems[0]}{more}; run 'dalog schemas --write' to regenerate")


def write(directory: Path) -> list[Path]:
    """Regenerate every schema file in ``directory`` and remove stale ones."""
    directory.mkdir(parents=True, exist_ok=True)
    expected = expected_schema_files()
    for path in directory.glob(SCHEMA_GLOB):
        if path.name not in expected:
            path.unlink()
    written = []
    for name, data in expected.items():
        path = directory / name
        if not path.exists() or path.read_bytes() != data:
            path.write_bytes(data)
        written.append(path)
    return written
