"""Finding the Dask worker processes of a dalog command (shared by the cluster tests).

A worker started by multiprocessing's spawn shows ``spawn_main`` on its command line,
unless ``setproctitle`` is installed (mutmut, in the dev extra, brings it): then
distributed names the process ``dask worker [address]``. Both are workers.
"""

from __future__ import annotations

import psutil


def dask_workers(parent: psutil.Process, recursive: bool = False) -> list[psutil.Process]:
    """The Dask worker processes among ``parent``'s children."""
    out = []
    for child in parent.children(recursive=recursive):
        try:
            cmd = " ".join(child.cmdline())
        except psutil.Error:  # it ended while we looked
            continue
        if "spawn_main" in cmd or cmd.startswith("dask worker"):
            out.append(child)
    return out
