"""CLI commands that live beside the core CLI, each with ``register(app)``."""
