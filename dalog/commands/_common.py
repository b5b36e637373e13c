"""Option types shared by several commands."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

FilesArg = Annotated[
    list[Path], typer.Argument(help="Recordings (.mcap).", show_default=False)]
ForceOpt = Annotated[bool, typer.Option("--force", help="Overwrite existing output.")]
