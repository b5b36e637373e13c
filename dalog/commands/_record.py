"""``dalog record``: a live session from the operator's terminal or the robot's line protocol."""

from __future__ import annotations

import contextlib
import sys
from pathlib import Path
from typing import Annotated

import typer

from dalog.commands._common import (
    ExperimentOpt,
    LearnerOpt,
    LexiconOpt,
    SeedOpt,
    SetOpt,
    WorldOpt,
)

#: The port ``--foxglove`` serves on unless ``--foxglove-port`` says otherwise (Foxglove's
#: default). A flag and a port option, like ``--serve``/``--serve-port``: typer has no
#: options with an optional value.
FOXGLOVE_PORT = 8765


def register(app: typer.Typer) -> None:
    app.command()(record)


def record(
    out: Annotated[Path, typer.Option("-o", "--out", help="The recording to write (.mcap).")],
    participant: Annotated[str, typer.Option("--participant", "-p",
                                             help="Participant id, e.g. S13.")],
    learner: LearnerOpt = "stepwise",
    seed: SeedOpt = None,
    set_: SetOpt = None,
    experiment: ExperimentOpt = "",
    operator: Annotated[str, typer.Option(help="Operator's name.")] = "",
    world: WorldOpt = None,
    lexicon: LexiconOpt = None,
    jsonl: Annotated[bool, typer.Option(
        "--jsonl", help="Drive the session by the line protocol on stdin/stdout.")] = False,
    fsync: Annotated[bool, typer.Option(
        help="Also sync every group (an input and its derived events) to disk before "
        "answering.")] = False,
    serve: Annotated[bool, typer.Option(
        "--serve", help="Stream the session live to a rerun viewer (gRPC).")] = False,
    serve_port: Annotated[int | None, typer.Option(
        help="gRPC port of --serve (default: rerun's 9876).")] = None,
    foxglove: Annotated[bool, typer.Option(
        "--foxglove", help="Publish every event live to Foxglove (its WebSocket protocol, "
        "subprotocol foxglove.sdk.v1). Needs dalog[foxglove].")] = False,
    foxglove_port: Annotated[int, typer.Option(
        help="Port of --foxglove (0: any free one).")] = FOXGLOVE_PORT,
    bind: Annotated[str, typer.Option(
        help="Address the live servers (--serve, --foxglove) listen on.")] = "127.0.0.1",
    force: Annotated[bool, typer.Option("--force", help="Overwrite an existing file.")]
    = False,
) -> None:
    """Record a live session: each turn's object, utterance, the robot's response, + or -.

    Example: [bold]dalog record -o S13.mcap --learner stepwise --participant S13[/bold]

    At the terminal: one key for the object, the utterance as a line (its parse is echoed
    before the robot answers), [bold]+[/bold]/[bold]-[/bold] for the reward, [bold]c[/bold]
    corrects before the reward, [bold]u[/bold] undoes the last reward before the next
    object, [bold]q[/bold] quits. With [bold]--jsonl[/bold] the robot's processes write one
    JSON object per line on stdin (perception, utterance, reward, correction, undo, end) and
    read decisions on stdout. Ctrl-C and SIGTERM close the session as interrupted (exit
    status 130 and 143, after the session's end is written and reported).
    """
    from dalog.run import signals

    with signals.terminate_like_interrupt():
        ok = _record(out, participant, learner, seed, set_, experiment, operator, world,
                     lexicon, jsonl, fsync, serve, serve_port,
                     foxglove_port if foxglove else None, bind, force)
    if not ok:
        raise typer.Exit(1)


def _record(out: Path, participant: str, learner: str, seed: int | None,
            set_: list[str] | None, experiment: str, operator: str, world: Path | None,
            lexicon: Path | None, jsonl: bool, fsync: bool, serve: bool,
            serve_port: int | None, foxglove: int | None, bind: str, force: bool) -> bool:
    """The session; False when it ended on a failure of the recording itself."""
    from dalog.errors import DalogError
    from dalog.learners import parse_set
    from dalog.record.session import EndReason, Session
    from dalog.world import load_world
    from dalog.world.lexicon import load_lexicon

    params = parse_set(set_ or [])
    if serve:  # a port in use is refused before the file is made
        from dalog.view import check_port

        check_port(bind, serve_port or 9876)
    w = load_world(world)
    lex = load_lexicon(lexicon, world=w)
    session = Session(out, participant=participant, learner=learner, params=params,
                      seed=seed, experiment=experiment, operator=operator, world=w,
                      lexicon=lex, lexicon_name=str(lexicon or "dalog"), overwrite=force,
                      fsync=fsync, foxglove=foxglove, foxglove_host=bind)
    reason: EndReason = "interrupted"
    failure: DalogError | None = None
    signalled: KeyboardInterrupt | None = None  # re-raised once the session is closed
    live = None
    try:
        if session.foxglove is not None:
            sys.stderr.write(f"dalog: publishing live to Foxglove at {session.foxglove.url}\n")
        if serve:
            from dalog.view import LiveView

            live = LiveView.serve(session.core.start, file=out.name, grpc_port=serve_port,
                                  bind=bind)
            session.add_listener(live.on_event)
            sys.stderr.write(f"dalog: serving the live view; open it with: "
                             f"{live.open_command}\n")
        if jsonl:
            from dalog.record.drivers import jsonl as proto

            reason = proto.run(session, sys.stdin.buffer, sys.stdout)
        else:
            from dalog.record.drivers.terminal import TerminalDriver, stdio

            io = stdio()
            io.write(f"dalog record · {participant} · learner {learner} · seed "
                     f"{session.seed} · {out}\n")
            reason = TerminalDriver(session, io).run()
    except KeyboardInterrupt as exc:
        reason, signalled = "interrupted", exc
    except BrokenPipeError:  # the robot's end of the pipe went away
        reason = "interrupted"
    except DalogError as exc:  # the recording failed (reported below, after closing)
        failure = exc
        reason = "interrupted"
    finally:
        try:
            session.close(reason)
        except DalogError as exc:
            failure = failure or exc
        if live is not None:
            with contextlib.suppress(Exception):  # the view never fails a recording
                live.stop()
    failure = failure or session.failure
    if session.failure is not None:
        reason = "interrupted"
    turns = max(session.core.answered, 0)
    if jsonl:
        from dalog.record.drivers import jsonl as proto

        with contextlib.suppress(OSError):  # the robot's end of the pipe went away
            proto.send_end(session, reason, sys.stdout)
        if failure is not None:
            sys.stderr.write(f"dalog: error: {failure}\n")
    else:
        if failure is not None:
            sys.stderr.write(f"dalog: error: {failure}\n")
        sys.stdout.write(f"{out}: {turns} turns recorded ({reason})\n")
    if signalled is not None and failure is None:
        raise signalled  # the CLI's exit status for the signal (dalog/cli.py)
    return failure is None
