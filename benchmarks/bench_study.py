"""The study station's latencies: a click to the file, a reward to the console's plots.

A scripted session of 200 turns (``--quick``: 40) in Debian's headless Chromium (two
browsers: the participant page with fake camera at 5 frames a second and microphone, and
the console), against a real ``dalog study`` process. Measured in the pages and the file,
all on the same clock (the page's offset from ``/media/clock``):

* **click to file**: when a reward left the participant page -> the log time of its
  Reward in the recording (the server received it, ran the learner, wrote and flushed
  the group);
* **reward to plot**: when a reward left the participant page -> when the console had
  drawn its plots with that turn;
* baseline, same run, same pages: a WebSocket round trip (ping -> pong) of the
  participant page, 200 times.

Targets (issue 22): click to file p99 < 20 ms; reward to plot p99 < 100 ms.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests" / "study"))

from browser import Study, browsers, end_session, open_pages, turn  # noqa: E402

TURNS = [("apple", "ringo da yo", 1), ("banana", "banana desu ka", -1),
         ("apple", "ringo da ne", 1), ("banana", "banana da yo", 1),
         ("apple", "ringo desu ka", -1)]


def pct(xs: list[float], q: float) -> float:
    xs = sorted(xs)
    return xs[min(len(xs) - 1, round(q / 100 * (len(xs) - 1)))]


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--turns", type=int, default=None)
    args = ap.parse_args()
    turns = args.turns or (40 if args.quick else 200)
    from dalog import events as ev
    from dalog.events import side
    from dalog.mcap import open_recording

    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "B.mcap"
        study = Study(out, "--video", "jpeg")
        try:
            with browsers(Path(tmp), 2) as (p, c):
                open_pages(study, p, c)
                t0 = time.perf_counter()
                for n in range(1, turns + 1):
                    turn(p, c, n, *TURNS[(n - 1) % len(TURNS)])
                took = time.perf_counter() - t0
                sent = p.execute_script("return window.dalogLink.sent")
                drawn = c.execute_script("return window.dalogConsole.drawn")
                frames = p.execute_script("return window.dalogPage.stats.frames")
                rtts = p.execute_script("""
                    const link = window.dalogLink, out = [];
                    return new Promise((resolve) => {
                      const ws = link.ws, old = ws.onmessage;
                      let t0 = 0;
                      ws.onmessage = (ev) => {
                        const pong = typeof ev.data === "string"
                          && JSON.parse(ev.data).type === "pong";
                        if (pong) {
                          out.push((Station.nowNs() - t0) / 1e6);
                          if (out.length < 200) {
                            t0 = Station.nowNs();
                            ws.send(JSON.stringify({type: "ping", t0}));
                          }
                          else { ws.onmessage = old; resolve(out); }
                        } else old(ev);
                      };
                      t0 = Station.nowNs(); ws.send(JSON.stringify({type: "ping", t0}));
                    });""")
                end_session(c)
                study.wait()
        finally:
            study.close()
        rec = open_recording(out)
        clock = [m.decode_side() for m in rec.side_messages(("/media/clock",))]
        offset = clock[-1].offset_ns  # type: ignore[union-attr]
        rewards = [(e, t) for e, t in ((m.event, m.log_time_ns) for m in
                                       open_recording(out).messages())
                   if isinstance(e, ev.Reward)]
        media = sum(1 for m in open_recording(out).side_messages(side.MEDIA_TOPICS))
    clicks = [s["t"] for s in sent if s["type"] == "reward"]
    assert len(clicks) == len(rewards) == turns, (len(clicks), len(rewards))
    to_file = [(t - (click + offset)) / 1e6 for (_, t), click in zip(rewards, clicks,
                                                                        strict=True)]
    first_draw: dict[int, int] = {}
    for d in drawn:
        first_draw.setdefault(d["answered"], d["t"])
    to_plot = [(first_draw[n] - clicks[n - 1]) / 1e6 for n in range(1, turns + 1)
               if n in first_draw]
    rtt99 = pct(rtts, 99)
    rows = [("WebSocket round trip, page -> server -> page (baseline)", rtts),
            ("**click -> Reward in the file**", to_file),
            ("**reward click -> console plots drawn**", to_plot)]
    print(f"{turns} scripted turns in {took:.0f} s (selenium drives the pages); camera "
          f"{frames} JPEG frames at 5/s and 16 kHz sound streaming meanwhile ({media} media "
          f"messages in the file); page clock offset {offset / 1e6:+.2f} ms; Chromium "
          "headless, 2 cores\n")
    print("| measure | n | p50 (ms) | p99 (ms) | max (ms) | p99 / baseline p99 |")
    print("|---|---:|---:|---:|---:|---:|")
    for name, xs in rows:
        print(f"| {name} | {len(xs)} | {statistics.median(xs):.1f} | {pct(xs, 99):.1f} | "
              f"{max(xs):.1f} | {pct(xs, 99) / rtt99:.1f} |")
    ok_file, ok_plot = pct(to_file, 99) < 20, pct(to_plot, 99) < 100
    print(f"\ntarget click -> file p99 < 20 ms: {'met' if ok_file else 'NOT met'}; "
          f"reward -> plot p99 < 100 ms: {'met' if ok_plot else 'NOT met'}")
    print("\n" + json.dumps({"to_file_p99": pct(to_file, 99), "to_plot_p99": pct(to_plot, 99),
                             "rtt_p99": rtt99}))


if __name__ == "__main__":
    main()
