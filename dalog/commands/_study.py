"""``dalog study``: a session run in the browser: the participant page and the console."""

from __future__ import annotations

import sys
from collections.abc import Callable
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

STUDY_PORT = 8770


def register(app: typer.Typer) -> None:
    app.command()(study)


def study(
    out: Annotated[Path | None, typer.Option(
        "-o", "--out", help="The recording to write (.mcap).", show_default=False)] = None,
    participant: Annotated[str | None, typer.Option(
        "--participant", "-p", help="Participant id, e.g. S20.", show_default=False)] = None,
    replay: Annotated[Path | None, typer.Option(
        "--replay", help="Play a recorded session back in the two pages instead (nothing "
        "is written).", show_default=False)] = None,
    speed: Annotated[float, typer.Option(
        help="--replay: how many times faster than recorded.")] = 1.0,
    learner: LearnerOpt = "stepwise",
    seed: SeedOpt = None,
    set_: SetOpt = None,
    experiment: ExperimentOpt = "",
    operator: Annotated[str, typer.Option(help="Experimenter's name.")] = "",
    world: WorldOpt = None,
    lexicon: LexiconOpt = None,
    robot: Annotated[Path | None, typer.Option(
        help="The robot's behaviours config (default: dalog's robot.json).")] = None,
    language: Annotated[str, typer.Option(
        help="The participant page's language: ja or en (the page can switch).")] = "ja",
    fps: Annotated[float, typer.Option(help="Camera frames a second.")] = 5.0,
    video: Annotated[str, typer.Option(
        help="How the page encodes the camera: auto (H.264 video where the browser can "
        "encode it, tried at the start; else JPEG) or jpeg (a JPEG per frame).")] = "auto",
    port: Annotated[int, typer.Option(help="The pages' port (0: any free one).")]
    = STUDY_PORT,
    bind: Annotated[str, typer.Option(
        help="Address the pages are served on. Browsers give camera and microphone only "
        "to a secure context: 127.0.0.1 or localhost, not a LAN address.")] = "127.0.0.1",
    fsync: Annotated[bool, typer.Option(
        help="Also sync every input and every medium's message to disk at once.")] = False,
    force: Annotated[bool, typer.Option("--force", help="Overwrite an existing file.")]
    = False,
) -> None:
    """Run a session in the browser: the robot on screen, the experimenter's console.

    Example: [bold]dalog study -o S20.mcap -p S20[/bold]

    Prints two local addresses: open the participant page on the participant's screen and
    the console on the experimenter's. Every input is recorded the moment it is made;
    camera frames and sound go into the same file. The session ends from the console
    (End, or Abort with a reason); Ctrl-C and SIGTERM close it as interrupted.

    [bold]--replay S20.mcap[/bold] plays a recorded session back in the same two pages
    (read-only) at its own pace, from when a console opens: the robot's responses, the
    plots, camera and sound.
    """
    from dalog.errors import ParameterError
    from dalog.learners import parse_set
    from dalog.record.drivers.study import run_study
    from dalog.run import signals
    from dalog.world import load_world
    from dalog.world.lexicon import load_lexicon

    if replay is not None:
        _replay(replay, robot, bind, port, language, speed)
        return
    if out is None or participant is None:
        raise ParameterError("give -o OUT.mcap and -p PARTICIPANT (or --replay FILE.mcap)")
    if language not in ("ja", "en"):
        raise ParameterError(f"--language {language!r}: ja or en")
    if video not in ("auto", "jpeg"):
        raise ParameterError(f"--video {video!r}: auto or jpeg")
    if not 0.2 <= fps <= 30:
        raise ParameterError(f"--fps {fps}: from 0.2 to 30 frames a second")
    if bind not in ("127.0.0.1", "localhost", "::1"):
        sys.stderr.write(f"dalog: warning: serving on {bind}: browsers give camera and "
                         "microphone only to a secure context (127.0.0.1, localhost or "
                         "https), so a page opened at this address records neither\n")
    params = parse_set(set_ or [])
    w = load_world(world)
    lex = load_lexicon(lexicon, world=w)

    announce = _announcer(f"dalog study · {participant} · {out}")
    with signals.terminate_like_interrupt():
        try:
            result = run_study(out, participant=participant, learner=learner,
                               params=params, seed=seed, experiment=experiment,
                               operator=operator, world=w, lexicon=lex,
                               lexicon_name=str(lexicon or "dalog"), robot=robot, host=bind,
                               port=port, language=language, camera_fps=fps, video=video,
                               overwrite=force, fsync=fsync, announce=announce)
        except KeyboardInterrupt:
            sys.stdout.write(f"{out}: closed as interrupted\n")
            raise
    if result.failure is not None:
        sys.stderr.write(f"dalog: error: {result.failure}\n")
    sys.stdout.write(f"{out}: {result.turns} turns recorded ({result.reason})\n")
    if result.failure is not None:
        raise typer.Exit(1)


def _replay(path: Path, robot: Path | None, bind: str, port: int, language: str,
            speed: float) -> None:
    from dalog.errors import ParameterError
    from dalog.record.drivers.study import replay_study
    from dalog.run import signals

    if not 0.1 <= speed <= 100:
        raise ParameterError(f"--speed {speed}: from 0.1 to 100")
    announce = _announcer(f"dalog study --replay {path}")  # (a bad path: the reader's line)
    with signals.terminate_like_interrupt():
        try:
            replay_study(path, robot=robot, host=bind, port=port, language=language,
                         speed=speed, announce=announce)
        except KeyboardInterrupt:
            sys.stdout.write(f"{path}: replay stopped\n")


def _announcer(header: str) -> Callable[[str, str], None]:
    """What prints the two pages' addresses under ``header`` once the server listens."""
    def announce(participant_url: str, console_url: str) -> None:
        sys.stdout.write(f"{header}\n  participant page  {participant_url}\n"
                         f"  console           {console_url}\n")
        sys.stdout.flush()

    return announce
