"""The module paths of dalog 0.1 that moved into the packages of the flow
(docs/ARCHITECTURE.md, "Public import paths") still import for one release, with a
DeprecationWarning naming the new path, and give the new module's objects themselves.

Protects a user's script that imported ``dalog.sweep`` or ``dalog.session``: it keeps
working and is told where to import from. Every entry of ``dalog.MOVED`` is tried in a
fresh process (an import already made in this one would not warn again).
"""

from __future__ import annotations

import importlib
import subprocess
import sys
import warnings

import pytest

import dalog

CHECK = """
import importlib, sys, warnings
old, new = sys.argv[1], sys.argv[2]
with warnings.catch_warnings(record=True) as caught:
    warnings.simplefilter("always")
    module = importlib.import_module(old)
target = importlib.import_module(new)
moved = [w for w in caught if issubclass(w.category, DeprecationWarning)
         and f"{old} moved to {new}" in str(w.message)]
assert len(moved) == 1, [str(w.message) for w in caught]
names = [n for n in dir(target) if not n.startswith("__")]
assert names or hasattr(module, "__path__"), new  # a package may hold only submodules
assert all(getattr(module, n) is getattr(target, n) for n in names)
print("ok", len(names))
"""


@pytest.mark.parametrize(("old", "new"), sorted(dalog.MOVED.items()))
def test_an_old_path_imports_the_new_module_with_a_warning(old: str, new: str) -> None:
    proc = subprocess.run([sys.executable, "-c", CHECK, old, new], capture_output=True,
                          text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert proc.stdout.startswith("ok")


def test_every_new_path_exists_and_no_old_one_is_a_module_again() -> None:
    """A MOVED entry whose old path became a real module again, or whose new path is
    gone, would hide a module or point at nothing."""
    for old, new in dalog.MOVED.items():
        importlib.import_module(new)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", DeprecationWarning)  # a parent that moved
            spec = importlib.util.find_spec(old)
        assert spec is not None and spec.origin is None, old  # the forwarding spec only


def test_a_name_the_new_module_lacks_is_an_attribute_error() -> None:
    proc = subprocess.run([sys.executable, "-W", "ignore", "-c",
                           "import dalog.sweep as s; s.no_such_name"],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 1 and "AttributeError" in proc.stderr
