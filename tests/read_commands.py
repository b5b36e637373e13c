"""Every dalog command that reads a recording, as the argument list that reads one file
(``{F}``) and writes into a scratch folder (``{OUT}``): the fault tests run each over
hostile files and compare what they do."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

DALOG = [sys.executable, "-m", "dalog"]

READ_COMMANDS: dict[str, list[str]] = {
    "info": ["info", "{F}"],
    "verify": ["verify", "{F}"],
    "replay": ["replay", "{F}", "-o", "{OUT}/r.mcap"],
    "sweep": ["sweep", "{F}", "-o", "{OUT}/s.csv", "--grid", "alpha=0.1,0.2", "-q", "-j", "1"],
    "table": ["table", "outcomes", "{F}"],
    "export": ["export", "{F}", "-o", "{OUT}/e", "--format", "csv"],
    "view": ["view", "{F}", "--save", "{OUT}/v.rrd", "-q", "-j", "1"],
    "figure": ["figure", "curves", "{F}", "-o", "{OUT}/f.png"],
    "diff": ["diff", "{F}", "{F}"],
    "recover": ["recover", "{F}", "-o", "{OUT}/rec.mcap"],
}


def argv(name: str, path: Path, out: Path) -> list[str]:
    """The arguments of ``dalog <name>`` over ``path``, writing under ``out``."""
    return [a.replace("{F}", str(path)).replace("{OUT}", str(out))
            for a in READ_COMMANDS[name]]


def run(args: list[str], timeout: float = 300) -> subprocess.CompletedProcess[str]:
    """``dalog ARGS`` as a real subprocess (strict: DALOG_LENIENT unset)."""
    env = {**os.environ, "CI": "1"}
    env.pop("DALOG_LENIENT", None)
    return subprocess.run([*DALOG, *args], capture_output=True, text=True, timeout=timeout,
                          env=env)


def run_read(name: str, path: Path, out: Path, timeout: float = 60
             ) -> subprocess.CompletedProcess[str]:
    """``dalog <name>`` over ``path`` (outputs under ``out``, made fresh)."""
    out.mkdir(parents=True, exist_ok=True)
    return run(argv(name, path, out), timeout)
