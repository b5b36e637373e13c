"""``--no-skips`` (tests/noskips.py): under it a skipped test fails, naming its reason;
without it the same test skips; an expected failure stays one."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

HERE = Path(__file__).parent

SAMPLE = '''
import pytest

def test_passes():
    pass

@pytest.mark.skipif(True, reason="the inputs are not here")
def test_skipped_by_mark():
    pass

def test_skipped_inside():
    pytest.skip("no node on this machine")

@pytest.mark.xfail(reason="known", strict=True)
def test_expected_failure():
    assert False
'''


def _run(tmp_path: Path, *flags: str) -> subprocess.CompletedProcess[str]:
    (tmp_path / "test_sample.py").write_text(SAMPLE)
    env = {**os.environ, "PYTHONPATH": str(HERE)}
    return subprocess.run(
        [sys.executable, "-m", "pytest", "-p", "noskips", "-p", "no:cacheprovider",
         "-q", "-rA", "--rootdir", str(tmp_path), "-c", os.devnull, *flags,
         str(tmp_path / "test_sample.py")],
        capture_output=True, text=True, env=env, cwd=tmp_path, timeout=120)


@pytest.mark.parametrize("workers", [(), ("-n", "2")], ids=["one process", "xdist"])
def test_a_skip_fails_under_no_skips_with_its_reason(tmp_path: Path,
                                                     workers: tuple[str, ...]) -> None:
    """In one process and on xdist's workers (as ``make test`` runs it)."""
    proc = _run(tmp_path, "--no-skips", *workers)
    assert proc.returncode == 1, proc.stdout
    last = proc.stdout.strip().splitlines()[-1]
    assert "1 failed" in last and "1 passed" in last and "1 xfailed" in last, last
    assert "1 error" in last  # the mark skips in setup: reported as an error there
    assert "skipped" not in last
    assert "the inputs are not here" in proc.stdout
    assert "no node on this machine" in proc.stdout


@pytest.mark.parametrize("flags", [(), ("-ra",)])
def test_without_the_flag_a_skip_is_a_skip(tmp_path: Path, flags: tuple[str, ...]) -> None:
    proc = _run(tmp_path, *flags)
    assert proc.returncode == 0, proc.stdout
    assert "2 skipped" in proc.stdout.strip().splitlines()[-1]
