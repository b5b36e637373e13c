"""What the fuzzer found stays found: every input under tests/fuzz/regressions/<target>/
(a crash libFuzzer wrote, once fixed) and every seed goes through its target again and
must end in a DalogError or read (tests/fuzz/targets.py)."""

from __future__ import annotations

from pathlib import Path

import pytest

import targets

HERE = Path(__file__).resolve().parent
CASES = [(t, p) for t in targets.TARGETS
         for p in sorted([*(HERE / "regressions" / t).glob("*"),
                          *(HERE / "seeds" / t).glob("*")])]


@pytest.mark.parametrize(("target", "path"), CASES,
                         ids=[f"{t}-{p.name}" for t, p in CASES])
def test_a_found_input_is_handled(target: str, path: Path) -> None:
    targets.TARGETS[target](path.read_bytes())


def test_there_are_regressions_to_run() -> None:
    assert any(t == "lines" for t, _ in CASES)
