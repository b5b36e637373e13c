"""Shell completion works as the README and issue 14 promise.

Protects: ``dalog --install-completion bash`` installs a script that ``~/.bashrc``
sources, and that script, loaded into a real bash, completes verbs (``dalog sim`` ->
``simulate``) and options (``dalog simulate --tea`` -> ``--teacher``).
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

BIN = Path(sys.executable).parent


def _env(home: Path) -> dict[str, str]:
    return {**os.environ, "HOME": str(home), "SHELL": "/bin/bash", "CI": "1",
            "PATH": f"{BIN}{os.pathsep}{os.environ['PATH']}"}


def _complete(script: Path, words: str, home: Path) -> list[str]:
    n = len(words.split()) - 1
    probe = (f"source {script}; COMP_WORDS=({words}); COMP_CWORD={n}; "
             '_dalog_completion dalog; printf "%s\\n" "${COMPREPLY[@]}"')
    proc = subprocess.run(["bash", "-c", probe], capture_output=True, text=True,
                          env=_env(home), timeout=60)
    assert proc.returncode == 0, proc.stderr
    return proc.stdout.split()


def test_installed_bash_completion_completes_verbs_and_options(tmp_path: Path) -> None:
    # From a bash that stays its parent, as a user's would: typer looks for the shell
    # among the command's parents (a test runner started without a shell has none).
    proc = subprocess.run(["bash", "-c", "dalog --install-completion; exit $?"],
                          capture_output=True, text=True, env=_env(tmp_path), timeout=60)
    assert proc.returncode == 0, proc.stderr
    script = tmp_path / ".bash_completions" / "dalog.sh"
    assert f"source '{script}'" in (tmp_path / ".bashrc").read_text()
    assert _complete(script, "dalog sim", tmp_path) == ["simulate"]
    assert "--teacher" in _complete(script, "dalog simulate --tea", tmp_path)
