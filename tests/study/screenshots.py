"""docs/study-participant.png and docs/study-console.png (``make study-png``): a scripted
session of 14 turns in headless Chromium with fake camera and microphone, the participant
page caught while the robot answers, the console after the last reward."""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))

from browser import Study, browsers, open_pages, turn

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
                open_pages(study, p, c)
                shot = False

                def participant_shot(decision: dict[str, object], n: int) -> None:
                    nonlocal shot
                    if n >= len(TURNS) // 2 and decision["speech"] == "nee" and not shot:
                        time.sleep(0.25)  # the nod or shake under way, the bubble shown
                        p.save_screenshot(str(out / "study-participant.png"))
                        shot = True
                    time.sleep(0.7)

                for n, (obj, text, value) in enumerate(TURNS, 1):
                    turn(p, c, n, obj, text, value,
                         before_reward=lambda d, n=n: participant_shot(d, n))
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
