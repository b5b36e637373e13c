"""``make demo``: the main job on the embedded defaults, shown as the commands it runs.

``python -m dalog.demo [OUTDIR]`` (default ``demo-out``):

1. simulates a ``tightening`` teacher (after the paper's participant S1) with the
   ``stepwise`` learner, seed 7, and prints ``dalog info`` of the recording;
2. writes its rerun view (.rrd, blueprint inside) and prints the command that opens it,
   and draws its Fig. 9-style figure (P(nod), P(shake) for ka) as PNG and PDF;
3. replays the recording with a changed parameter and prints ``dalog diff``;
4. exports ``recordings/`` as a session dataset (``OUTDIR/recordings.dataset``, built
   afresh) and prints the utterance table (Table I) from it, and the outcome table
   (Table II) of the recordings themselves;
5. replicates the paper under the default parameters (every participant persona, 100
   seeds, the batch closed loop: a few seconds) and prints the score; the whole report
   goes to ``OUTDIR/replication.md``;
6. records a short live session through the Python API (one chunk per input and its
   derived events, flushed as it happens), closes it, and prints how many messages
   mcap's own indexed reader (what Foxglove and rerun use) sees in it.

Each step is printed as the ``dalog`` command it is, so the demo is also a tour.
"""

from __future__ import annotations

import os
import shlex
import shutil
import sys
from pathlib import Path

from rich.console import Console

from dalog.cli import app
from dalog.tables.dataset import is_dataset

console = Console()
ROOT = Path(__file__).resolve().parent.parent


def run(*args: str) -> None:
    """Run one dalog command in this process, printing it first."""
    console.print(f"\n[bold cyan]$ dalog {shlex.join(args)}[/bold cyan]")
    try:
        app(args=list(args), standalone_mode=False)
    except SystemExit as exc:  # a command that exits non-zero stops the demo
        if exc.code not in (0, None):
            raise


def live_session(path: Path) -> None:
    """Five turns recorded live, closed, then counted by mcap's indexed reader."""
    from dalog import Session
    from dalog.mcap import indexed_message_count

    console.print("\n[bold cyan]>>> with dalog.Session(...) as s: 5 live turns[/bold cyan]")
    with Session(path, participant="demo", learner="stepwise", seed=7,
                 overwrite=True) as session:
        for turn in range(5):
            session.perceive(("apple", "banana")[turn % 2])
            session.hear(("ringo da yo", "banana desu ka")[turn % 2])
            session.reward(1 if turn % 3 else -1)
    run("info", str(path))
    console.print(f"{path}: closed; mcap's indexed reader (make_reader) sees "
                  f"{indexed_message_count(path)} messages")


def main(argv: list[str] | None = None) -> None:
    args = sys.argv[1:] if argv is None else argv
    out = Path(args[0] if args else "demo-out")
    out.mkdir(parents=True, exist_ok=True)
    rec = out / "tightening-stepwise.mcap"
    replayed = out / "tightening-stepwise-threshold0.9.mcap"
    rrd = out / "tightening-stepwise.rrd"
    fig9 = out / "tightening-stepwise-fig9"
    recordings = sorted(os.path.relpath(p) for p in (ROOT / "recordings").glob("*.mcap"))

    run("simulate", "--teacher", "tightening", "--learner", "stepwise", "--seed", "7",
        "-o", str(rec), "--force")
    run("info", str(rec))
    run("view", str(rec), "--save", str(rrd), "--force")
    run("figure", "curves", str(rec), "-o", str(fig9), "--format", "png,pdf", "--force")
    run("replay", str(rec), "-o", str(replayed), "--set", "split_threshold=0.9", "--force")
    run("diff", str(rec), str(replayed))
    if recordings:
        dataset = out / "recordings.dataset"
        if is_dataset(dataset):  # the demo's own output: built afresh each time
            shutil.rmtree(dataset)
        run("export", *recordings, "--dataset", str(dataset))
        run("table", "utterances", "--from", str(dataset))
        run("table", "outcomes", *recordings)
    run("replicate", "--seeds", "100", "--jobs", "1", "--summary", "-o",
        str(out / "replication.md"), "--force")
    live_session(out / "live-session.mcap")
    rerun = Path(sys.executable).with_name("rerun")
    console.print(f"\n[bold]Open the timeline:[/bold] {shlex.quote(str(rerun))} "
                  f"{shlex.quote(str(rrd))}")


if __name__ == "__main__":
    main()
