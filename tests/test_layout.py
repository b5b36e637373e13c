"""The package's layout holds: adapters alone import their library, modules stay small.

Protects the architecture the README's "Layout" section states: rerun only in
``dalog/view/``, matplotlib only in ``dalog/figures/``, mcap only in ``dalog/mcap/``,
dask only in ``dalog/run/cluster.py``, foxglove-sdk only in ``dalog/record/foxglove.py``;
no module of the package past 550 lines (the brief's "past ~500 lines a module is two modules",
with a margin).
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parent.parent / "dalog"

#: library -> where it may be imported (paths relative to the package)
ADAPTERS = {
    "rerun": ("view/",),
    "matplotlib": ("figures/",),
    "mcap": ("mcap/",),
    "dask": ("run/cluster.py",),
    "distributed": ("run/cluster.py",),
    "foxglove": ("record/foxglove.py",),
}
MAX_LINES = 550


def _modules() -> list[Path]:
    return sorted(PACKAGE.rglob("*.py"))


def _imported(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names |= {alias.name.split(".")[0] for alias in node.names}
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names.add(node.module.split(".")[0])
    return names


@pytest.mark.parametrize("library", sorted(ADAPTERS))
def test_only_its_adapter_imports_a_library(library: str) -> None:
    allowed = ADAPTERS[library]
    offenders = [str(p.relative_to(PACKAGE)) for p in _modules()
                 if library in _imported(p)
                 and not str(p.relative_to(PACKAGE)).startswith(allowed)]
    assert not offenders, f"{library} imported outside {allowed}: {offenders}"


def test_the_checker_sees_imports() -> None:
    # the test above would pass vacuously if _imported found nothing
    assert "rerun" in _imported(PACKAGE / "view" / "_recording.py")
    assert "mcap" in _imported(PACKAGE / "mcap" / "_indexed.py")


def test_no_module_is_past_the_size_limit() -> None:
    sizes = {str(p.relative_to(PACKAGE)): len(p.read_text(encoding="utf-8").splitlines())
             for p in _modules()}
    assert not {name: n for name, n in sizes.items() if n > MAX_LINES}


def test_the_command_line_starts_without_the_heavy_libraries() -> None:
    """``dalog --help`` and every command's argument parsing load none of polars, pyarrow,
    numpy, rerun, matplotlib or dask (each command imports what it uses when it runs):
    a command module that imported one at its top made every command 50 MB and ~0.3 s
    heavier (`dalog --help` 108 MB instead of 28)."""
    import subprocess
    import sys

    code = ("import sys, dalog.cli; "
            "print(' '.join(m for m in ('polars', 'pyarrow', 'numpy', 'rerun', "
            "'matplotlib', 'dask') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout.strip()
    assert out == ""


def _private_imports(path: Path, me: str) -> list[str]:
    """The ``_`` names of other dalog modules that ``path`` (module ``me``) takes: by
    ``from dalog.x import _name`` or as ``alias._name`` of a dalog module it imported."""
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    found, modules = [], {}
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.level == 0 and (
                node.module or "").startswith("dalog"):
            for alias in node.names:
                if _is_module(f"{node.module}.{alias.name}"):  # a (private) module
                    modules[alias.asname or alias.name] = f"{node.module}.{alias.name}"
                elif alias.name.startswith("_") and not alias.name.startswith("__"):
                    if node.module != me:
                        found.append(f"{node.module}.{alias.name}")
                else:
                    modules[alias.asname or alias.name] = f"{node.module}.{alias.name}"
        elif isinstance(node, ast.Import):
            modules.update({a.asname: a.name for a in node.names
                            if a.asname and a.name.startswith("dalog")})
    for node in ast.walk(tree):
        if (isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name)
                and node.value.id in modules and node.attr.startswith("_")
                and not node.attr.startswith("__")
                and not _is_module(f"{modules[node.value.id]}.{node.attr}")):
            found.append(f"{modules[node.value.id]}.{node.attr}")
    return found


def _is_module(dotted: str) -> bool:
    """Whether ``dotted`` names a module or package of dalog (``dalog.mcap._records``)."""
    path = PACKAGE.parent.joinpath(*dotted.split("."))
    return path.with_suffix(".py").is_file() or (path / "__init__.py").is_file()


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(PACKAGE.parent).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def test_no_module_takes_another_modules_private_names() -> None:
    """A ``_`` name is its module's own (docs/ARCHITECTURE.md): a helper several modules
    use has a public name, inside a private module where it is internal (``analysis._base``)."""
    taken = {str(p.relative_to(PACKAGE)): _private_imports(p, _module_name(p))
             for p in _modules()}
    assert {k: v for k, v in taken.items() if v} == {}


def test_the_private_name_check_sees_both_forms(tmp_path: Path) -> None:
    sample = tmp_path / "sample.py"
    sample.write_text("from dalog.analysis._base import _frame, frame_of\n"
                      "from dalog import analysis as an\n"
                      "x = an._hidden\ny = an.public\n")
    assert _private_imports(sample, "dalog.sample") == ["dalog.analysis._base._frame",
                                                        "dalog.analysis._hidden"]


def test_a_private_module_is_not_a_private_name(tmp_path: Path) -> None:
    """Importing a package's private module (``from dalog.mcap import _records as r``,
    ``dalog.mcap._records``) takes no one's ``_`` name; a ``_`` name inside it still is."""
    sample = tmp_path / "sample.py"
    sample.write_text("from dalog.mcap import _records as r\nimport dalog.mcap as m\n"
                      "x = r.OPCODES\ny = m._records\nz = r._secret\n")
    assert _private_imports(sample, "dalog.sample") == ["dalog.mcap._records._secret"]


#: where a module's name is read by people: a module named here is part of what dalog shows
READERS = ("docs", "analysis", "benchmarks", "examples", "README.md", "BENCHMARKS.md",
           "Makefile")
ROOT_MODULES = {"__init__", "__main__", "cli", "demo", "errors", "terminal"}


def _importers(path: Path, me: str) -> set[str]:
    """The dalog modules (dotted) that ``path`` (module ``me``) imports, absolute or relative."""
    package = me if path.name == "__init__.py" else me.rpartition(".")[0]
    found = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), filename=str(path))):
        if isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                up = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join([*up, *([node.module] if node.module else [])])
            found |= {base} | {f"{base}.{a.name}" for a in node.names}
        elif isinstance(node, ast.Import):
            found |= {a.name for a in node.names}
    return {name for name in found if name.startswith("dalog") and _is_module(name)}


def public_modules_used_only_inside(readers_text: str) -> list[str]:
    """Modules without a leading ``_`` that no module outside their package imports and
    no document, script or benchmark names: internal, so they should say so."""
    used_from: dict[str, set[str]] = {}
    for path in _modules():
        me = _module_name(path)
        package = me if path.name == "__init__.py" else me.rpartition(".")[0]
        for name in _importers(path, me):
            used_from.setdefault(name, set()).add(package)
    found = []
    for path in _modules():
        if path.name.startswith("_") or (path.parent == PACKAGE and path.stem in ROOT_MODULES):
            continue
        me = _module_name(path)
        package = me.rpartition(".")[0]
        outside = {p for p in used_from.get(me, set()) if p != package}
        rel = str(path.relative_to(PACKAGE.parent))
        if not outside and me not in readers_text and rel not in readers_text:
            found.append(me)
    return found


def _readers_text() -> str:
    root = PACKAGE.parent
    texts = []
    for name in READERS:
        place = root / name
        files = sorted(place.rglob("*")) if place.is_dir() else [place]
        texts += [f.read_text(encoding="utf-8", errors="ignore") for f in files
                  if f.is_file() and f.suffix in {"", ".md", ".py", ".ipynb", ".toml"}
                  and "out" not in f.relative_to(root).parts]
    return "\n".join(texts)


def test_an_internal_module_carries_a_leading_underscore() -> None:
    """docs/ARCHITECTURE.md, "Private names": a module that only its own package imports,
    and that no document, analysis script or benchmark names, is internal: ``_name.py``."""
    assert public_modules_used_only_inside(_readers_text()) == []


def test_the_underscore_rule_sees_an_internal_module() -> None:
    """The rule is not vacuous: it sees imports of both forms, a module that only its
    package imports is reported unless a document names it, and one another package
    imports is not."""
    used = {name for path in _modules() for name in _importers(path, _module_name(path))}
    assert {"dalog.mcap._records", "dalog.view.panels._common"} <= used
    # public only because the docs name it (its own package alone imports it)
    assert "dalog.record.core" in public_modules_used_only_inside("")
    assert "dalog.record.core" not in public_modules_used_only_inside(_readers_text())
    # imported from another package: public whatever the docs say
    assert "dalog.world.protocol" not in public_modules_used_only_inside("")
