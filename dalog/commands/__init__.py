"""The CLI verbs, one module each; every module has ``register(app)``.

:data:`VERBS` lists them in the order ``dalog --help`` shows them; :mod:`dalog.cli`
only assembles them. A new verb is a new module here and one name in :data:`VERBS`.
"""

from __future__ import annotations

from typing import Final

VERBS: Final[tuple[str, ...]] = (
    "record", "study", "simulate", "replicate", "fit", "info", "verify", "replay", "diff", "sweep",
    "view", "figure", "table", "export", "schemas", "recover",
)
