"""The browser study station (``dalog study``): a participant page with the robot on the
screen, an experimenter console, camera and microphone in the same recording.

* :mod:`._station`: page messages onto one :class:`~dalog.record.session.Session` (the
  turn inputs are the line protocol's, carried out by the same session core as
  ``dalog record``), sequencing, clock offsets, who may send what;
* :mod:`._view`: what the pages show, folded from the events;
* :mod:`._server`: Starlette on uvicorn, the two pages and their WebSocket;
* :mod:`._replay`: ``--replay``, a recording played back in the two pages;
* ``pages/``: the pages themselves (HTML, JavaScript, CSS; no external assets).

:func:`run_study` is what the CLI calls.
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from dalog.events import side

#: The side streams a study session defines in its first group.
STUDY_STREAMS = ("dalog.Note", "dalog.MediaStatus", "dalog.ClockSync", "dalog.SpeechSpan",
                 "foxglove.CompressedImage", "foxglove.RawAudio")
assert all(s in side.STREAMS for s in STUDY_STREAMS)


@dataclass(frozen=True)
class StudyResult:
    """How a study session ended."""

    path: Path
    turns: int
    reason: str
    failure: str | None


def run_study(out: Path, *, participant: str, learner: str = "stepwise",
              params: Mapping[str, Any] | None = None, seed: int | None = None,
              experiment: str = "", operator: str = "", world: Any = None,
              lexicon: Any = None, lexicon_name: str = "dalog", robot: Path | None = None,
              host: str = "127.0.0.1", port: int = 8765, language: str = "ja",
              camera_fps: float = 5.0, video: str = "auto", overwrite: bool = False,
              fsync: bool = False, announce: Callable[[str, str], None] | None = None,
              ) -> StudyResult:
    """Record one session from the browser pages until it ends or a signal stops it
    (a KeyboardInterrupt is re-raised once the session is closed as ``interrupted``)."""
    from dalog.errors import DalogError
    from dalog.record.drivers import _behaviours
    from dalog.record.drivers.study import _server as server
    from dalog.record.session import EndReason, Session

    behaviours = _behaviours.load_behaviours(robot)
    server.check_free(host, port)  # (a port in use is refused before the file is made)
    metadata = {**_behaviours.metadata(behaviours), "station": "browser",
                "language": language, "camera_fps": camera_fps,
                "video": video}
    session = Session(out, participant=participant, learner=learner, params=params,
                      seed=seed, experiment=experiment, operator=operator, world=world,
                      lexicon=lexicon, lexicon_name=lexicon_name, overwrite=overwrite,
                      fsync=fsync, metadata=metadata, side_streams=STUDY_STREAMS)
    reason: EndReason = "interrupted"
    failure: DalogError | None = None
    try:
        reason = server.serve(session, behaviours, host=host, port=port,
                              language=language, camera_fps=camera_fps, video=video,
                              announce=announce)
    except DalogError as exc:
        failure = exc
    finally:
        with contextlib.suppress(DalogError):
            session.close(reason)
    problem = failure or session.failure
    return StudyResult(session.path, max(session.core.answered, 0),
                       "interrupted" if session.failure else reason,
                       None if problem is None else str(problem))


def replay_study(path: Path, *, robot: Path | None = None, host: str = "127.0.0.1",
                 port: int = 8765, language: str = "ja", speed: float = 1.0,
                 announce: Callable[[str, str], None] | None = None) -> None:
    """Play the recording at ``path`` back in the two pages (read-only) until Ctrl-C or
    SIGTERM (a KeyboardInterrupt propagates)."""
    from dalog.record.drivers import _behaviours
    from dalog.record.drivers.study import _server as server

    server.serve_replay(path, _behaviours.load_behaviours(robot), host=host, port=port,
                        language=language, speed=speed, announce=announce)
