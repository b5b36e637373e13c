"""Every dalog command that reads a recording, as the argument list that reads one file
(``{F}``) and writes into a scratch folder (``{OUT}``): the fault tests run each over
hostile files and compare what they do."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

DALOG = [sys.executable, "-m", "dalog"]

READ_COMMANDS: dict[str, list[str]] = {
    "info": ["info", "{F}"],
    "verify": ["verify", "{F}"],
    "table": ["table", "utterances", "{F}"],
    "export": ["export", "{F}", "-f", "parquet", "-o", "{OUT}/export"],
    "recover": ["recover", "{F}", "-o", "{OUT}/recovered.mcap"],
    "replay": ["replay", "{F}", "-o", "{OUT}/replayed.mcap"],
    "sweep": ["sweep", "{F}", "--grid", "alpha=0.1,0.2", "-o", "{OUT}/sweep.parquet"],
    "view": ["view", "{F}", "--save", "{OUT}/view.rrd"],
    "figure": ["figure", "fig3", "{F}", "-o", "{OUT}/fig3"],
    "diff": ["diff", "{F}", "{F}"],
}


def run_read(name: str, path: Path, out: Path, timeout: float = 60
             ) -> subprocess.CompletedProcess[str]:
    """``dalog <name>`` over ``path`` (outputs under ``out``, made fresh)."""
    out.mkdir(parents=True, exist_ok=True)
    argv = [a.replace("{F}", str(path)).replace("{OUT}", str(out))
            for a in READ_COMMANDS[name]]
    return subprocess.run([*DALOG, *argv], capture_output=True, text=True, timeout=timeout,
                          env={"CI": "1", "RERUN_ANALYTICS": "0", "PATH": "/usr/bin:/bin",
                               "HOME": str(out)})
