"""What the commands print: rich tables of a recording, a replay, a diff.

Holds: :mod:`.info` (the summary of a recording that ``dalog info`` shows, as data, and
``summarize_file`` to read it from a file), :mod:`.render` (the rich renderings of info,
replay, verify and diff). Text that comes from a recording goes through
:func:`dalog.terminal.terminal_text`.

May import: :mod:`dalog.replay`, :mod:`dalog.mcap`, :mod:`dalog.events` and below; rich.
"""
