"""analysis/: the scripts that reproduce the paper's tables run and write their tables."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def test_run_all_writes_every_table_from_the_recordings(tmp_path: Path) -> None:
    out = tmp_path / "out"
    proc = subprocess.run([sys.executable, str(ROOT / "analysis" / "run_all.py"),
                           str(ROOT / "recordings"), "--out-dir", str(out), "--seeds", "3",
                           "--turns", "60", "--replicate-seeds", "5", "--fit-seeds", "3",
                           "--quick"], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    for name in ("table1.md", "table2.md", "fig3.md", "curves.md", "personas.md",
                 "replication.md"):
        text = (out / name).read_text()
        assert "|" in text, name
    table1 = (out / "table1.md").read_text()
    assert "tightening-stepwise.mcap" in table1 and "ka_no" in table1
    assert "patient" in (out / "personas.md").read_text()
    report = (out / "replication.md").read_text()
    assert "Replication under the personas as written" in report and "held-out" in report
    assert "Replication under the fit (alpha 0.1, tau 0.16)" in report
    for part in ("## The answer", "**1. Reproduced with the personas as written**",
                 "**2. Reproduced only under a teacher behaviour",
                 "**3. Not reproduced under any setting", "What a follow-up experiment",
                 "The second fit: alpha and tau free"):
        assert part in report, part
    import polars as pl

    assert pl.read_parquet(out / "replication.parquet").columns == [
        "participant", "cell", "paper", "median", "lo", "hi", "crps", "null_crps",
        "interval_score", "percentile"]
    assert "e2.long.reward" in (out / "fit.json").read_text()
