"""``dalog schemas``: list, write or check the JSON Schemas of the event types."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console

console = Console()


def register(app: typer.Typer) -> None:
    app.command()(schemas)


def schemas(
    write: Annotated[bool, typer.Option("--write", help="Regenerate schemas/.")] = False,
    check: Annotated[bool, typer.Option("--check",
                                        help="Fail when schemas/ is out of date.")] = False,
    directory: Annotated[Path | None, typer.Option(
        "--dir", help="Schema directory (default: the source tree's schemas/).")] = None,
) -> None:
    """List, write (--write) or check (--check) the JSON Schemas of every event type.

    Example: [bold]dalog schemas --check[/bold]
    """
    from dalog.events import schemas as schemas_io
    from dalog.events.schemas import expected_schema_files

    d = directory or schemas_io.default_schema_dir()
    if write:
        for p in schemas_io.write(d):
            console.print(str(p))
    elif check:
        schemas_io.check(d)
        console.print(f"{d}: up to date ({len(expected_schema_files())} schemas)")
    else:
        for name in expected_schema_files():
            console.print(name)
