"""The ``dalog`` command line: it assembles the verbs of :mod:`dalog.commands`.

Every verb only parses arguments and calls library functions. Every user error is a
:class:`dalog.errors.DalogError` or a usage error of the parser: :func:`main` prints it
as one line on stderr, ``dalog: error: ...``, and exits non-zero, without a traceback.

Signals (decided here): every command runs under
:func:`dalog.run.signals.terminate_like_interrupt`, so SIGTERM (``kill``, systemd, a container
stop) unwinds a command exactly as Ctrl-C does: every writer's clean-up runs (a temporary
output is removed, an old output being replaced with ``--force`` stays as it was, a live
session is closed as ``interrupted``). The process then prints one line,
``dalog: interrupted`` (SIGINT) or ``dalog: terminated`` (SIGTERM), and exits 130 or 143
(128 + the signal's number, as a shell reports it).
"""

from __future__ import annotations

import os

# Polars' allocator (jemalloc) keeps freed pages for ~10 s before giving them back: a
# query run many times (``table curves`` a turn range at a time) then grows with the
# number of runs (271 MB after 100 ranges of a 10^5-turn session, 310 MB after 1,000).
# Given back at once: 222 MB, flat, the time the same. Set before polars is imported (the
# verbs import it); a value the user set is kept.
os.environ.setdefault("_RJEM_MALLOC_CONF", "dirty_decay_ms:0,muzzy_decay_ms:0")

import importlib
import signal
import sys
import warnings
from typing import Annotated

import typer
from rich.console import Console

from dalog import __version__
from dalog.commands import VERBS
from dalog.errors import DalogError, one_line_warning
from dalog.run import signals
from dalog.terminal import terminal_text

app = typer.Typer(
    name="dalog",
    help="Record, re-reduce, inspect and analyse sessions of a robot learning dialogue acts.",
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    add_completion=True,
    rich_markup_mode="rich",
)

console = Console()


def _version(value: bool) -> None:
    if value:
        console.print(f"dalog {__version__}")
        raise typer.Exit()


@app.callback()
def _root(
    version: Annotated[bool, typer.Option("--version", callback=_version, is_eager=True,
                                          help="Print the version and exit.")] = False,
) -> None:
    """dalog: experiment logger and analyser for robots learning dialogue acts."""


for _verb in VERBS:
    importlib.import_module(f"dalog.commands._{_verb}").register(app)


def _usage_line(exc: typer.TyperException) -> str:
    """A parser error as one line: the message and the command it belongs to."""
    message = " ".join(exc.format_message().split())
    ctx = getattr(exc, "ctx", None)
    where = f" (see '{ctx.command_path} --help')" if ctx is not None else ""
    return f"{message}{where}"


def _signal_exit(signum: int) -> None:
    """The one line and the exit status of a command ended by SIGINT or SIGTERM."""
    sys.stderr.write("dalog: terminated\n" if signum == signal.SIGTERM
                     else "dalog: interrupted\n")
    _forget_unhandled_interrupt()
    sys.exit(128 + signum)


def _forget_unhandled_interrupt() -> None:
    """Make sure the interpreter exits with our status, not by killing itself with SIGINT.

    CPython marks a KeyboardInterrupt that leaves code run through ``PyRun_*`` (which C
    extensions use) as unhandled, and at exit ends the process by SIGINT (status -2),
    even though dalog caught the interrupt above it and asked for 130. Running one empty
    statement through ``PyRun_SimpleString`` clears that mark (CPython resets it before
    each such run); measured: 5 of 24 interrupted ``simulate`` runs ended -2 without it."""
    import ctypes

    ctypes.pythonapi.PyRun_SimpleString(b"pass")


def main(argv: list[str] | None = None) -> None:
    """Entry point: run the app, turning every user error into one line and an exit code,
    and SIGINT/SIGTERM into one line and 130/143 once every clean-up has run."""
    warnings.showwarning = one_line_warning
    signals.forget_raised()
    try:
        # (SIGINT through dalog's handler too, so that raised() names it)
        with signals.deferrable_interrupts(), signals.terminate_like_interrupt():
            _run(argv)
    except KeyboardInterrupt:  # (one that landed outside the command itself)
        _signal_exit(signals.raised() or signal.SIGINT)


def _run(argv: list[str] | None) -> None:
    command = typer.main.get_command(app)
    try:
        # (the parser turns a KeyboardInterrupt in a command into exit status 130)
        code = command.main(args=argv, prog_name="dalog", standalone_mode=False)
    except DalogError as exc:
        sys.stderr.write(f"dalog: error: {terminal_text(str(exc))}\n")
        sys.exit(exc.exit_code)
    except typer.Exit as exc:
        code = exc.exit_code
    except typer.Abort:
        sys.stderr.write("dalog: error: aborted\n")
        sys.exit(130)
    except typer.TyperException as exc:
        if type(exc).__name__ == "NoArgsIsHelpError":  # ``dalog`` alone: the help
            exc.show()  # type: ignore[attr-defined]
            sys.exit(0)
        sys.stderr.write(f"dalog: error: {_usage_line(exc)}\n")
        sys.exit(exc.exit_code)
    code = code if isinstance(code, int) else 0
    if code == 128 + signal.SIGINT:  # a signal ended the command, after its clean-up
        _signal_exit(signals.raised() or signal.SIGINT)
    sys.exit(code)
