"""Debian's Chromium, driven by selenium, for the study station's browser tests.

``.ci/run`` installs ``chromium`` and ``chromium-driver`` (``make browser``); a machine
without them skips these tests (and fails them under ``--no-skips``, as CI runs).
Chromium runs headless with fake camera and microphone (a test pattern and a tone);
``camera=False`` blocks the camera, as a participant who refuses it does.
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import signal
import subprocess
import sys
import time
import urllib.request
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest

CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"
CHROMEDRIVER = shutil.which("chromedriver") or "/usr/bin/chromedriver"
HAVE_BROWSER = Path(CHROMIUM).exists() and Path(CHROMEDRIVER).exists()
NO_BROWSER = ("Debian's chromium and chromium-driver are needed for the study station's "
              "browser tests (make browser)")
needs_browser = pytest.mark.skipif(not HAVE_BROWSER, reason=NO_BROWSER)


def chromium(tmp: Path, *, camera: bool = True, autoplay_gesture: bool = False) -> Any:
    """A headless Chromium with fake media devices (the camera blocked if not ``camera``)."""
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    opts = webdriver.ChromeOptions()
    opts.binary_location = CHROMIUM
    profile = tmp / f"profile-{time.monotonic_ns()}"
    for arg in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-quic",
                "--no-first-run", "--disable-background-networking",
                "--disable-component-update", "--disable-sync", "--window-size=1280,900",
                "--use-fake-device-for-media-stream", f"--user-data-dir={profile}"):
        opts.add_argument(arg)
    if camera:
        opts.add_argument("--use-fake-ui-for-media-stream")
    else:  # the participant says no to the camera; the microphone is still allowed
        opts.add_experimental_option("prefs", {
            "profile.default_content_setting_values.media_stream_camera": 2,
            "profile.default_content_setting_values.media_stream_mic": 1})
    opts.add_argument("--autoplay-policy=" + ("user-gesture-required" if autoplay_gesture
                                              else "no-user-gesture-required"))
    opts.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    driver = webdriver.Chrome(options=opts, service=Service(CHROMEDRIVER))
    driver.set_script_timeout(20)
    return driver


class Study:
    """A ``dalog study`` process on a free port (a real subprocess)."""

    def __init__(self, out: Path, *args: str, participant: str = "S20") -> None:
        self.out = out
        env = {**os.environ, "PYTHONUNBUFFERED": "1"}
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "dalog", "study", "-o", str(out), "-p", participant,
             "--port", "0", "--seed", "3", *args],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
        self.lines: list[str] = []
        assert self.proc.stdout is not None
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            line = self.proc.stdout.readline()
            if not line:
                break
            self.lines.append(line)
            if "console" in line and "http" in line:
                break
        urls = [w for line in self.lines for w in line.split() if w.startswith("http")]
        if len(urls) != 2:
            self.proc.kill()
            raise AssertionError(f"dalog study printed {self.lines!r}; stderr: "
                                 f"{self.proc.stderr.read() if self.proc.stderr else ''}")
        self.participant_url, self.console_url = urls

    def info(self) -> dict[str, Any]:
        with urllib.request.urlopen(self.participant_url + "session.json") as r:
            result: dict[str, Any] = json.load(r)
            return result

    def wait(self, timeout: float = 30) -> tuple[int, str, str]:
        out, err = self.proc.communicate(timeout=timeout)
        return self.proc.returncode, "".join(self.lines) + out, err

    def signal(self, signum: int) -> None:
        self.proc.send_signal(signum)

    def close(self) -> None:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            with contextlib.suppress(subprocess.TimeoutExpired):
                self.proc.wait(timeout=10)
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait()


def until(check: Callable[[], Any], timeout: float = 15, what: str = "") -> Any:
    """Poll ``check`` until it returns a true value (its value), or fail naming ``what``."""
    deadline = time.monotonic() + timeout
    last: Any = None
    while time.monotonic() < deadline:
        with contextlib.suppress(Exception):
            last = check()
            if last:
                return last
        time.sleep(0.05)
    raise AssertionError(f"timed out waiting for {what or check} (last: {last!r})")


def by(css: str) -> tuple[str, str]:
    return ("css selector", css)


def js(driver: Any, expr: str) -> Any:
    return driver.execute_script(f"return {expr};")


def open_pages(study: Study, p: Any, c: Any, *, media: bool = True) -> None:
    """The participant page through its preflight (camera and microphone asked for),
    and the console, both ready."""
    p.get(study.participant_url)
    c.get(study.console_url)
    until(lambda: js(p, "window.dalogPage && window.dalogPage.ready"), what="the page")
    until(lambda: js(c, "window.dalogConsole && window.dalogConsole.ready"), what="console")
    if media:
        p.find_element(*by("#ask")).click()
        until(lambda: js(p, "window.dalogPage.asked"), what="the media asked for")
    p.find_element(*by("#start")).click()
    until(lambda: js(p, "window.dalogPage.started"), what="start")


def console_state(c: Any) -> dict[str, Any]:
    state: dict[str, Any] = js(c, "window.dalogConsole.state")
    return state


def turn(p: Any, c: Any, n: int, obj: str, text: str, value: int,
         before_reward: Callable[[dict[str, Any]], object] | None = None) -> dict[str, Any]:
    """One turn: the participant shows the object, the experimenter types what was said,
    the participant presses + or - (``before_reward`` is called with the decision the
    console showed, first). Returns that decision."""
    p.find_element(*by(f".object[data-object={obj}]")).click()
    until(lambda: console_state(c)["phase"] == "perceived" and console_state(c)["turn"] == n,
          what=f"turn {n}'s perception")
    box = c.find_element(*by("#say"))
    box.send_keys(text + "\n")
    until(lambda: console_state(c)["phase"] == "decided", what=f"turn {n}'s decision")
    shown = dict(console_state(c)["decision"])
    until(lambda: js(p, "window.dalogPage.lastDecision") == shown["seq"],
          what="the robot's response on the participant page")
    if before_reward is not None:
        before_reward(shown)
    p.find_element(*by("#plus" if value > 0 else "#minus")).click()
    until(lambda: console_state(c)["answered"] == n, what=f"turn {n}'s reward")
    return shown


def end_session(c: Any) -> None:
    """The console's End, confirmed."""
    c.execute_script("window.confirm = () => true;")
    c.find_element(*by("#end")).click()


@contextlib.contextmanager
def browsers(tmp: Path, n: int = 2, **kw: Any) -> Iterator[list[Any]]:
    drivers = [chromium(tmp, **kw) for _ in range(n)]
    try:
        yield drivers
    finally:
        for d in drivers:
            with contextlib.suppress(Exception):
                d.quit()
