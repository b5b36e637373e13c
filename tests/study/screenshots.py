"""docs/study-participant.png and docs/study-console.png (``make study-png``): a scripted
session of 14 turns in headless Chromium with fake camera and microphone, the participant
page caught while the robot answers, the console after the last reward."""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))

from browser import Study, browsers, until

TURNS = [("apple", "ringo da yo", 1), ("banana", "banana desu ka", 1),
         ("apple", "ringo da ne", 1), ("banana", "ringo da yo", -1),
         ("apple", "banana desu ka", -1), ("banana", "banana da ne", 1),
         ("apple", "ringo desu ka", 1)] * 2


def main(out: Path) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        study = Study(Path(tmp) / "S20.mcap")
        try:
            with browsers(Path(tmp), 2) as (p, c):
                p.set_window_size(1280, 760)
                c.set_window_size(1440, 1180)
                p.get(study.participant_url)
                c.get(study.console_url)
                until(lambda: p.execute_script("return window.dalogPage.ready"))
                until(lambda: c.execute_script("return window.dalogConsole.ready"))
                p.find_element("css selector", "#ask").click()
                until(lambda: p.execute_script("return window.dalogPage.asked"))
                p.find_element("css selector", "#start").click()
                shot = False
                for n, (obj, text, value) in enumerate(TURNS, 1):
                    p.find_element("css selector", f".object[data-object={obj}]").click()
                    until(lambda n=n: c.execute_script(
                        "return window.dalogConsole.state.turn") == n)
                    c.find_element("css selector", "#say").send_keys(text + "\n")
                    until(lambda: c.execute_script(
                        "return window.dalogConsole.state.phase") == "decided")
                    speech = c.execute_script("return window.dalogConsole.state.decision"
                                              ".speech")
                    if n >= len(TURNS) // 2 and speech == "nee" and not shot:
                        time.sleep(0.25)  # the nod or shake under way, the bubble shown
                        p.save_screenshot(str(out / "study-participant.png"))
                        shot = True
                    time.sleep(0.7)
                    p.find_element("css selector", "#plus" if value > 0 else "#minus").click()
                    until(lambda n=n: c.execute_script(
                        "return window.dalogConsole.state.answered") == n)
                if not shot:
                    p.save_screenshot(str(out / "study-participant.png"))
                c.find_element("css selector", "#note").send_keys(
                    "participant hesitated on turn 4\n")
                time.sleep(0.5)
                c.save_screenshot(str(out / "study-console.png"))
        finally:
            study.close()
    print(f"{out / 'study-participant.png'}\n{out / 'study-console.png'}")


if __name__ == "__main__":
    main(Path(sys.argv[1] if len(sys.argv) > 1 else "docs"))
