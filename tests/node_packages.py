"""tests/node's npm packages for the tests that read dalog's files as JavaScript does.

``installed()`` runs ``npm ci`` (exactly package-lock.json's versions, checked against its
integrity hashes; node_modules made anew) when the packages are missing or the lock is
newer than the last install, and returns the folder of the scripts. A machine without
``node`` or ``npm`` skips these tests (and fails them under ``--no-skips``, as CI runs).
"""

from __future__ import annotations

import fcntl
import shutil
import subprocess
from pathlib import Path

import pytest

NODE_DIR = Path(__file__).with_name("node")
NODE, NPM = shutil.which("node"), shutil.which("npm")
#: Why a machine without Node skips these tests.
NO_NODE = "node and npm are needed to read recordings as Foxglove does (install Node 20)"

needs_node = pytest.mark.skipif(NODE is None or NPM is None, reason=NO_NODE)


def installed() -> Path:
    """tests/node with its locked packages installed; the folder of its scripts."""
    if NODE is None or NPM is None:
        pytest.skip(NO_NODE)
    stamp = NODE_DIR / "node_modules" / ".dalog-installed"
    lock = NODE_DIR / "package-lock.json"
    # one installer at a time: the test workers of `make test` may all get here at once
    with open(NODE_DIR / ".install.lock", "w") as guard:
        fcntl.flock(guard, fcntl.LOCK_EX)
        if not stamp.exists() or stamp.stat().st_mtime < lock.stat().st_mtime:
            proc = subprocess.run([NPM, "ci", "--no-audit", "--no-fund", "--loglevel=error"],
                                  cwd=NODE_DIR, capture_output=True, text=True, timeout=600)
            assert proc.returncode == 0, f"npm ci failed: {proc.stderr[-2000:]}"
            stamp.touch()
    return NODE_DIR
