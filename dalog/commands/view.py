"""``dalog view``: show recordings in the rerun viewer (saved, served or spawned).

Registered on the core CLI with ``from dalog.commands import view; view.register(app)``.
rerun is imported only when the command runs, so ``dalog --help`` stays fast.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path
from typing import Annotated

import typer

from dalog.errors import DalogError


def _wait_for_ctrl_c() -> None:
    try:
        while True:
            time.sleep(3600)
    except KeyboardInterrupt:
        sys.stderr.write("dalog: stopped serving\n")


def register(app: typer.Typer) -> None:
    """Add ``dalog view`` to ``app``."""

    @app.command("view")
    def view(
        files: Annotated[list[Path], typer.Argument(
            help="Recordings (.mcap); each becomes one rerun recording.", show_default=False)],
        save: Annotated[Path | None, typer.Option(
            "--save", help="Write an .rrd (blueprint inside) instead of opening a viewer.",
            show_default=False)] = None,
        serve: Annotated[bool, typer.Option(
            "--serve", help="Serve over gRPC until Ctrl-C; prints the command to open it."
        )] = False,
        web: Annotated[bool, typer.Option(
            "--web", help="Serve the web viewer on localhost until Ctrl-C; prints its address."
        )] = False,
        grpc_port: Annotated[int, typer.Option(
            "--grpc-port", help="Port of the gRPC server (--serve, --web).")] = 9876,
        web_port: Annotated[int, typer.Option(
            "--web-port", help="Port of the web viewer (--web).")] = 9090,
        force: Annotated[bool, typer.Option(
            "--force", help="Overwrite an existing --save file.")] = False,
    ) -> None:
        """Show recordings on a rerun timeline: probabilities, Yes-No counts, memory, Q, log.

        Example: [bold]dalog view S1.mcap S1-replay.mcap --save S1.rrd[/bold]
        (then [bold]rerun S1.rrd[/bold] where there is a display).

        With no option the native viewer opens when a display is available (DISPLAY or
        WAYLAND_DISPLAY); otherwise the command says what to do instead. [bold]--serve[/bold]
        and [bold]--web[/bold] keep running until Ctrl-C; nothing else ever waits.
        """
        from dalog import view as v

        if save is not None and (serve or web):
            raise DalogError("--save cannot be combined with --serve or --web")
        if save is None and not serve and not web and not v.has_display():
            raise DalogError(
                "no display here (DISPLAY/WAYLAND_DISPLAY unset): use --save OUT.rrd and open "
                "it with 'rerun OUT.rrd' elsewhere, --web to serve the web viewer, or --serve")
        if save is not None and save.exists() and not force:
            from dalog.errors import OutputExistsError

            raise OutputExistsError(f"{save}: exists (use --force to overwrite it)")
        sessions = [v.read_session(f) for f in files]
        if save is not None:
            out = v.save(sessions, save, overwrite=force, inputs=files)
            turns = ", ".join(f"{s.file}" for s in sessions)
            sys.stdout.write(f"{out}: {len(sessions)} recording(s) ({turns}); "
                             f"open it with: rerun {out}\n")
            return
        if serve or web:
            served = v.serve(sessions, grpc_port=grpc_port, web=web, web_port=web_port)
            if served.web_url:
                sys.stdout.write(f"web viewer: {served.web_url}\n")
            sys.stdout.write(f"open it with: {served.open_command}\n"
                             "serving until Ctrl-C\n")
            sys.stdout.flush()
            _wait_for_ctrl_c()
            return
        v.spawn(sessions)
        sys.stdout.write(f"sent {len(sessions)} recording(s) to the viewer\n")
