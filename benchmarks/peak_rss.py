"""Peak RSS of a command: ``python benchmarks/peak_rss.py CMD [ARGS...]``.

Runs CMD with its standard output discarded (standard error passed through) and prints
``<peak RSS in kB> <exit status>`` on its own standard output. CMD is started from this
small process, not from the caller: Linux records the memory high-water mark of the
address space a process is created from into its ``ru_maxrss`` (a forked or vforked child
starts with its parent's), so a large caller (a test runner, a benchmark that generated
files) would be counted in every measurement it made directly.
"""

from __future__ import annotations

import os
import shutil
import sys


def main(argv: list[str]) -> int:
    executable = shutil.which(argv[0]) or argv[0]
    devnull = os.open(os.devnull, os.O_WRONLY)
    pid = os.posix_spawn(executable, argv, os.environ,
                         file_actions=[(os.POSIX_SPAWN_DUP2, devnull, 1)])
    _, status, usage = os.wait4(pid, 0)
    print(usage.ru_maxrss, os.waitstatus_to_exitcode(status))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
