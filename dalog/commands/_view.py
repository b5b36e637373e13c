"""``dalog view``: show recordings in the rerun viewer (saved, served or spawned).

Registered on the core CLI with ``from dalog.commands import _view; _view.register(app)``.
rerun is imported only when the command runs, so ``dalog --help`` stays fast.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Annotated

import typer

from dalog.commands._common import LenientOpt
from dalog.errors import DalogError, ParameterError
from dalog.run import signals


def _wait_for_ctrl_c() -> None:
    try:
        signals.idle()
    except KeyboardInterrupt:
        sys.stderr.write("dalog: stopped serving\n")


def _is_folder(save: Path, raw: str) -> bool:
    return raw.endswith(("/", "\\")) or save.is_dir()


def register(app: typer.Typer) -> None:
    """Add ``dalog view`` to ``app``."""
    app.command(name="view")(view)


def view(
    files: Annotated[list[Path], typer.Argument(
        help="Recordings (.mcap); each becomes one rerun recording.", show_default=False)],
    save: Annotated[str | None, typer.Option(
        "--save", help="Write OUT.rrd (one recording, blueprint inside), or DIR/ (one "
        ".rrd per recording) instead of opening a viewer.", show_default=False)] = None,
    compare: Annotated[Path | None, typer.Option(
        "--compare", help="Overlay this recording (e.g. a replay) on the one FILE, in "
        "one rerun recording: its series paler and thinner, beside the original's.",
        show_default=False)] = None,
    serve: Annotated[bool, typer.Option(
        "--serve", help="Serve over gRPC until Ctrl-C; prints the command to open it."
    )] = False,
    web: Annotated[bool, typer.Option(
        "--web", help="Serve the web viewer until Ctrl-C; prints its address.")] = False,
    bind: Annotated[str, typer.Option(
        "--bind", help="Address the servers and viewer listen on (0.0.0.0: every "
        "interface).")] = "127.0.0.1",
    grpc_port: Annotated[int, typer.Option(
        "--grpc-port", help="Port of the gRPC server (--serve, --web, the viewer).")] = 9876,
    web_port: Annotated[int, typer.Option(
        "--web-port", help="Port of the web viewer (--web).")] = 9090,
    screenshot: Annotated[Path | None, typer.Option(
        "--screenshot", help="Save the dashboard as a PNG by the headless viewer (needs "
        "mesa-vulkan-drivers; text in romaji).", show_default=False)] = None,
    window_size: Annotated[str, typer.Option(
        "--window-size", help="--screenshot: the window size, WIDTHxHEIGHT.")]
    = "1600x1000",
    force: Annotated[bool, typer.Option(
        "--force", help="Overwrite existing output.")] = False,
    jobs: Annotated[int | None, typer.Option(
        "--jobs", "-j", help="Worker processes for many files (default: every core).",
        show_default=False)] = None,
    quiet: Annotated[bool, typer.Option(
        "--quiet", "-q", help="No progress bar.")] = False,
    lenient: LenientOpt = False,
) -> None:
    """Show recordings on a rerun timeline: Fig. 3, probabilities, memory, Q, the turn log.

    Example: [bold]dalog view recordings/tightening-stepwise.mcap --save tightening.rrd[/bold]
    (then [bold]rerun tightening.rrd[/bold] where there is a display).

    Example: [bold]dalog view recordings/*.mcap --save views/[/bold] (one .rrd each)

    Example: [bold]dalog view recordings/staged-stepwise.mcap --compare
    recordings/staged-switching.mcap --save staged.rrd[/bold]

    With no option the native viewer opens when a display is available (DISPLAY or
    WAYLAND_DISPLAY); otherwise the command says what to do instead. [bold]--serve[/bold]
    and [bold]--web[/bold] keep running until Ctrl-C; nothing else ever waits. Kana show
    as recorded, with their romaji, in the native viewer when a CJK font is installed
    (Debian: fonts-noto-cjk).
    """
    from dalog import view as v
    from dalog.run.progress import describe_files, progress

    if sum(x is not None and x is not False for x in (save, screenshot, serve or web)) > 1:
        raise ParameterError("--save, --screenshot and --serve/--web exclude each other")
    if compare is not None and len(files) != 1:
        raise ParameterError(f"--compare overlays one recording, got {len(files)} "
                             f"({describe_files(files)})")
    if screenshot is not None:
        from dalog.view.screenshot import screenshot as shoot

        if len(files) != 1:
            raise ParameterError("--screenshot shows one recording")
        out = shoot(files[0], screenshot, size=window_size, compare=compare,
                    overwrite=force)
        sys.stdout.write(f"{out}: the dashboard of {files[0]}\n")
        return
    if save is not None:
        target = Path(save)
        if _is_folder(target, save):
            with progress(len(files), "saving", quiet=quiet) as advance:
                outs = v.save_each(files, target, overwrite=force, compare=compare,
                                   advance=advance, jobs=jobs)
            sys.stdout.write(f"{target}/: {len(outs):,} recording(s), one .rrd per session, "
                             f"from {describe_files(files)}; open one with: "
                             f"rerun {outs[0]}\n")
            return
        if len(files) > 1:
            raise ParameterError(
                f"{len(files)} recordings into one .rrd: rerun shows one recording of a "
                f"file; save them into a folder instead: --save {target.stem}/")
        out = v.save([v.read_session(files[0])], target, overwrite=force, inputs=files,
                     compare=v.read_session(compare) if compare is not None else None)
        sys.stdout.write(f"{out}: 1 recording ({files[0].name}"
                         + (f" with {compare.name} overlaid" if compare else "")
                         + f"); open it with: rerun {out}\n")
        return
    for f in files:
        if not f.is_file():
            raise DalogError(f"{f}: no such file")
    if serve or web:
        server = v.start_server(bind=bind, grpc_port=grpc_port, web=web, web_port=web_port)
        try:
            with progress(len(files), "sending", quiet=quiet) as advance:
                n = v.stream_into(server.url, files, compare=compare, advance=advance,
                                  jobs=jobs)
            if server.web_url:
                sys.stdout.write(f"web viewer: {server.web_url}\n")
            sys.stdout.write(f"{n:,} recording(s) from {describe_files(files)}; open them "
                             f"with: rerun {server.url}\nserving until Ctrl-C\n")
            sys.stdout.flush()
            _wait_for_ctrl_c()
        finally:
            server.stop()
        return
    if not v.has_display():
        raise DalogError(
            "no display here (DISPLAY/WAYLAND_DISPLAY unset): use --save OUT.rrd (or DIR/) "
            "and open it with 'rerun OUT.rrd' elsewhere, --web to serve the web viewer, "
            "or --serve")
    url = v.start_viewer(bind=bind, port=grpc_port)
    with progress(len(files), "sending", quiet=quiet) as advance:
        n = v.stream_into(url, files, compare=compare, advance=advance, jobs=jobs)
    sys.stdout.write(f"sent {n:,} recording(s) ({describe_files(files)}) to the viewer\n")
