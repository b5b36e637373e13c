"""A screenshot of the dashboard by the headless viewer (``docs/view.png``).

The headless viewer renders on the CPU with Debian's ``mesa-vulkan-drivers``
(``WGPU_BACKEND=vulkan``) and panics on a glyph its only font lacks, so the session is
saved with romaji text (:attr:`TextMode.romaji`). The viewer is started with no welcome
screen; the shot is taken only once the recording has loaded and every plot of the
dashboard has data, retried until two shots in a row are the same picture (rerun's
notifications fade out by then), so nothing is half-drawn and no pop-up covers a plot.
"""

from __future__ import annotations

import os
import socket
import tempfile
import time
from pathlib import Path

from dalog.errors import DalogError, OutputExistsError
from dalog.run import fsio
from dalog.view._serve import RerunProcess
from dalog.view.files import read_session, write_rrd
from dalog.view.style import TextMode


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def screenshot(recording: Path, out: Path, *, size: str = "1600x1000",
               compare: Path | None = None, overwrite: bool = False,
               timeout: float = 120.0) -> Path:
    """Save the dashboard of ``recording`` (an .mcap) as the PNG ``out``."""
    from rerun.experimental import ViewerClient

    if out.exists() and not overwrite:
        raise OutputExistsError(f"{out}: exists (use --force to overwrite it)")
    if out.suffix.lower() != ".png":
        raise DalogError(f"{out}: a screenshot is a .png file")
    os.environ.setdefault("WGPU_BACKEND", "vulkan")
    with tempfile.TemporaryDirectory(prefix="dalog-shot-") as tmp:
        rrd = Path(tmp) / "view.rrd"
        write_rrd(rrd, read_session(recording), mode=TextMode.romaji,
                  compare=read_session(compare) if compare is not None else None)
        port = _free_port()
        viewer = RerunProcess(["--headless", "--hide-welcome-screen", "--window-size", size],
                              bind="127.0.0.1", port=port)
        try:
            viewer.wait_ready(timeout=30)
            client = ViewerClient.connect(viewer.url)
            client.open(str(rrd))
            png = _settled_shot(client, time.monotonic() + timeout)
        finally:
            viewer.stop()
    with fsio.atomic_output(out, overwrite=overwrite) as stream:
        stream.write(png)
    return out


def _loaded(client: object) -> bool:
    """The recording is open, nothing is loading, its turn timeline has data and the
    blueprint's views exist."""
    state = client.get_state()  # type: ignore[attr-defined]
    if not state.recordings or state.loading:
        return False
    rec = state.recordings[0]
    if not any(t.end is not None and t.end > 0 for t in rec.timelines):
        return False
    return bool(state.views)


def _settled_shot(client: object, deadline: float) -> bytes:
    """The first shot, after loading, equal to the one before it (nothing moving)."""
    while not _loaded(client):
        if time.monotonic() > deadline:
            raise DalogError("headless viewer: the recording did not load in time")
        time.sleep(0.5)
    last = b""
    while time.monotonic() < deadline:
        time.sleep(1.5)
        png = bytes(client.take_screenshot())  # type: ignore[attr-defined]
        if png == last:
            return png
        last = png
    raise DalogError("headless viewer: the picture did not settle in time")
