"""One validation path: every read command accepts or refuses each hostile file alike
(issue 23, point 1), in one line when it refuses; ``recover`` writes only what that check
accepts, so whatever it writes reads (issue 23, B, C, D, J)."""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest

import hostile
from read_commands import READ_COMMANDS, argv, run

#: the commands that read a file and must agree (recover writes what the others accept)
AGREEING = sorted(set(READ_COMMANDS) - {"recover"})


@pytest.fixture(scope="module")
def files(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    return hostile.corpus(tmp_path_factory.mktemp("hostile"))


@pytest.fixture(scope="module")
def scratch(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("out")


@pytest.fixture(scope="module")
def outcomes(files: dict[str, Path], scratch: Path
             ) -> dict[tuple[str, str], tuple[int, str]]:
    """(file, command) -> (exit status, stderr), every pair run once (4 at a time)."""
    pairs = [(name, command) for name in files for command in READ_COMMANDS]

    def one(pair: tuple[str, str]) -> tuple[int, str]:
        name, command = pair
        out = scratch / name / command
        out.mkdir(parents=True)
        proc = run(argv(command, files[name], out), timeout=120)
        return proc.returncode, proc.stderr

    with ThreadPoolExecutor(4) as pool:
        return dict(zip(pairs, pool.map(one, pairs), strict=True))


def test_the_corpus_has_every_kind_of_fault(files: dict[str, Path]) -> None:
    assert {"bit-flip", "duplicate-seq", "zstd-bomb", "chunk-claims-2-62", "random-bytes",
            "cut-in-half", "cut-before-first-message", "no-messages", "torn-tail",
            "reward-before-decision", "valid"} <= set(files)


def test_every_read_command_accepts_or_refuses_each_file_alike(
        files: dict[str, Path], outcomes: dict[tuple[str, str], tuple[int, str]]) -> None:
    disagreements = {}
    for name in files:
        verdicts = {c: outcomes[name, c][0] == 0 for c in AGREEING}
        expected = hostile.ACCEPTED.get(name, False)
        if set(verdicts.values()) != {expected}:
            disagreements[name] = {c: (outcomes[name, c][0], outcomes[name, c][1][-200:])
                                   for c in AGREEING if verdicts[c] != expected}
    assert disagreements == {}


def test_a_refusal_is_one_line_and_never_a_traceback(
        files: dict[str, Path], outcomes: dict[tuple[str, str], tuple[int, str]]) -> None:
    for (name, command), (code, stderr) in outcomes.items():
        assert "Traceback" not in stderr, (name, command, stderr)
        if code != 0:
            errors = [line for line in stderr.splitlines() if line.startswith("dalog: error")]
            assert len(errors) == 1 and str(files[name]) in errors[0], (name, command, stderr)


def test_what_recover_writes_always_reads(
        files: dict[str, Path], outcomes: dict[tuple[str, str], tuple[int, str]],
        scratch: Path) -> None:
    """recover keeps a file up to its first violation; a file with no session start (or
    no MCAP) it refuses. Every copy it wrote is accepted by every read command."""
    copies = sorted(scratch.glob("*/recover/rec.mcap"))
    assert len(copies) >= 10
    written = {p.parent.parent.name for p in copies}
    for name in files:
        code = outcomes[name, "recover"][0]
        assert (code == 0) == (name in written), name
    refused = {n for n in files if n not in written}
    assert {"random-bytes", "no-messages", "cut-before-first-message", "zstd-bomb"} <= refused

    def reads(copy: Path) -> list[int]:
        codes = []
        for c in ("info", "verify", "table", "replay"):
            out = copy.parent / "check" / c
            out.mkdir(parents=True)
            codes.append(run(argv(c, copy, out), timeout=120).returncode)
        return codes

    with ThreadPoolExecutor(4) as pool:
        results = dict(zip(copies, pool.map(reads, copies), strict=True))
    assert {str(p): r for p, r in results.items() if set(r) != {0}} == {}
