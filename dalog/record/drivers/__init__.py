"""Drivers of live sessions: the terminal for an operator, the line protocol for a robot."""
