"""The top layer: the CLI (``cli``, one module per command in ``commands``) and the services
only a command calls (demo, rollout)."""
