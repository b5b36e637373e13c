"""``python -m dalog`` runs the CLI."""

from dalog.cli import main

main()
