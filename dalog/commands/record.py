"""``dalog record``: a live session from the operator's terminal or the robot's line protocol."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Annotated

import typer


def register(app: typer.Typer) -> None:
    app.command()(record)


def record(
    out: Annotated[Path, typer.Option("-o", "--out", help="The recording to write (.mcap).")],
    participant: Annotated[str, typer.Option("--participant", "-p",
                                             help="Participant id, e.g. S13.")],
    learner: Annotated[str, typer.Option(help="Learner: switching or stepwise.")] = "stepwise",
    seed: Annotated[int | None, typer.Option(
        help="Seed of the learner's draws (default: a fresh one, recorded).")] = None,
    set_: Annotated[list[str] | None, typer.Option(
        "--set", help="Learner parameter NAME=VALUE (repeatable), e.g. alpha=0.2.")] = None,
    experiment: Annotated[str, typer.Option(help="Experiment name.")] = "",
    operator: Annotated[str, typer.Option(help="Operator's name.")] = "",
    world: Annotated[Path | None, typer.Option(help="A world file (default: the paper's).")]
    = None,
    lexicon: Annotated[Path | None, typer.Option(
        help="A lexicon file (default: dalog's).")] = None,
    jsonl: Annotated[bool, typer.Option(
        "--jsonl", help="Drive the session by the line protocol on stdin/stdout.")] = False,
    fsync: Annotated[bool, typer.Option(help="fsync after every message, too.")] = False,
    serve: Annotated[bool, typer.Option(
        "--serve", help="Stream the session live to a rerun viewer (gRPC).")] = False,
    serve_port: Annotated[int | None, typer.Option(
        help="gRPC port of --serve (default: rerun's 9876).")] = None,
    force: Annotated[bool, typer.Option("--force", help="Overwrite an existing file.")]
    = False,
) -> None:
    """Record a live session: each turn's object, utterance, the robot's response, + or -.

    Example: [bold]dalog record -o S13.mcap --learner stepwise --participant S13[/bold]

    With [bold]--jsonl[/bold] the robot's processes write one JSON object per line on stdin
    (perception, utterance, reward, correction, end) and read decisions on stdout.
    """

    from dalog.learners import parse_set
    from dalog.lexicon import load_lexicon
    from dalog.rng import fresh_seed
    from dalog.session import EndReason, Session
    from dalog.world import load_world

    params = parse_set(set_ or [])
    w = load_world(world)
    lex = load_lexicon(lexicon, world=w)
    if seed is None:
        seed = fresh_seed()
    session = Session(out, participant=participant, learner=learner, params=params,
                      seed=seed, experiment=experiment, operator=operator, world=w,
                      lexicon=lex, lexicon_name=str(lexicon or "dalog"), overwrite=force,
                      fsync=fsync)
    if serve:
        from dalog.view import LiveView

        live = LiveView.serve(session.core.start, file=out.name, grpc_port=serve_port)
        session.add_listener(live.on_event)
        sys.stderr.write(f"dalog: serving the live view; open it with: {live.open_command}\n")
    reason: EndReason = "interrupted"
    try:
        if jsonl:
            from dalog.drivers import jsonl as proto

            reason = proto.run(session, sys.stdin, sys.stdout)
        else:
            from dalog.drivers.terminal import TerminalDriver, stdio

            io = stdio()
            io.write(f"dalog record · {participant} · learner {learner} · seed {seed} · "
                     f"{out}\n")
            reason = TerminalDriver(session, io).run()
    except KeyboardInterrupt:
        reason = "interrupted"
    finally:
        session.close(reason)
    if jsonl:
        proto.send_end(session, reason, sys.stdout)
    else:
        io.write(f"{out}: {max(session.core.answered, 0)} turns recorded ({reason})\n")
