"""The layer contract of pyproject.toml ([tool.importlinter], run by ``make lint``) holds on
the package, and fails on a copy of it with one import that points up the flow or that
closes a circle between two modules of a package.

Protects docs/ARCHITECTURE.md's rule "imports point down the flow of the data": without
this test a contract that checked nothing (a layer misspelt, a container that matches no
module) would pass as well as a kept one.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
LINT = Path(sys.executable).with_name("lint-imports")


def _lint(tree: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run([str(LINT), "--no-cache", "--config", str(tree / "pyproject.toml")],
                          cwd=tree, capture_output=True, text=True, timeout=120,
                          env={"PYTHONPATH": str(tree), "PATH": "/usr/bin:/bin"})


@pytest.fixture()
def copy(tmp_path: Path) -> Path:
    """The package and its pyproject, importable from a folder of their own."""
    shutil.copytree(ROOT / "dalog", tmp_path / "dalog",
                    ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copy(ROOT / "pyproject.toml", tmp_path / "pyproject.toml")
    return tmp_path


def _add_import(module: Path, line: str) -> None:
    text = module.read_text()
    head, sep, rest = text.partition("from __future__ import annotations\n")
    assert sep, module
    module.write_text(head + sep + line + "\n" + rest)


def test_the_package_keeps_its_contracts(copy: Path) -> None:
    proc = _lint(copy)
    assert proc.returncode == 0, proc.stdout[-3000:]
    assert "2 kept, 0 broken" in proc.stdout


@pytest.mark.parametrize(("module", "line", "broken"), [
    # the pure learners reading a file: an import up the flow
    ("learners/base.py", "from dalog.mcap import open_recording  # noqa", "flow of the data"),
    # the bottom importing what it runs
    ("run/parallel.py", "import dalog.replay.sweep  # noqa", "flow of the data"),
    # two siblings of one layer that may not know each other
    ("figures/_style.py", "import dalog.view.style  # noqa", "flow of the data"),
    # a circle inside a package, even for a type only
    ("view/_text.py", "from dalog.view import _fold as fold  # noqa", "circle"),
], ids=["learners->mcap", "run->replay", "figures->view", "view.text<->view.fold"])
def test_one_wrong_import_breaks_a_contract(copy: Path, module: str, line: str,
                                            broken: str) -> None:
    _add_import(copy / "dalog" / module, line)
    proc = _lint(copy)
    assert proc.returncode == 1, proc.stdout[-3000:]
    assert "1 broken" in proc.stdout
    assert any(broken in ln and "BROKEN" in ln for ln in proc.stdout.splitlines())
