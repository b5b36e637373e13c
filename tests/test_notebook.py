"""examples/analysis.ipynb runs from top to bottom in the project's own Python (nbclient)."""

from __future__ import annotations

import sys
from pathlib import Path

import nbformat
from nbclient import NotebookClient

ROOT = Path(__file__).resolve().parent.parent
NOTEBOOK = ROOT / "examples" / "analysis.ipynb"


def test_the_analysis_notebook_runs_and_draws_table_two_and_fig_nine() -> None:
    nb = nbformat.read(NOTEBOOK, as_version=4)
    # Stored without outputs: what a reader sees is what this test makes.
    assert all(not c.get("outputs") for c in nb.cells if c.cell_type == "code")
    NotebookClient(nb, timeout=300, kernel_name="python3",
                   resources={"metadata": {"path": str(NOTEBOOK.parent)}}).execute()
    code = [c for c in nb.cells if c.cell_type == "code"]
    text = ["".join(o.get("text", "") for o in c.outputs if o.output_type == "stream")
            for c in code]
    shown = ["".join(o.get("data", {}).get("text/html", "") for o in c.outputs)
             for c in code]
    images = [any("image/png" in o.get("data", {}) for o in c.outputs) for c in code]
    assert text[0].strip() == sys.executable  # the kernel is this very interpreter
    assert "10 files in" in text[1] and "sim-S1-1" in shown[1]
    assert "yo.memorize" in shown[2] and "ka.none" in shown[2]  # Table II, switching
    assert images[4] and images[5]  # dalog.figures: the Table II heat map and Fig. 9
    assert text[5].strip() == ("['before split', 'Yes-utterances', 'No-utterances', "
                               "'state split']")
    assert "ka_no" in shown[6] and "ka_yes" in shown[6]  # the curves behind it
